"""The front page and the documentation: the README's example runs as written, the quick start
keeps its two commands, every generated table of the site can be made from the committed
JSON, and no text of the project speaks of how it was made."""

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest


ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
sys.path.insert(0, str(ROOT / "docs"))
import tables  # noqa: E402


MAIN_JOB = "python3 -m venv .venv && .venv/bin/pip install . && .venv/bin/jaxtruck paper --quick"
TESTS = ('python3 -m venv .venv && .venv/bin/pip install ".[test]" && '
         ".venv/bin/python -m pytest")


def readme_example() -> str:
    m = re.search(r"<!-- readme-example[^>]*-->\n```python\n(.*?)```", README.read_text(), re.S)
    assert m, "README.md has no marked Python example"
    return m.group(1)


def test_readme_is_a_front_page_with_the_two_commands():
    text = README.read_text()
    assert len(text.splitlines()) <= 150
    blocks = re.findall(r"```bash\n(.*?)\n```", text, re.S)
    assert blocks[:2] == [MAIN_JOB, TESTS]


@pytest.mark.extended
def test_readme_example_runs_as_written(tmp_path):
    script = tmp_path / "example.py"
    script.write_text(readme_example())
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = proc.stdout
    roll = float(re.search(r"peak trailer roll ([0-9.]+) deg", out).group(1))
    assert 1.0 < roll < 10.0  # the ramp steer to 8 deg ends near lift-off, a few degrees
    assert "20 of 20 succeeded" in out
    assert re.search(r"d roll_s / d trailer.h at 5 s: [0-9.e-]+", out)


# ------------------------------------------------------------------ generated tables
MARKER = re.compile(r"^<!-- generated: ([a-z0-9-]+) -->$", re.M)


def test_every_marker_of_the_docs_names_a_table():
    used = {m for p in (ROOT / "docs").rglob("*.md") for m in MARKER.findall(p.read_text())}
    assert used, "no generated table on any page"
    assert used - {"api-overview"} <= set(tables.NAMES), used - set(tables.NAMES)


@pytest.mark.parametrize("name", tables.NAMES)
def test_every_table_is_made_from_the_committed_json(name):
    text = tables.make(name)
    assert text.strip()
    assert "docs/data/" in text


def test_the_forward_settings_are_named_from_what_each_run_recorded():
    runs = [tables._load(p) for p in tables.SUITE_FORWARD]
    labels = [tables._setting(d) for d in runs]
    assert labels[0] == "array form, defaults" and len(set(labels)) == len(labels)
    fused = runs[-1]
    assert "xla_cpu_small_while_loop_byte_threshold" in fused["machine"]["xla_flags"]
    assert "fused loops" in labels[-1] and "chunks of 128" in labels[-1]
    assert fused["workload"]["scan_stages"] and "--scan-stages" in fused["machine"]["command"]
    default, with_fused = (tables._load(p) for p in tables.SUITE_FUSED)
    assert "small_while_loop" not in default["machine"]["xla_flags"]
    assert "small_while_loop" in with_fused["machine"]["xla_flags"]


def test_the_claims_table_says_where_it_came_from():
    text = tables.make("paper-claims")
    report = tables._load(tables.PAPER)
    assert report["meta"]["size"] == "full"
    assert f"written by `{report['meta']['command']}`" in text
    for claim in report["claims"]:
        assert f"`{claim['id']}`" in text and claim["verdict"] in text


def test_the_tyre_comparison_sets_two_quick_runs_side_by_side():
    lin, mf = tables._load(tables.PAPER_QUICK_LINEAR), tables._load(tables.PAPER_QUICK_MF)
    assert (lin["meta"]["size"], mf["meta"]["size"]) == ("quick", "quick")
    assert (lin["meta"]["tyres"], mf["meta"]["tyres"]) == ("linear", "mf")
    text = tables.make("paper-claims-by-tyre")
    for run in (lin, mf):
        assert f"written by `{run['meta']['command']}`" in text
    for claim in mf["claims"]:
        assert f"`{claim['id']}`" in text


