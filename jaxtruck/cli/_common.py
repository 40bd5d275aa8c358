"""What every command shares: the parser with one-line errors, the options declared once
(`--params`/`--set`, `--scenario`/`--scenario-set`, `--rtol`/`--atol`/`--float32`,
`--devices`, `--out`/`--plot`, `--progress`/`--quiet`), the checks of output paths made before
any computation, reading the options into library objects, and writing files."""

import argparse
import math
import os
import sys
import time
from pathlib import Path

from .._errors import InputError


class UsageError(InputError):
    """A command-line argument that cannot be used; main prints the message on one line and
    exits with status 2."""


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors that say where the help is."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}; see `{self.prog} --help`\n")


def add_params(p):
    p.add_argument("--params", metavar="FILE.toml", help="parameter file (default nominal)")
    p.add_argument("--set", nargs="+", action="extend", metavar="NAME=VALUE", default=[],
                   help="override parameters by dotted name, SI units (trailer.m=35000)")


def add_scenario(p, default: str, closed_loop_only: bool = False):
    from ..sim import SCENARIOS

    names = [n for n, s in SCENARIOS.items() if s.closed_loop or not closed_loop_only]
    p.add_argument("--scenario", default=default, metavar="NAME|FILE",
                   help=f"a named scenario ({', '.join(names)}), a scenario file (.toml) or a "
                        f"route of x, y points (.csv); default {default}")
    p.add_argument("--scenario-set", nargs="+", action="extend", metavar="NAME=VALUE",
                   default=[],
                   help="change the scenario's settings, in their units (speed_kmh=60); "
                        "`jaxtruck scenarios` lists them")


def add_tyres(p):
    p.add_argument("--tyres", default="linear", metavar="linear|fiala|mf|FILE.tir",
                   help="the tyre model: linear (the paper's, default), fiala (brush tyre with a "
                        "friction ellipse on the parameter set's stiffnesses and mu), mf (the "
                        "shipped Magic Formula truck tyre matched to those stiffnesses) or a "
                        "Magic Formula .tir file as it is; the road friction mu scales the "
                        "peak friction of the saturating ones")


def model(args, params=None):
    """The `TractorSemitrailer` with the tyre of `--tyres` (read and checked: a bad name or
    file is a one-line error before any computation), on every axle group whose `tyre_model`
    in `params` (the parameter file) names none."""
    from ..model import TractorSemitrailer, group_tyres, tyre_model

    tyre = tyre_model(getattr(args, "tyres", "linear"))
    return TractorSemitrailer(tyre=tyre if params is None else group_tyres(params.axles, tyre))


def add_solver(p, rtol: float, atol: float):
    p.add_argument("--rtol", type=float, default=rtol, help=f"relative tolerance, > 0 and < 1 "
                                                            f"(default {rtol:g})")
    p.add_argument("--atol", type=float, default=atol, help=f"absolute tolerance, > 0 "
                                                            f"(default {atol:g})")
    p.add_argument("--float32", action="store_true", help="run in float32 (default float64)")


def add_devices(p, what: str):
    p.add_argument("--devices", type=int, default=None,
                   help=f"CPU host devices to split the {what} over (default: one per core; "
                        f"sets XLA_FLAGS=--xla_force_host_platform_device_count before JAX "
                        f"starts, unless XLA_FLAGS already sets it)")


NO_SOLVES = ("bench", "params", "scenarios")  # commands that compile no solve (bench: its own)


def add_host_options(sub) -> None:
    """`--fused-loops` on every command that compiles solves (`configure_host(fused_loops=True)`,
    set by `jaxtruck.cli._configure`)."""
    for name, p in sub.choices.items():
        if name not in NO_SOLVES:
            p.add_argument("--fused-loops", action="store_true",
                           help="have XLA compile each solve's step loop into one kernel: "
                                "solves and their derivatives run several times faster, "
                                "compiling takes up to about twice as long, so it pays where "
                                "the same solves run many times (default off)")


def add_sampling(p, samples: str):
    """--samples (what each sample is) and --seed."""
    p.add_argument("--samples", type=int, default=100, help=samples)
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed, same arrays)")


def add_out(p, out: str, plot: str | None = None):
    p.add_argument("--out", metavar=out, help="write the arrays by name")
    if plot:
        p.add_argument("--plot", metavar=plot, help="write the figures")


