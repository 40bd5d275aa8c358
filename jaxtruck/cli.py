"""Command line: `jaxtruck simulate`, `jaxtruck sensitivity` and `jaxtruck params`."""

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
    import jax
    import numpy as np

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
        "versions": _versions(),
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


def _versions():
    import diffrax
    import jax

    from . import __version__

    return {"jaxtruck": __version__, "jax": jax.__version__, "diffrax": diffrax.__version__}


def _cmd_sensitivity(args):
    from pathlib import Path

    import jax
    import numpy as np

    from .io import params_to_toml, save_figure, save_npz
    from .scenarios import get_scenario
    from .sensitivity import importance, sensitivities, speed_steer_sweep

    params = _params(args)
    scenario = get_scenario(args.scenario)
    wrt = tuple(w.strip() for w in args.wrt.split(",") if w.strip())
    if args.closed_loop and scenario.path is None:
        print(f"jaxtruck: error: --closed-loop needs a path scenario; {scenario.name} steers open "
              f"loop by definition (its speed is held by the PI controller either way)",
              file=sys.stderr)
        return 2
    solve = dict(method=args.method, rtol=args.rtol, atol=args.atol)
    timings = {}

    def timed(label, fn, *a, **kw):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*a, **kw))
        timings[label] = round(time.perf_counter() - t0, 3)
        print(f"{label}: {timings[label]:.2f} s (incl. compile)")
        return out

    sens = timed("sensitivities", sensitivities, scenario, params, wrt,
                 open_loop=not args.closed_loop, **solve)
    arrays = sens.arrays()
    if args.closed_loop:
        arrays.update(timed("open-loop sensitivities", sensitivities, scenario, params, wrt,
                            open_loop=True, **solve).arrays(prefix="open_"))
    peak = np.asarray(sens.peak())
    for i, name in enumerate(sens.wrt):
        top = np.argsort(-peak[i])[:3]
        print(f"  {name:24s} [{params.unit_of(name)}] = {float(sens.values[i]):.6g}: largest "
              + ", ".join(f"{sens.names[j]} {peak[i, j]:.3g} {sens.units[j]}" for j in top))
    ranked = None
    if args.rank:
        ranked = importance(timed("ranking (every parameter)", sensitivities, scenario, params,
                                  params.leaf_names(), open_loop=not args.closed_loop, **solve))
        arrays.update(rank_wrt=np.array(ranked.wrt), rank_signals=np.array(ranked.signals),
                      rank_peak=np.asarray(ranked.peak))
        print("importance (peak |p d signal/dp|, top 5 per signal):")
        for sig in ranked.signals:
            print(f"  {sig:10s} " + ", ".join(f"{n} {v:.3g}" for n, v in ranked.ranking(sig)[:5]))
    sweep = None
    if args.sweep:
        speeds, steer = np.arange(20.0, 71.0, 10.0), np.arange(2.0, 13.0, 2.0)
        sweep = timed("speed/steering sweep", speed_steer_sweep, params, speeds, steer,
                      rtol=args.rtol, atol=args.atol)
        arrays.update(sweep_speeds_kmh=speeds, sweep_steer_deg=steer,
                      sweep_ratio_x_t_y_t=np.asarray(sweep.ratio()),
                      sweep_lift_off=np.asarray(sweep.lift_off))
    meta = {"scenario": scenario.name, "method": args.method,
            "loop": "closed" if args.closed_loop else "open", "wrt": list(wrt),
            "units": {**dict(zip(sens.names, sens.units)), "t": "s"},
            "parameter_units": {w: params.unit_of(w) for w in wrt},
            "layout": "t (T,); wrt, values (P,); per signal <name> (T,) nominal, d_<name> "
                      "(P, T) d signal/dp [signal unit/parameter unit], n_<name> (P, T) "
                      "p d signal/dp [signal unit]; open_* the open-loop study with "
                      "--closed-loop; rank_* with --rank; sweep_* with --sweep",
            "solver": {"name": "Tsit5", "rtol": args.rtol, "atol": args.atol},
            "timings_s": timings, "versions": _versions(), "params_toml": params_to_toml(params)}
    if args.out:
        save_npz(args.out, arrays, meta)
        print(f"wrote {args.out}")
    if args.plot:
        from . import plotting as pl

        out = Path(args.plot)
        out.mkdir(parents=True, exist_ok=True)
        figs = {}
        has = set(wrt)
        if "axles.trailer.C_alpha" in has:
            figs["fig2_planar_C_alpha"] = pl.plot_sensitivity_planar(arrays)
        if {"trailer.Ixx", "trailer.Izz"} <= has:
            figs["fig3_angles_inertia"] = pl.plot_sensitivity_angles(arrays)
        if {"trailer.m", "trailer.h"} <= has:
            figs["fig4_angles_mass_height"] = pl.plot_sensitivity_angles(
                arrays, ("trailer.m", "trailer.h"))
        if not figs:  # none of the paper's parameters: angles for the first (up to) two
            figs["angles"] = pl.plot_sensitivity_angles(arrays, wrt[:2])
        if args.closed_loop:
            figs["open_closed"] = pl.plot_open_closed(arrays, wrt, title=scenario.name)
        if ranked is not None:
            order = ranked.order()
            rows = [ranked.wrt.index(n) for n in order]
            figs[f"importance_{scenario.name}"] = pl.plot_importance(
                order, ranked.signals, np.asarray(ranked.relative)[rows],
                title=f"importance on {scenario.name}")
        if sweep is not None:
            figs["sweep_x_t_over_y_t"] = pl.plot_sweep(
                arrays["sweep_speeds_kmh"], arrays["sweep_steer_deg"],
                arrays["sweep_ratio_x_t_y_t"], arrays["sweep_lift_off"])
        for name, fig in figs.items():
            save_figure(fig, out / f"{name}.png")
        print(f"wrote {len(figs)} figures to {out}/")
    return 0