def test_the_planning_tables_come_from_the_command_and_the_benchmark():
    """Each comparison (IC, OT) is a `jaxtruck plan --summary` of its scenario with all four
    methods and at least 5 plants, shown row by row with its targets; the real-time table is
    bench_planning.py's for N = 20, 50 and 100."""
    for name, path, scenario in (("plan-comparison", tables.PLAN_IC, "increasing-curve"),
                                 ("plan-comparison-ot", tables.PLAN_OT, "overtake")):
        d = tables._load(path)
        assert d["machine"]["command"].startswith("jaxtruck plan") and d["plants"] >= 5
        assert d["scenario"] == scenario and f"--scenario {scenario}" in d["machine"]["command"]
        assert d["methods"] == ["none", "rule", "plan-speed", "plan-speed-offset"]
        text = tables.make(name)
        for row in d["table"]:
            assert row.replace("|", "\\|") in text
        assert all(k in text for k in d["checks"])
    files = sorted(tables.DATA.glob("plan-*.json"))
    assert tables.PLAN_IC in files and tables.PLAN_OT in files
    by_eps = tables.make("plan-by-eps").splitlines()
    for path in files:  # one row per comparison, with its scenario, eps and plants
        d = tables._load(path)
        assert d["machine"]["command"].startswith("jaxtruck plan")
        words = d["machine"]["command"].split()
        assert float(words[words.index("--eps") + 1]) == d["eps"]
        assert words[words.index("--scenario") + 1] == d["scenario"]
        row = [r for r in by_eps if f"`{path.name}`" in r]
        assert len(row) == 1
        cells = [c.strip() for c in row[0].split("|")]
        assert cells[1:5] == [d["scenario"], f"{100 * d['eps']:g}", str(d["plants"]),
                              str(d["samples"])]
    b = tables._load(tables.BENCH_PLANNING)
    assert b["machine"]["command"].startswith("python benchmarks/bench_planning.py")
    assert sorted(c["models"] for c in b["cases"].values()) == [21, 51, 101]
    assert "written by `python benchmarks/bench_planning.py" in tables.make("plan-realtime")


def test_bench_tables_say_where_they_came_from():
    machine = tables._load(tables.BENCH)["machine"]
    assert machine["command"].startswith("python benchmarks/run.py")
    for name in tables.NAMES:
        if name.startswith("bench-") and name != "bench-machine":
            assert f"written by `{machine['command']}`" in tables.make(name), name


# ------------------------------------------------------------------ only the project speaks
RESIDUE = re.compile("|".join([
    r"\bissues? ?#?\d+", r"\b(?:this|that|earlier|previous|next|last|a later|later) "
    r"(?:stop|session|task)s?\b", r"\bstop \d+", r"\bsessions? of\b", r"\brooms?\b",
    r"\blent\b", r"\blend(?:s|ing)?\b", r"\.\./shared", r"\bshared/(?:docs|paper)",
    r"/work/", r"\.library\b", r"\bno GPU was\b", r"\bthe CEO\b",
]), re.I)
SCANNED = ("README.md", "CHANGELOG.md", "pyproject.toml", "mkdocs.yml", ".ci/run",
           "jaxtruck/**/*.py", "docs/**/*.md", "docs/**/*.py", "notebooks/*.ipynb",
           "notebooks/*.md", "tests/**/*.py", "benchmarks/**/*.py", "benchmarks/**/*.md",
           "benchmarks/**/*.sh", "data/*.sh")


def test_no_text_of_the_project_speaks_of_how_it_was_made():
    hits = []
    for pattern in SCANNED:
        for path in sorted(ROOT.glob(pattern)):
            if path == Path(__file__).resolve() or not path.is_file():
                continue
            for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
                if m := RESIDUE.search(line):
                    hits.append(f"{path.relative_to(ROOT)}:{i}: {m.group(0)!r}: {line.strip()}")
    assert not hits, "\n".join(hits)


# lines the check must catch, kept as word lists so that this file does not hold them itself
CAUGHT = [("as", "issue", "8", "asks"), ("see", "/".join(["..", "shared", "docs", "model.md"])),
          ("this", "stop", "measured"), ("the", "ensemble", "room"),
          ("no", "GPU", "was", "lent"), ("an", "earlier", "session", "found")]


@pytest.mark.parametrize("words", CAUGHT)
def test_the_residue_check_can_fail(words):
    assert RESIDUE.search(" ".join(words))


@pytest.mark.parametrize("line", [
    '@pytest.fixture(scope="session")', "the controller stops the truck",
    "Path(f'/proc/{pid}/task/{pid}/children')", "a learning task", "headroom 3 m",
])
def test_the_residue_check_lets_ordinary_words_pass(line):
    assert not RESIDUE.search(line)


OLD_MODULES = ("params", "state", "kinematics", "tyres", "forces", "residual", "paths",
               "controllers", "scenarios", "solvers", "distributions", "ensemble",
               "propagation", "sensitivity", "warning", "adaptation", "report", "host")
OLD_IMPORT = re.compile(r"(?:from|import) jaxtruck\.(?:" + "|".join(OLD_MODULES) + r")\b")


