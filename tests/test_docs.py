"""The front page and the documentation: the README's example runs as written, the quick start
keeps its two commands, every generated table of the site can be made from the committed
JSON, and no text of the project speaks of how it was made."""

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


def test_the_claims_table_says_where_it_came_from():
    text = tables.make("paper-claims")
    report = tables._load(tables.PAPER)
    assert report["meta"]["size"] == "full"
    assert f"written by `{report['meta']['command']}`" in text
    for claim in report["claims"]:
        assert f"`{claim['id']}`" in text and claim["verdict"] in text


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