def main(argv=None) -> int:
    import jax

    # float64 is the reference; it must be in force before any array of the package is made
    argv = sys.argv[1:] if argv is None else list(argv)
    jax.config.update("jax_enable_x64", "--float32" not in argv)
    from .params import ParameterError
    from .scenarios import SCENARIOS
    from .sensitivity import METHODS, PAPER_PARAMETERS

    ap = argparse.ArgumentParser(prog="jaxtruck", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)

    def add_params(p):
        p.add_argument("--params", metavar="FILE.toml", help="parameter file (default nominal)")
        p.add_argument("--set", nargs="+", metavar="NAME=VALUE", default=[],
                       help="override parameters by dotted name, SI units (trailer.m=35000)")

    def add_solver(p, rtol, atol):
        p.add_argument("--rtol", type=float, default=rtol)
        p.add_argument("--atol", type=float, default=atol)
        p.add_argument("--float32", action="store_true", help="run in float32 (default float64)")

    sp = sub.add_parser("simulate", help="simulate a scenario and write an npz / plot")
    sp.add_argument("--scenario", default="ramp-steer", choices=sorted(SCENARIOS))
    add_params(sp)
    sp.add_argument("--out", metavar="RUN.npz", help="write t, states, inputs, outputs by name")
    sp.add_argument("--plot", metavar="RUN.png", help="draw the main time series")
    add_solver(sp, 1e-6, 1e-8)
    sp.set_defaults(func=_cmd_simulate)

    ss = sub.add_parser("sensitivity", help="forward sensitivities p dx/dp of a scenario")
    ss.add_argument("--scenario", default="ramp-steer", choices=sorted(SCENARIOS))
    add_params(ss)
    ss.add_argument("--wrt", default=",".join(PAPER_PARAMETERS),
                    help="comma-separated dotted parameter names (default: the paper's six)")
    ss.add_argument("--method", default="jacfwd", choices=METHODS,
                    help="jacfwd through the solver (default), the implicit-form sensitivity "
                         "ODE, or central differences")
    ss.add_argument("--closed-loop", action="store_true",
                    help="controllers react (path scenarios); also computes the open-loop "
                         "study (open_* arrays) and draws both side by side")
    ss.add_argument("--rank", action="store_true",
                    help="also rank every parameter of the model by its peak normalised effect")
    ss.add_argument("--sweep", action="store_true",
                    help="also the x_t/y_t sensitivity ratio to C_alpha,s over speed and steering")
    ss.add_argument("--out", metavar="SENS.npz", help="write the arrays by name")
    ss.add_argument("--plot", metavar="DIR", help="write the figures into DIR")
    add_solver(ss, 1e-8, 1e-10)
    ss.set_defaults(func=_cmd_sensitivity)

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
