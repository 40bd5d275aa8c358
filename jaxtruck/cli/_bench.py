"""`jaxtruck bench` (deprecated): runs `benchmarks/run.py` of a source checkout, which is how
the benchmark suite is run (`python benchmarks/run.py`)."""

import subprocess
import sys
from pathlib import Path


def register(sub):
    p = sub.add_parser(
        "bench", help="deprecated: run `python benchmarks/run.py` from a clone instead",
        description="Deprecated (it is removed in the next minor version): runs "
                    "benchmarks/run.py of a source checkout with every further argument, e.g. "
                    "jaxtruck bench --cases window,throughput --repeats 7 --out bench.json. "
                    "The suite and its baselines are not installed with the package: run "
                    "`python benchmarks/run.py` from a clone after pip install -e '.[bench]'.")
    p.add_argument("suite_args", nargs="*", help="arguments of benchmarks/run.py")


def find_suite() -> Path | None:
    """`benchmarks/run.py` of the source checkout: next to the package (an editable install or
    a source tree), else in the working directory or one above it."""
    here = Path(__file__).resolve().parents[2]
    for root in (here, Path.cwd(), *Path.cwd().parents):
        suite = root / "benchmarks" / "run.py"
        if suite.is_file():
            return suite
    return None


def run(suite_args) -> int:
    """Run the suite in a fresh process (its host devices are set before JAX starts); its
    JSON goes to stdout."""
    print("jaxtruck: bench is deprecated: run `python benchmarks/run.py` from a clone "
          "(see benchmarks/README.md)", file=sys.stderr)
    suite = find_suite()
    if suite is None:
        print("jaxtruck: error: bench runs benchmarks/run.py of a source checkout (the "
              "benchmarks and their baselines are not installed with the package); run it "
              "from a clone of the repository, after pip install -e '.[bench]'", file=sys.stderr)
        return 2
    return subprocess.call([sys.executable, str(suite), *suite_args])
