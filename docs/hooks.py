"""Build hooks of the documentation site (`mkdocs build`), so that no page can drift:

- the API reference pages (`api/<subpackage>.md`, `api/jaxtruck.md`) are made from the public
  names each subpackage exports, grouped by the module that defines them, each rendered from
  its docstring by mkdocstrings;
- the notebooks of `notebooks/` become the pages `examples/<name>.ipynb`, executed at build
  time (unless `extra.execute_notebooks` is false) several at once, one kernel per core, since
  a notebook's run is mostly single-threaded compilation; mkdocs-jupyter renders the executed
  copies (and offers them, with their outputs, for download);
- a line `<!-- generated: NAME -->` is replaced by the table `NAME` of `docs/tables.py`, made
  from the committed JSON in `docs/data/` (an unknown name fails the build);
- the figures of `FIGURES` (`assets/generated/<name>.png`) are drawn from the same JSON by
  jaxtruck's plotting functions, so that no figure is committed.
"""

import concurrent.futures
import importlib
import inspect
import os
import re
import shutil
import sys
import tempfile
from pathlib import Path

import griffe
from mkdocs.exceptions import PluginError
from mkdocs.plugins import event_priority
from mkdocs.structure.files import File, Files


ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "docs"))
import tables  # noqa: E402


SUBPACKAGES = ("model", "sim", "io", "uncertainty", "safety", "estimation", "plotting",
               "paper", "env", "cli")  # the flow of data: each uses only those before it
# section titles of the defining modules, in the order of the pages; a module not named here
# comes last, titled by its file name
TITLES = {
    "model._params": "Parameters", "model._fields": "Parameter fields and names",
    "model._state": "State and input", "model._tyres": "Tyres",
    "model._vehicle": "The vehicle", "model._residual": "Learned residuals (hybrid model)",
    "model._validation": "Validation", "model._kinematics": "Kinematics",
    "sim._simulate": "simulate", "sim._config": "Solver settings",
    "sim._solvers": "Fixed-step solvers", "sim._scenario": "Scenarios",
    "sim._catalogue": "Named scenarios", "sim._routes": "Routes of one's own",
    "sim._run": "One run, as the command line writes it", "sim._paths": "Paths",
    "sim._signals": "Signals", "sim._controllers": "Controllers",
    "uncertainty._distributions": "Distributions", "uncertainty._rollout": "Ensembles",
    "uncertainty._protocol": "The paper's horizon predictions",
    "uncertainty._propagation": "Propagation beyond sampling",
    "uncertainty._sensitivity": "Sensitivities", "uncertainty._studies": "Sensitivity studies",
    "uncertainty._sweep": "Sweeps", "safety._indicators": "Indicators and warning levels",
    "safety._adaptation": "Speed adaptation", "safety._evaluation": "Evaluation on unknown plants",
    "estimation._experiment": "Experiments", "estimation._problem": "The estimation problem",
    "estimation._fit": "fit", "estimation._result": "Results",
    "estimation._synthetic": "Synthetic recordings", "io._files": "Files written atomically",
    "io._params_toml": "Parameter files (TOML)", "io._recordings": "Recordings",
    "io._scenarios": "Routes and scenario files", "io._schema": "Layouts as data",
    "io._layouts": "The layouts", "paper._sizes": "Studies and sizes",
    "paper._report": "Verdicts and the report", "paper._claims": "Claims",
    "paper._runner": "Running the paper", "paper._stages": "Stages",
    "plotting._style": "Style and saving", "plotting._runs": "Runs",
    "plotting._sensitivity": "Sensitivities", "plotting._uncertainty": "Predictions",
    "plotting._adaptation": "Speed adaptation", "plotting._sets": "Figure sets",
    "plotting._animate": "Plan view and animation", "plotting._learning": "Learning curves",
    "env._env": "The environment", "env._gym": "Gymnasium environments",
    "env._learn": "Policy learning by gradient",
}
MARKER = re.compile(r"^<!-- generated: ([a-z0-9-]+) -->$", re.M)