def add_progress(p):
    """--progress / --quiet: what a long command says on stderr while it works."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--progress", action="store_true", default=None,
                   help="say on stderr what runs (stages, compilation, steps); the default on "
                        "a terminal")
    g.add_argument("--quiet", action="store_true",
                   help="say nothing while working (the default when stderr is not a "
                        "terminal); results and errors are still printed")


def progress_enabled(args) -> bool:
    """Progress on stderr: `--progress`, else on a terminal unless `--quiet`."""
    if getattr(args, "quiet", False):
        return False
    if getattr(args, "progress", None):
        return True
    return sys.stderr.isatty()


class Status:
    """Progress lines on stderr (`jaxtruck: <what> ...`, then the seconds it took), when
    enabled."""

    def __init__(self, enabled: bool, stream=None):
        self.enabled, self.stream = enabled, stream
        self._t0: float | None = None

    def __call__(self, message: str) -> None:
        """Announce a stage (closing the previous one)."""
        self.done()
        if self.enabled:
            out = self.stream or sys.stderr
            out.write(f"jaxtruck: {message} ...\n")
            out.flush()
            self._t0 = time.perf_counter()

    def done(self) -> None:
        if self.enabled and self._t0 is not None:
            out = self.stream or sys.stderr
            out.write(f"jaxtruck:   done in {time.perf_counter() - self._t0:.1f} s\n")
            out.flush()
        self._t0 = None


def status(args) -> Status:
    return Status(progress_enabled(args))


COMPILES = "compiles on the first run of a shape: up to minutes on 2 cores"


# ------------------------------------------------------------------- output paths
def _writable_folder(path: Path, flag: str, given) -> None:
    """The nearest existing folder above `path` must be a folder this user can write to."""
    folder = path.parent if str(path.parent) else Path(".")
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise UsageError(f"{flag} {given}: {folder} is a file, not a folder; choose a folder "
                         f"you can write to")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {given}: cannot write into {folder} (permission denied); "
                         f"choose a folder you can write to")


def check_file_out(flag: str, given, figure: bool = False) -> None:
    """Before any computation: the output file `given` of `flag` can be written (not a folder,
    in a folder this user can write to; a `figure` in a format matplotlib writes)."""
    if given is None:
        return
    path = Path(given)
    if path.is_dir():
        raise UsageError(f"{flag} {given} is a folder; give a file name "
                         f"(for example {path / 'out.npz'})")
    suffix = path.suffix.lower()
    if figure:
        from ..plotting import figure_formats

        formats = figure_formats()
        if suffix.lstrip(".") not in formats:
            kind = repr(suffix) if suffix else "a name without a suffix"
            raise UsageError(f"{flag} {given}: matplotlib cannot write a figure as {kind}; "
                             f"use one of {', '.join('.' + f for f in sorted(formats))}")
    _writable_folder(path, flag, given)


def check_dir_out(flag: str, given) -> None:
    """Before any computation: `given` is (or can become) a folder this user can write to."""
    if given is None:
        return
    path = Path(given)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag} {given} is a file, not a folder; give a folder name (it is "
                         f"created if missing)")
    if path.is_dir():
        if not os.access(path, os.W_OK | os.X_OK):
            raise UsageError(f"{flag} {given}: cannot write into it (permission denied); "
                             f"choose a folder you can write to")
        return
    _writable_folder(path / "x", flag, given)


def check_args(args, files=(), figures=(), dirs=()) -> None:
    """Before any computation: the solver tolerances and every output path (`files`: npz,
    TOML or JSON files; `figures`: figure files; `dirs`: folders), by their `args` names."""
    check_solver(args)
    for name in files:
        check_file_out(f"--{name}", getattr(args, name))
    for name in figures:
        check_file_out(f"--{name}", getattr(args, name), figure=True)
    for name in dirs:
        check_dir_out(f"--{name}", getattr(args, name))
    given = [Path(getattr(args, n)).resolve() for n in (*files, *figures, *dirs)
             if getattr(args, n) is not None]
    if len(set(given)) != len(given):
        raise UsageError("two outputs name the same path; give each its own")


def check_solver(args) -> None:
    """--rtol / --atol: positive, finite, rtol < 1."""
    if not hasattr(args, "rtol"):
        return
    for flag, v in (("--rtol", args.rtol), ("--atol", args.atol)):
        if not (math.isfinite(v) and v > 0):
            raise UsageError(f"{flag} must be a number > 0 (a tolerance), got {v:g}")
    if not args.rtol < 1:
        raise UsageError(f"--rtol must be < 1 (a relative tolerance), got {args.rtol:g}")


def load_params(args):
    """The parameter set of `--params` and `--set` (validated)."""
    from ..io import load_params
    from ..model import TruckParams

    p = load_params(args.params) if args.params else TruckParams.nominal()
    return p.update(args.set) if args.set else p.validate()


def settings(items, what: str = "--scenario-set") -> dict[str, float]:
    """`["speed_kmh=60", ...]` as {name: number}; a name given twice is an error."""
    out = {}
    for item in items:
        name, eq, value = item.partition("=")
        if not eq or not name.strip():
            raise UsageError(f"{what} {item!r} must look like name=number")
        if name.strip() in out:
            raise UsageError(f"{what} sets {name.strip()} twice; give each name once")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise UsageError(f"{what} {item!r} must look like name=number") from None
    return out


def scenario(args):
    """The scenario of `--scenario` (a name, a .toml file or a .csv route) with
    `--scenario-set`."""
    from ..io import scenario_from

    return scenario_from(args.scenario, **settings(args.scenario_set))


def solve(args):
    """The `SolveConfig` of `--rtol` and `--atol`."""
    from ..sim import SolveConfig

    return SolveConfig(rtol=args.rtol, atol=args.atol)


def names(text: str) -> tuple[str, ...]:
    """A comma-separated list, stripped, empties dropped."""
    return tuple(w.strip() for w in text.split(",") if w.strip())


def floats(text: str, what: str) -> list[float]:
    try:
        return [float(v) for v in names(text)]
    except ValueError:
        raise UsageError(f"{what} must be comma-separated numbers, got {text!r}") from None


def fractions(text: str, flag: str, closed: bool = False) -> list[float]:
    """Comma-separated distinct numbers in (0, 1) (`closed`: [0, 1]), at least one."""
    v = floats(text, flag)
    inside = (lambda x: 0 <= x <= 1) if closed else (lambda x: 0 < x < 1)
    if not v or not all(inside(x) for x in v):
        raise UsageError(f"{flag} values must lie in {'[0, 1]' if closed else '(0, 1)'} "
                         f"(fractions), got {text!r}")
    if len(set(v)) != len(v):
        raise UsageError(f"{flag} names a value twice: {text!r}")
    return v


def state_list(text: str, params, flag: str = "--states") -> tuple[str, ...] | None:
    """`all` (None) or comma-separated state names of the parameter set's layout."""
    from ..model import state_names

    if text == "all":
        return None
    known, states = state_names(params.axles), names(text)
    unknown = [s for s in states if s not in known]
    if unknown or not states:
        raise UsageError(f"{flag}: unknown states {unknown}; known: {', '.join(known)}")
    return states


