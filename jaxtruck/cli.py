"""Command line: `jaxtruck simulate` and `jaxtruck params`."""

import argparse
import sys
import time


def _params(args):
    from .io import load_params
    from .params import TruckParams

    p = load_params(args.params) if args.params else TruckParams.nominal()
    return p.update(args.set) if args.set else p.validate()


def _cmd_params(args):
    from .io import params_to_toml

    sys.stdout.write(params_to_toml(_params(args)))
    return 0


def _cmd_simulate(args):
    import diffrax
    import jax
    import numpy as np

    from . import __version__
    from .io import params_to_toml, save_figure, save_npz
    from .model import OUTPUT_UNITS, TractorSemitrailer, output_names
    from .scenarios import get_scenario
    from .simulate import PATH_OUTPUT_UNITS, simulate, trajectory_columns
    from .state import INPUT_NAMES, INPUT_UNITS, state_units

    params = _params(args)
    scenario = get_scenario(args.scenario)
    t0 = time.perf_counter()
    traj = simulate(TractorSemitrailer(), scenario, params, rtol=args.rtol, atol=args.atol,
                    throw=False)
    jax.block_until_ready(traj.x)
    wall = time.perf_counter() - t0
    ok = bool(traj.success)
    cols = trajectory_columns(traj, params)
    meta = {
        "scenario": scenario.name, "duration_s": scenario.duration,
        "solver": {"name": "Tsit5", "rtol": args.rtol, "atol": args.atol,
                   "num_steps": int(traj.num_steps),
                   "num_rejected_steps": int(traj.num_rejected_steps),
                   "result": "successful" if ok else str(traj.result)},
        "dtype": "float32" if args.float32 else "float64",
        "versions": {"jaxtruck": __version__, "jax": jax.__version__,
                     "diffrax": diffrax.__version__},
        "params_toml": params_to_toml(params),
        "state_names": list(traj.state_names), "input_names": list(INPUT_NAMES),
        "units": {**dict(zip(traj.state_names, state_units(params.axles))),
                  **dict(zip(INPUT_NAMES, INPUT_UNITS)),
                  **{n: OUTPUT_UNITS[f] for f, names in output_names(params).items()
                     for n in names}, "t": "s"},
    }
    if scenario.path is not None:
        meta["units"].update(PATH_OUTPUT_UNITS)
        meta["path"] = {"lane_width_m": scenario.path.lane_width,
                        "arrays": ["path_s", "path_x", "path_y", "path_heading"]}
    if args.out:
        extra = {} if scenario.path is None else {
            f"path_{k}": np.asarray(getattr(scenario.path, k)) for k in ("s", "x", "y", "heading")}
        save_npz(args.out, {**cols, **extra}, meta)
        print(f"wrote {args.out}")
    if args.plot:
        from .plotting import plot_closed_loop, plot_trajectory

        title = f"jaxtruck: {scenario.name}"
        if scenario.path is None:
            fig = plot_trajectory(cols, title=title)
        else:
            path = scenario.path
            outline = {u: tuple(float(getattr(getattr(params, u), f)) for f in
                                ("x_G", "x_front", "x_rear", "width"))
                       for u in ("tractor", "trailer")}
            fig = plot_closed_loop(cols, (np.asarray(path.x), np.asarray(path.y)),
                                   np.asarray(path.heading), path.lane_width, outline,
                                   title=title)
        save_figure(fig, args.plot)
        print(f"wrote {args.plot}")
    ltr = max(abs(cols["LTR_t"]).max(), abs(cols["LTR_s"]).max())
    line = (f"{scenario.name}: {'ok' if ok else 'FAILED'}, {int(traj.num_steps)} steps, "
            f"{wall:.2f} s wall (incl. compile); speed {cols['vx'].min() * 3.6:.2f}-"
            f"{cols['vx'].max() * 3.6:.2f} km/h, peak |LTR| {ltr:.3f}")
    if scenario.path is not None:
        lat = cols["lateral_t"]
        line += (f", tractor lateral deviation RMS {np.sqrt(np.mean(lat**2)):.3f} m, max "
                 f"{np.abs(lat).max():.3f} m")
    print(line)
    return 0 if ok else 1


def main(argv=None) -> int:
    import jax

    # float64 is the reference; it must be in force before any array of the package is made
    argv = sys.argv[1:] if argv is None else list(argv)
    jax.config.update("jax_enable_x64", "--float32" not in argv)
    from .params import ParameterError
    from .scenarios import SCENARIOS

    ap = argparse.ArgumentParser(prog="jaxtruck", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)

    def add_params(p):
        p.add_argument("--params", metavar="FILE.toml", help="parameter file (default nominal)")
        p.add_argument("--set", nargs="+", metavar="NAME=VALUE", default=[],
                       help="override parameters by dotted name, SI units (trailer.m=35000)")

    sp = sub.add_parser("simulate", help="simulate a scenario and write an npz / plot")
    sp.add_argument("--scenario", default="ramp-steer", choices=sorted(SCENARIOS))
    add_params(sp)
    sp.add_argument("--out", metavar="RUN.npz", help="write t, states, inputs, outputs by name")
    sp.add_argument("--plot", metavar="RUN.png", help="draw the main time series")
    sp.add_argument("--rtol", type=float, default=1e-6)
    sp.add_argument("--atol", type=float, default=1e-8)
    sp.add_argument("--float32", action="store_true", help="run in float32 (default float64)")
    sp.set_defaults(func=_cmd_simulate)

    pp = sub.add_parser("params", help="print the (nominal or given) parameters as TOML")
    add_params(pp)
    pp.set_defaults(func=_cmd_params)

    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except ParameterError as e:
        print(f"jaxtruck: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
