"""What every command shares: the parser with one-line errors, the options declared once
(`--params`/`--set`, `--scenario`/`--scenario-set`, `--rtol`/`--atol`/`--float32`,
`--devices`, `--out`/`--plot`), reading them into library objects, and writing files."""

import argparse
import sys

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
    p.add_argument("--set", nargs="+", metavar="NAME=VALUE", default=[],
                   help="override parameters by dotted name, SI units (trailer.m=35000)")


def add_scenario(p, default: str, closed_loop_only: bool = False):
    from ..sim import SCENARIOS

    names = [n for n, s in SCENARIOS.items() if s.closed_loop or not closed_loop_only]
    p.add_argument("--scenario", default=default, metavar="NAME|FILE",
                   help=f"a named scenario ({', '.join(names)}), a scenario file (.toml) or a "
                        f"route of x, y points (.csv); default {default}")
    p.add_argument("--scenario-set", nargs="+", metavar="NAME=VALUE", default=[],
                   help="change the scenario's settings, in their units (speed_kmh=60); "
                        "`jaxtruck scenarios` lists them")


def add_solver(p, rtol: float, atol: float):
    p.add_argument("--rtol", type=float, default=rtol, help=f"relative tolerance (default "
                                                            f"{rtol:g})")
    p.add_argument("--atol", type=float, default=atol, help=f"absolute tolerance (default "
                                                            f"{atol:g})")
    p.add_argument("--float32", action="store_true", help="run in float32 (default float64)")


def add_devices(p, what: str):
    p.add_argument("--devices", type=int, default=None,
                   help=f"CPU host devices to split the {what} over (default: one per core; "
                        f"sets XLA_FLAGS=--xla_force_host_platform_device_count before JAX "
                        f"starts, unless XLA_FLAGS already sets it)")


def add_sampling(p, samples: str):
    """--samples (what each sample is) and --seed."""
    p.add_argument("--samples", type=int, default=100, help=samples)
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed, same arrays)")


def add_out(p, out: str, plot: str | None = None):
    p.add_argument("--out", metavar=out, help="write the arrays by name")
    if plot:
        p.add_argument("--plot", metavar=plot, help="write the figures")


def load_params(args):
    """The parameter set of `--params` and `--set` (validated)."""
    from ..io import load_params
    from ..model import TruckParams

    p = load_params(args.params) if args.params else TruckParams.nominal()
    return p.update(args.set) if args.set else p.validate()


def settings(items, what: str = "--scenario-set") -> dict[str, float]:
    """`["speed_kmh=60", ...]` as {name: number}."""
    out = {}
    for item in items:
        name, eq, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise UsageError(f"{what} {item!r} must look like name=number") from None
        if not eq or not name.strip():
            raise UsageError(f"{what} {item!r} must look like name=number")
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


def write_figures(directory, figs: dict) -> None:
    from ..plotting import save_figures

    save_figures(figs, directory)
    print(f"wrote {len(figs)} figures to {directory}/")


def error(message: str) -> int:
    """Print `jaxtruck: error: <message>` on stderr; the exit status 2."""
    print(f"jaxtruck: error: {message}", file=sys.stderr)
    return 2