def positive(**values):
    """Each `--flag` of `values` (name with _ for -: (value, unit)) must be a number > 0."""
    for flag, (v, unit) in values.items():
        if not v > 0:
            raise UsageError(f"--{flag.replace('_', '-')} must be > 0 [{unit}], got {v:g}")


def at_least(one: int, **values):
    for flag, v in values.items():
        if v < one:
            raise UsageError(f"--{flag.replace('_', '-')} must be >= {one}, got {v}")


def run_metadata(args, params, scenario=None, **more) -> dict:
    """The metadata every file of a command carries: versions, dtype, the parameter set, the
    solver, the scenario and its settings; `more` added."""
    from .._versions import versions
    from ..io import params_to_toml

    meta = {"versions": versions(), "dtype": "float32" if args.float32 else "float64",
            "params_toml": params_to_toml(params)}
    if hasattr(args, "tyres"):
        meta["tyres"] = args.tyres
        named = params.axles.tyre_models or (None,) * params.axles.n
        if any(named):  # the parameter file's tyre_model per group, --tyres for the others
            meta["tyres_by_group"] = {g: m or args.tyres for g, m in zip(params.axles.names,
                                                                         named)}
    if hasattr(args, "rtol"):
        meta["solver"] = {"name": "Tsit5", "rtol": args.rtol, "atol": args.atol}
    if scenario is not None:
        meta.update(scenario=scenario.name, scenario_settings=dict(scenario.settings))
    return {**meta, **more}


def devices_metadata() -> dict:
    import jax

    return {"devices": [str(d) for d in jax.devices()]}


def write_npz(path, arrays: dict, metadata: dict, layout=None) -> None:
    """Write an npz (atomically) with its metadata (and its layout's text), and say so."""
    from ..io import save_npz

    if layout is not None:
        metadata = {**metadata, "layout": layout.text()}
    save_npz(path, arrays, metadata)
    print(f"wrote {path}")


def figures(function: str, *args, **kwargs) -> dict:
    """`jaxtruck.plotting.<function>(*args, **kwargs)`, importing matplotlib only now."""
    from .. import plotting

    return getattr(plotting, function)(*args, **kwargs)


def write_outputs(args, arrays: dict, layout, metadata, figures=None) -> None:
    """`--plot`'s figures (`figures()`: {name: Figure}) drawn first, so that a failing plot
    writes nothing; then `--out`'s npz (`metadata()`), then the figures."""
    figs = figures() if args.plot and figures is not None else None
    if args.out:
        write_npz(args.out, arrays, metadata(), layout)
    if figs is not None:
        write_figures(args.plot, figs)


def write_figures(directory, figs: dict) -> None:
    from ..plotting import save_figures

    save_figures(figs, directory)
    print(f"wrote {len(figs)} figures to {directory}/")


def error(message: str) -> int:
    """Print `jaxtruck: error: <message>` on stderr; the exit status 2."""
    print(f"jaxtruck: error: {message}", file=sys.stderr)
    return 2