def public_names(module) -> list[str]:
    """The names a module exports: its public attributes that are not submodules."""
    return [n for n, v in vars(module).items()
            if not n.startswith("_") and not inspect.ismodule(v)]


def _package():
    return griffe.load("jaxtruck", search_paths=[str(ROOT)], resolve_aliases=True,
                       resolve_external=False)


def _target(g, name: str):
    """The object `g.name` stands for (through re-exports)."""
    member = g.members[name]
    return member.final_target if member.is_alias else member


def _home(g, name: str) -> str:
    """Dotted path (below `jaxtruck.`) of the module that defines `g.name`."""
    return _target(g, name).parent.path.removeprefix("jaxtruck.")


def _line(g, name: str) -> int:
    return _target(g, name).lineno or 0


def _first_paragraph(doc: str | None) -> str:
    return (doc or "").strip().split("\n\n")[0].replace("\n", " ")


def subpackage_page(pkg, sub: str) -> str:
    """`api/<sub>.md`: the subpackage's docstring, then its names by defining module."""
    runtime = importlib.import_module(f"jaxtruck.{sub}")
    g = pkg[sub]
    groups: dict[str, list[str]] = {}
    for name in public_names(runtime):
        groups.setdefault(_home(g, name), []).append(name)
    for names in groups.values():  # in the order of the defining module's source
        names.sort(key=lambda n: _line(g, n))
    out = [f"# jaxtruck.{sub}", "", f"::: jaxtruck.{sub}", "    options:",
           "      show_root_heading: false", "      members: false", ""]
    order = list(TITLES)
    for home, names in sorted(groups.items(), key=lambda kv: (
            order.index(kv[0]) if kv[0] in order else len(order))):
        mod = pkg[home] if home != sub else g
        title = TITLES.get(home, home.rsplit(".", 1)[-1].strip("_").replace("_", " ").title())
        out += [f"## {title}", ""]
        if home != sub:
            out += [_first_paragraph(mod.docstring.value if mod.docstring else ""), ""]
        out += [f"::: jaxtruck.{sub}.{n}" for n in names]
        out.append("")
    return "\n".join(out)


def package_page(pkg) -> str:
    """`api/jaxtruck.md`: what the package defines itself, and where its re-exports live."""
    import jaxtruck

    subs = {s: importlib.import_module(f"jaxtruck.{s}") for s in SUBPACKAGES}
    own, moved = [], []
    for name in public_names(jaxtruck):
        where = next((s for s, m in subs.items()
                      if name in vars(m) and vars(m)[name] is getattr(jaxtruck, name)), None)
        (moved if where else own).append((name, where))
    out = ["# jaxtruck", "", "::: jaxtruck", "    options:", "      show_root_heading: false",
           "      members: false", "", "## Defined here", ""]
    out += [f"::: jaxtruck.{n}" for n, _ in own if not n.isupper()]
    consts = [n for n, _ in own if n.isupper()]
    if consts:
        out += ["", "Constants: " + ", ".join(
            f"`{n}` = `{getattr(jaxtruck, n)!r}`" for n in consts) + "."]
    out += ["", "## Re-exported", "",
            "The package re-exports the names most scripts need; each is documented once, "
            "in its subpackage.", "", "| name | documented in |", "|---|---|"]
    out += [f"| [`jaxtruck.{n}`]({s}.md#jaxtruck.{s}.{n}) | `jaxtruck.{s}` |" for n, s in moved]
    return "\n".join(out) + "\n"


def api_overview() -> str:
    """The table of subpackages on `api/index.md`."""
    rows = ["| subpackage | what it holds | names |", "|---|---|---|"]
    for sub in SUBPACKAGES:
        m = importlib.import_module(f"jaxtruck.{sub}")
        rows.append(f"| [`jaxtruck.{sub}`]({sub}.md) | {_first_paragraph(m.__doc__)} | "
                    f"{len(public_names(m))} |")
    return "\n".join(rows)


