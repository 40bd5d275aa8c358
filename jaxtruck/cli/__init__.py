"""The command line: `jaxtruck paper`, `simulate`, `sensitivity`, `predict`, `warn`, `plan`,
`make-data`, `fit`, `params`, `scenarios` (and the deprecated `bench`).

Each command is a module with `register(subparsers)` and `run(args) -> int`: it checks its
arguments and output paths, calls one library function, prints and writes. Bad input anywhere
(`InputError`: a parameter, a scenario setting, a file, an argument) is one line on stderr and
exit status 2, before any computation starts; a warning (a value outside its typical range) is
one line too. Ctrl-C is one line and exit status 130 (`_interrupt`).

Exit status: 0 done; 1 a solve failed (nothing written unless `--keep-failed`); 2 bad input;
3 (`simulate`) solved, but the run left the model's regime (a wheel lifted off, a wheel's speed
fell below the tyre model's floor, or the truck reversed): its results are written, and the
summary says where and from when; 130 interrupted.
"""

import os
import sys
import warnings

from .._errors import InputError
from . import (
    _bench,
    _common,
    _fit,
    _interrupt,
    _learn,
    _make_data,
    _paper,
    _params,
    _plan,
    _predict,
    _sensitivity,
    _simulate,
    _warn,
)


COMMANDS = (_paper, _simulate, _sensitivity, _predict, _warn, _plan, _learn, _make_data, _fit,
            _bench, _params)
SHARDED = ("predict", "warn", "plan", "paper")  # commands that split samples over host devices

DESCRIPTION = (
    "jaxtruck: a differentiable 8-DOF tractor-semitrailer simulator (JAX, Equinox, Diffrax) "
    "after Westny, Olofsson & Frisk. Start with `jaxtruck paper --quick` (every figure of the "
    "paper and a report of its claims, a few minutes), then `jaxtruck simulate --scenario "
    "increasing-curve --plot run.png`. `jaxtruck <command> --help` explains each command; SI "
    "units throughout, parameters by dotted name (`jaxtruck params` lists them), scenarios "
    "and their settings by name (`jaxtruck scenarios`).")


def parser() -> _common.Parser:
    """The argument parser of every command."""
    ap = _common.Parser(prog="jaxtruck", allow_abbrev=False, description=DESCRIPTION)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for command in COMMANDS:
        command.register(sub)
    _common.add_host_options(sub)
    return ap


def _configure(args) -> None:
    """Before JAX starts its backend: the precision, and the CPU backend's settings (host
    devices for the commands that shard, one per core by default; the model's small dots out
    of YNNPACK for every command; fused loops with --fused-loops). An XLA_FLAGS set by the
    user wins."""
    import jax

    from .._host import cores, host_flags

    jax.config.update("jax_enable_x64", not getattr(args, "float32", False))
    n = None
    if args.cmd in SHARDED:
        n = cores() if args.devices is None else args.devices
        if n < 1:
            raise _common.UsageError(f"--devices must be an integer >= 1, got {n}")
    os.environ["XLA_FLAGS"] = host_flags(n, fused_loops=getattr(args, "fused_loops", False))


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    text = " ".join(str(message).split())
    print(f"jaxtruck: warning: {text}", file=sys.stderr if file is None else file)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["bench"]:  # every further argument is the suite's (argparse would eat
        return _bench.run(argv[1:])  # its --help); the suite sets its own XLA flags
    args = parser().parse_args(argv)
    args.argv = argv  # the command line as given, for the files' metadata
    # the paper's runner stops its worker processes itself: give it time
    _interrupt.install(grace=20.0 if args.cmd == "paper" else 1.0, cleanup=args.cmd == "paper")
    shown = warnings.showwarning
    warnings.showwarning = _one_line_warning
    try:
        _configure(args)
        return args.func(args)
    except InputError as e:
        return _common.error(str(e))
    except OSError as e:  # an output (or input) path that cannot be used
        where = f" {e.filename}" if e.filename else ""
        return _common.error(f"cannot use{where}: {e.strerror or e}; check the path, or "
                             f"choose a folder you can write to")
    except KeyboardInterrupt:
        _interrupt.handled()
        sys.stdout.flush()
        print(_interrupt.MESSAGE, file=sys.stderr, flush=True)
        return 130
    finally:
        warnings.showwarning = shown
        _interrupt.uninstall()