def test_the_repository_uses_no_deprecated_module_path():
    """The 0.9 paths still import (tests/test_compat.py); nothing else of ours uses them."""
    hits = []
    for pattern in ("README.md", "docs/**/*.md", "notebooks/*.ipynb", "benchmarks/**/*.py",
                    "jaxtruck/**/*.py", "tests/**/*.py"):
        for path in sorted(ROOT.glob(pattern)):
            if path.name in ("test_compat.py", "_compat.py"):
                continue
            for i, line in enumerate(path.read_text().splitlines(), 1):
                if OLD_IMPORT.search(line):
                    hits.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not hits, "\n".join(hits)


# ------------------------------------------------------------------ the docs' code examples
# Every ```python block of the documentation runs: the blocks of one page in order, in one
# namespace, as a reader would paste them. A block directly after `<!-- not-run: reason -->`
# is left out (a fragment that needs the reader's own file or cluster, or a signature).
DOC_PAGES = sorted((ROOT / "docs").rglob("*.md"))
PYTHON_BLOCK = re.compile(r"^(?:<!--(?P<comment>[^\n]*?)-->\n)?```python\n(?P<code>.*?)^```",
                          re.M | re.S)
NOT_RUN = re.compile(r"\s*not-run\b:?\s*(?P<reason>.*?)\s*$")


def python_blocks(page: Path) -> list[tuple[int, str, str | None]]:
    """(line, code, the not-run reason or None) of each python block of a page."""
    text = page.read_text()
    blocks = []
    for m in PYTHON_BLOCK.finditer(text):
        line = text.count("\n", 0, m.start("code"))  # the line of the fence, 1-based
        marker = NOT_RUN.fullmatch(m.group("comment") or "")
        blocks.append((line, m.group("code"), marker.group("reason") if marker else None))
    return blocks


PAGES_WITH_CODE = [p for p in DOC_PAGES if python_blocks(p)]


def test_the_docs_have_python_examples():
    assert len(PAGES_WITH_CODE) >= 10, PAGES_WITH_CODE
    # every fence that opens a python block is found by the pattern the test runs with
    for page in DOC_PAGES:
        assert page.read_text().count("```python\n") == len(python_blocks(page)), page


def test_every_python_block_of_the_docs_parses_or_says_why_not():
    bad = []
    for page in DOC_PAGES:
        for line, code, reason in python_blocks(page):
            where = f"{page.relative_to(ROOT)}:{line}"
            if reason is not None:
                if not reason:
                    bad.append(f"{where}: a not-run marker without a reason")
                continue
            try:
                ast.parse(code, filename=where)
            except SyntaxError as e:
                bad.append(f"{where}: {e}")
        # a marker anywhere else would skip nothing
        markers = len(re.findall(r"<!--\s*not-run\b", page.read_text()))
        if markers != sum(reason is not None for _, _, reason in python_blocks(page)):
            bad.append(f"{page.relative_to(ROOT)}: a not-run marker not directly before a "
                       "```python block")
    assert not bad, "\n".join(bad)


# pages whose examples run minutes on 2 cores (measured: paper 489 s, estimation 183 s,
# uncertainty 164 s, hybrid 147 s, safety 115 s, sensitivities 71 s; planning compiles the
# reverse-mode ensemble; learning compiles the environment three times, as test_env.py
# does): in the slow suite; the others (about 3 min) in extended
SLOW_PAGES = {"guide/paper", "guide/estimation", "guide/uncertainty", "guide/safety",
              "guide/planning", "guide/hybrid", "guide/sensitivities", "guide/learning"}


def _page_id(page: Path) -> str:
    return str(page.relative_to(ROOT / "docs").with_suffix(""))


@pytest.mark.parametrize("page", [
    pytest.param(p, marks=pytest.mark.slow if _page_id(p) in SLOW_PAGES else pytest.mark.extended)
    for p in PAGES_WITH_CODE], ids=_page_id)
def test_the_python_examples_of_a_docs_page_run(page, tmp_path):
    parts = [f"# {page.relative_to(ROOT)}:{line}\n{code}"
             for line, code, reason in python_blocks(page) if reason is None]
    script = tmp_path / f"{page.stem}.py"
    script.write_text("\n".join(parts))
    (tmp_path / "data").symlink_to(ROOT / "data")  # the examples read data/ from the root
    env = dict(os.environ)
    if "jax_enable_x64" not in script.read_text():
        env["JAX_ENABLE_X64"] = "1"
    env.setdefault("MPLBACKEND", "Agg")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=tmp_path, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