def _learning_figure() -> bytes:
    import io
    import json

    import matplotlib.pyplot as plt

    from jaxtruck.plotting import plot_learning_curves

    d = json.loads(tables.LEARN_COMPARE.read_text())
    fig = plot_learning_curves({"APG": d["apg"]["curve"], "PPO (rejax)": d["ppo"]["curve"]},
                               title="increasing curve, randomised trailers: "
                                     "docs/data/learn-compare.json")
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


FIGURES = {"learning-apg-ppo": _learning_figure}
"""The figures made at build time: name -> a function returning PNG bytes."""


def _execute(nb: Path, out: Path) -> Path:
    """Run the notebook `nb` in its own directory and write the executed copy into `out`;
    a cell that raises fails the build, naming the notebook and the cell's error."""
    import nbclient
    import nbformat

    notebook = nbformat.read(nb, as_version=4)
    client = nbclient.NotebookClient(notebook, timeout=None, allow_errors=False,
                                     resources={"metadata": {"path": str(nb.parent)}})
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as err:
        raise PluginError(f"notebooks/{nb.name}: a cell raised\n{err}") from None
    path = out / nb.name
    nbformat.write(notebook, path)
    return path


_EXECUTED: list[Path] = []  # the temporary folders of executed notebooks, removed after a build


def notebooks(config) -> list[Path]:
    """The notebooks' sources, or their executed copies when `extra.execute_notebooks` is
    true, run one kernel per core (at most)."""
    sources = sorted((ROOT / "notebooks").glob("*.ipynb"))
    if not config["extra"].get("execute_notebooks", True):
        return sources
    out = Path(tempfile.mkdtemp(prefix="jaxtruck-notebooks-"))
    _EXECUTED.append(out)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    # the last notebooks take longest (the planner's and the environment's gradients compile
    # for minutes), so they start first and the shorter ones fill in beside them; the first
    # that fails ends the build, and the ones not started yet never start
    pool = concurrent.futures.ThreadPoolExecutor(max(1, min(cores or 1, len(sources))))
    try:
        done = {nb: pool.submit(_execute, nb, out) for nb in reversed(sources)}
        finished, _ = concurrent.futures.wait(
            done.values(), return_when=concurrent.futures.FIRST_EXCEPTION)
        for future in finished:
            future.result()  # raises the first failure, if any
        return [done[nb].result() for nb in sources]
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def on_post_build(config) -> None:
    while _EXECUTED:
        shutil.rmtree(_EXECUTED.pop(), ignore_errors=True)


def on_build_error(error) -> None:
    on_post_build(None)


@event_priority(100)  # before mkdocs-jupyter wraps the notebooks' files
def on_files(files: Files, config) -> Files:
    pkg = _package()
    pages = {f"api/{s}.md": subpackage_page(pkg, s) for s in SUBPACKAGES}
    pages["api/jaxtruck.md"] = package_page(pkg)
    for uri, text in pages.items():
        files.append(File.generated(config, uri, content=text))
    for nb in notebooks(config):
        files.append(File.generated(config, f"examples/{nb.name}", abs_src_path=str(nb)))
    for name, draw in FIGURES.items():
        files.append(File.generated(config, f"assets/generated/{name}.png", content=draw()))
    return files


@event_priority(100)  # before mkdocs-jupyter reads the page
def on_pre_page(page, config, files):
    # mkdocs-jupyter's wrapper of a file made outside docs/ loses its source path; restore it
    inner = getattr(page.file, "file", None)
    if inner is not None and page.file.abs_src_path is None:
        page.file.abs_src_path = inner.abs_src_path
    return page


def on_page_markdown(markdown: str, page, config, files) -> str:
    def fill(m: re.Match) -> str:
        name = m.group(1)
        if name == "api-overview":
            return api_overview()
        try:
            return tables.make(name)
        except KeyError:
            raise PluginError(f"{page.file.src_uri}: no generated table named {name!r} "
                              f"(known: api-overview, {', '.join(tables.NAMES)})") from None

    return MARKER.sub(fill, markdown)
