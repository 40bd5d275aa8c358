"""Command line: `jaxtruck paper`, `simulate`, `sensitivity`, `predict`, `warn`, `make-data`,
`fit`, `bench` and `params`."""

import argparse
import sys
import time


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors that say where the help is."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}; see `{self.prog} --help`\n")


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


def _save_figures(directory, figs: dict):
    """Write each figure of `figs` as `<directory>/<name>.png` (atomically)."""
    from pathlib import Path

    from .io import save_figure

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    for name, fig in figs.items():
        save_figure(fig, out / f"{name}.png")
    print(f"wrote {len(figs)} figures to {out}/")


def _versions():
    import diffrax
    import jax

    from . import __version__

    return {"jaxtruck": __version__, "jax": jax.__version__, "diffrax": diffrax.__version__}


def _cmd_sensitivity(args):

    import jax
    import numpy as np

    from .io import params_to_toml, save_npz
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
        _save_figures(args.plot, figs)
    return 0


def _floats(text, what):
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SystemExit(f"jaxtruck: error: {what} must be comma-separated numbers, got "
                         f"{text!r}") from None


def _cmd_predict(args):

    import jax
    import numpy as np

    from .distributions import Uniform
    from .ensemble import STATUS, make_protocol, predict
    from .io import params_to_toml, save_npz
    from .plotting import eps_prefix
    from .scenarios import get_scenario

    params = _params(args)
    scenario = get_scenario(args.scenario)
    eps_list = _floats(args.eps, "--eps")
    quantiles = _floats(args.quantiles, "--quantiles")
    wrt = tuple(w.strip() for w in args.wrt.split(",") if w.strip())
    if not eps_list or any(not 0 < e < 1 for e in eps_list):
        print(f"jaxtruck: error: --eps values must lie in (0, 1) (fractions), got {args.eps}",
              file=sys.stderr)
        return 2
    if len({eps_prefix(e) for e in eps_list}) != len(eps_list):
        print(f"jaxtruck: error: --eps names a value twice: {args.eps}", file=sys.stderr)
        return 2
    for flag, v in (("--samples", args.samples), ("--mc-samples", args.mc_samples),
                    ("--chunk-size", args.chunk_size)):
        if v < 1:
            print(f"jaxtruck: error: {flag} must be >= 1, got {v}", file=sys.stderr)
            return 2
    if any(not 0 <= q <= 1 for q in quantiles):
        print("jaxtruck: error: --quantiles must lie in [0, 1]", file=sys.stderr)
        return 2
    solve = dict(rtol=args.rtol, atol=args.atol)
    timings = {}
    t_start = time.perf_counter()
    try:
        protocol = make_protocol(scenario, params, reinit=args.reinit, horizon=args.horizon,
                                 dt=args.dt, **solve)
    except ValueError as e:
        print(f"jaxtruck: error: {e}", file=sys.stderr)
        return 2
    timings["nominal run"] = round(time.perf_counter() - t_start, 3)
    names = protocol.state_names
    states = names if args.states == "all" else tuple(s.strip() for s in args.states.split(","))
    unknown = [s for s in states if s not in names]
    if unknown:
        print(f"jaxtruck: error: unknown --states {unknown}; known: {', '.join(names)}",
              file=sys.stderr)
        return 2
    W, T = protocol.ts.shape
    print(f"{scenario.name}: {W} windows of {args.horizon:g} s every {args.reinit:g} s, "
          f"{args.samples} samples per eps, {W * (args.samples + 1)} rollouts per eps, on "
          f"{jax.device_count()} device(s)")
    arrays = {"t0": np.asarray(protocol.t0), "t": np.asarray(protocol.t),
              "eps": np.asarray(eps_list), "wrt": np.array(wrt),
              "quantiles": np.asarray(quantiles), "run_t": np.asarray(protocol.run.t)}
    for i, name in enumerate(names):
        arrays[f"run_{name}"] = np.asarray(protocol.run.x[:, i])
    if scenario.path is not None:
        arrays["path_x"], arrays["path_y"] = (np.asarray(scenario.path.x),
                                              np.asarray(scenario.path.y))
    summary = {}
    for eps in eps_list:
        dist = Uniform.relative(params, wrt, eps)
        t0 = time.perf_counter()
        pred = predict(protocol, dist, n=args.samples, seed=args.seed, quantiles=quantiles,
                       chunk_size=args.chunk_size, progress=args.progress, **solve)
        timings[f"eps {eps:g}"] = round(time.perf_counter() - t0, 3)
        if "nominal_x_s" not in arrays:
            for i, name in enumerate(names):
                arrays[f"nominal_{name}"] = pred.nominal[..., i]
        arrays.update(pred.arrays(eps_prefix(eps), states))
        roll = np.degrees(np.nanmax(np.abs(pred.state("roll_s")), axis=2))  # (W, N)
        failed = {STATUS[c]: int((pred.status == c).sum()) for c in np.unique(pred.status)
                  if c}
        summary[f"{eps:g}"] = {
            "peak_trailer_roll_deg_max": float(np.nanmax(roll)),
            "samples_over_4_deg": int(np.sum(np.nanmax(roll, axis=0) > 4.0)),
            "failed": failed}
        print(f"  eps {100 * eps:g} %: {timings[f'eps {eps:g}']:.2f} s, peak trailer roll "
              f"{np.nanmax(roll):.2f} deg (nominal "
              f"{np.degrees(np.abs(pred.nominal[..., names.index('roll_s')]).max()):.2f}), "
              f"{summary[f'{eps:g}']['samples_over_4_deg']}/{args.samples} samples over 4 deg"
              + (f", failed: {failed}" if failed else ""))
    if args.beyond:
        arrays.update(_beyond(args, protocol, params, wrt, eps_list, timings, arrays))
    meta = {"scenario": scenario.name, "wrt": list(wrt), "eps": eps_list,
            "samples": args.samples, "seed": args.seed, "reinit_s": args.reinit,
            "horizon_s": args.horizon, "dt_s": args.dt, "quantiles": quantiles,
            "states": list(states), "state_names": list(names),
            "distribution": "independent U(mu - eps |mu|, mu + eps |mu|) per wrt parameter",
            "layout": "t0 (W,) window starts [s]; t (T,) time in a window [s]; eps (E,); wrt "
                      "(P,); run_t, run_<state>: the nominal closed-loop run; nominal_<state> "
                      "(W, T): the nominal model's predictions; per eps, prefix eps<eps>_ "
                      "(e.g. eps0.05_): values (N, P), status (W, N) (0 ok), <state> (W, N, T) "
                      "the samples (NaN where failed), min_<state>, max_<state> (W, T), "
                      "q_<state> (Q, W, T) at `quantiles`; beyond_* with --beyond",
            "status_codes": list(STATUS), "summary": summary,
            "solver": {"name": "Tsit5", "rtol": args.rtol, "atol": args.atol},
            "dtype": "float32" if args.float32 else "float64",
            "devices": [str(d) for d in jax.devices()],
            "timings_s": timings, "versions": _versions(), "params_toml": params_to_toml(params)}
    if args.out:
        save_npz(args.out, arrays, meta)
        print(f"wrote {args.out}")
    if args.plot:
        from .plotting import plot_prediction, plot_propagation

        figs = {}
        if {"x_s", "y_s", "roll_s"} <= set(states):
            tag = {"increasing-curve": "fig5_ic", "overtake": "fig6_ot"}.get(scenario.name,
                                                                               scenario.name)
            figs[f"{tag}_predictions"] = plot_prediction(
                arrays, title=f"{scenario.name}: disturbance-model predictions",
                zoom=scenario.name == "increasing-curve")
        if args.beyond:
            figs[f"{scenario.name}_propagation"] = plot_propagation(
                arrays, title=f"{scenario.name}, window at {float(arrays['beyond_t0']):g} s: "
                              f"sampling vs propagation vs worst case")
        _save_figures(args.plot, figs)
    return 0


def _beyond(args, protocol, params, wrt, eps_list, timings, arrays):
    """Monte Carlo, linearised and sigma-point propagation and the worst-case search, on the
    window with the largest nominal peak trailer roll (of the nominal predictions in
    `arrays`)."""
    import numpy as np

    from .distributions import Uniform
    from .plotting import eps_prefix
    from .propagation import PeakRoll, linearised, monte_carlo, unscented, worst_case

    w = int(np.argmax(np.abs(arrays["nominal_roll_s"]).max(axis=1)))
    out = {"beyond_window": np.asarray(w), "beyond_t0": np.asarray(protocol.t0[w])}
    risk = PeakRoll()
    print(f"beyond sampling, window {w} (t0 = {float(protocol.t0[w]):g} s), risk: peak "
          f"|trailer roll| [deg]")
    for eps in eps_list:
        dist = Uniform.relative(params, wrt, eps)
        p = "beyond_" + eps_prefix(eps)
        t0 = time.perf_counter()
        mc = monte_carlo(protocol, dist, risk, n=args.mc_samples, seed=args.seed,
                         windows=[w], states=False, rtol=args.rtol, atol=args.atol)
        t1 = time.perf_counter()
        lin = linearised(protocol, dist, risk, windows=[w], rtol=args.rtol, atol=args.atol)
        ut = unscented(protocol, dist, risk, windows=[w], rtol=args.rtol, atol=args.atol)
        t2 = time.perf_counter()
        # random starts from a key independent of the Monte Carlo's
        wc = worst_case(protocol, dist, risk, windows=[w], seed=args.seed + 10_000,
                        rtol=args.rtol, atol=args.atol)
        t3 = time.perf_counter()
        timings[f"beyond eps {eps:g}"] = {"monte_carlo": round(t1 - t0, 3),
                                          "linearised+unscented": round(t2 - t1, 3),
                                          "worst_case": round(t3 - t2, 3)}
        out.update({p + "mc_risk": mc.risk_samples[0], p + "lin_mean": lin.risk_mean[0],
                    p + "lin_std": lin.risk_std[0], p + "ut_mean": ut.risk_mean[0],
                    p + "ut_std": ut.risk_std[0], p + "worst_risk": wc.risk[0],
                    p + "worst_values": wc.values[0]})
        deg = np.degrees
        m, s = mc.risk_mean[0], mc.risk_std[0]
        print(f"  eps {100 * eps:g} %: Monte Carlo ({args.mc_samples}) {deg(m):.3f} +- "
              f"{deg(s):.3f}; linearised {deg(lin.risk_mean[0]):.3f} +- "
              f"{deg(lin.risk_std[0]):.3f} ({100 * (lin.risk_mean[0] / m - 1):+.1f} %, "
              f"{100 * (lin.risk_std[0] / s - 1):+.1f} %); unscented {deg(ut.risk_mean[0]):.3f} "
              f"+- {deg(ut.risk_std[0]):.3f} ({100 * (ut.risk_mean[0] / m - 1):+.1f} %, "
              f"{100 * (ut.risk_std[0] / s - 1):+.1f} %); worst of the first "
              f"{min(100, args.mc_samples)} samples "
              f"{deg(np.nanmax(mc.risk_samples[0, :100])):.3f}, worst case found "
              f"{deg(wc.risk[0]):.3f}")
    return out


def _cmd_make_data(args):
    import jax

    from .estimation import MANOEUVRES, synthetic_recording
    from .io import save_params, save_recording
    from .model import TractorSemitrailer

    params = _params(args)
    names = MANOEUVRES if args.manoeuvres == "all" else tuple(
        m.strip() for m in args.manoeuvres.split(",") if m.strip())
    unknown = [m for m in names if m not in MANOEUVRES]
    if unknown or not names:
        print(f"jaxtruck: error: unknown --manoeuvres {unknown}; known: {', '.join(MANOEUVRES)}",
              file=sys.stderr)
        return 2
    if not args.dt > 0:
        print(f"jaxtruck: error: --dt must be > 0 [s], got {args.dt}", file=sys.stderr)
        return 2
    from pathlib import Path

    out = Path(args.out)
    model = TractorSemitrailer()
    keys = jax.random.split(jax.random.key(args.seed), len(names))
    recs = [synthetic_recording(model, params, m, key=k, dt=args.dt,
                                noise={} if args.noise_free else None)
            for m, k in zip(names, keys)]
    for rec in recs:  # everything simulated first: a failure writes nothing
        rec.meta.update(seed=args.seed, generator="jaxtruck make-data")
    for rec in recs:
        path = save_recording(rec, out / f"{rec.name}.{args.format}")
        print(f"wrote {path} ({len(rec.t)} samples, {', '.join(rec.measured)})")
    save_params(params, out / "true_params.toml")
    print(f"wrote {out / 'true_params.toml'}")
    return 0


def _cmd_fit(args):
    import numpy as np

    from .estimation import Experiment, expand_free, fit, predictions
    from .io import RecordingError, load_dataset, save_json, save_params
    from .model import TractorSemitrailer

    params = _params(args)
    try:
        runs = load_dataset(args.data)
        free = expand_free(params, args.free)
    except RecordingError as e:
        print(f"jaxtruck: error: {e}", file=sys.stderr)
        return 2
    holdout = [h.strip() for h in args.holdout.split(",") if h.strip()]
    unknown = [h for h in holdout if h not in {r.name for r in runs}]
    if unknown:
        print(f"jaxtruck: error: --holdout names runs that are not in the data: {unknown}; "
              f"runs: {', '.join(r.name for r in runs)}", file=sys.stderr)
        return 2
    if not args.segment > 0:
        print(f"jaxtruck: error: --segment must be > 0 s, got {args.segment}", file=sys.stderr)
        return 2
    try:
        train = [Experiment.from_recording(r) for r in runs if r.name not in holdout]
        test = [Experiment.from_recording(r) for r in runs if r.name in holdout]
    except ValueError as e:
        print(f"jaxtruck: error: {e}", file=sys.stderr)
        return 2
    if not train:
        print("jaxtruck: error: every run is held out: nothing to fit", file=sys.stderr)
        return 2
    model = TractorSemitrailer()
    print(f"fitting {len(free)} parameters ({', '.join(free)}) to {len(train)} runs "
          f"({', '.join(e.name for e in train)}) by {args.method}, {args.loss}"
          + (f"; held out: {', '.join(holdout)}" if holdout else ""))

    def progress(step, loss):
        if args.progress:
            sys.stderr.write(f"\rstep {step}: loss {loss:.6g}")
            sys.stderr.flush()

    t0 = time.perf_counter()
    res = fit(model, params, train, free, method=args.method, loss=args.loss,
              segment=args.segment, steps=args.steps, progress=progress,
              solve=dict(rtol=args.rtol, atol=args.atol))
    if args.progress:
        sys.stderr.write("\n")
    seconds = time.perf_counter() - t0
    held = {}
    if test:
        from .estimation import fits

        held = fits(model, res.params, test, rtol=args.rtol, atol=args.atol)
    width = max(len(n) for n in free)
    print(f"\n{'parameter':{width}}  {'start':>12}  {'estimate':>12}  {'std error':>10}  "
          f"flag")
    for i, n in enumerate(free):
        print(f"{n:{width}}  {res.start[i]:12.6g}  {res.values[i]:12.6g}  {res.std[i]:10.3g}  "
              + ("UNIDENTIFIABLE" if res.unidentifiable[i] else ""))
    for title, table in (("fit % (training runs)", res.fit), ("fit % (held-out runs)", held)):
        if table:
            print(f"\n{title}:")
            for run, row in table.items():
                print(f"  {run}: " + ", ".join(f"{k} {v:.1f}" for k, v in row.items()))
    print(f"\n{res.steps} steps, loss {res.loss_history[0]:.6g} -> {res.loss_history[-1]:.6g}, "
          f"{seconds:.1f} s, {'converged' if res.success else 'NOT converged'}")
    report = {"names": list(free), "start": res.start.tolist(), "values": res.values.tolist(),
              "std": res.std.tolist(), "correlation": res.correlation.tolist(),
              "covariance": res.covariance.tolist(),
              "unidentifiable": [bool(f) for f in res.unidentifiable],
              "units": {n: params.unit_of(n) for n in free}, "fit_train": res.fit,
              "fit_holdout": held, "loss_history": res.loss_history, "steps": res.steps,
              "method": args.method, "loss": args.loss,
              "segment_s": args.segment if args.loss == "multiple-shooting" else None,
              "success": res.success,
              "seconds": seconds, "data": str(args.data), "holdout": holdout,
              "solver": {"name": "Tsit5", "rtol": args.rtol, "atol": args.atol},
              "versions": _versions()}
    if args.out:
        save_params(res.params, args.out)
        print(f"wrote {args.out}")
    if args.report:
        save_json(args.report, report)
        print(f"wrote {args.report}")
    if args.plot:
        from .plotting import plot_fit

        exps = train + test
        start_pred = predictions(model, params, exps, rtol=args.rtol, atol=args.atol)
        fit_pred = predictions(model, res.params, exps, rtol=args.rtol, atol=args.atol)
        figs = {}
        for e, y0, y1 in zip(exps, start_pred, fit_pred):
            y = np.where(np.asarray(e.mask), np.asarray(e.y), np.nan)
            figs[f"fit_{e.name}"] = plot_fit(
                np.asarray(e.t), y, y0, y1, e.measured,
                title=f"{e.name} ({'held out' if e.name in holdout else 'training'})")
        _save_figures(args.plot, figs)
    return 0


def _cmd_warn(args):
    import math

    import jax
    import numpy as np

    from .adaptation import WARN_LAYOUT, SpeedAdaptation, evaluate
    from .distributions import Uniform
    from .io import params_to_toml, save_npz
    from .model import TractorSemitrailer
    from .scenarios import get_scenario
    from .warning import LANE_DEPARTURE, ROLLOVER, Level, Limits

    params = _params(args)
    scenario = get_scenario(args.scenario)
    if scenario.path is None:
        print(f"jaxtruck: error: warn needs a closed-loop scenario (increasing-curve, "
              f"overtake), got {args.scenario}", file=sys.stderr)
        return 2
    for flag, v in (("--plants", args.plants), ("--samples", args.samples)):
        if v < 1:
            print(f"jaxtruck: error: {flag} must be >= 1, got {v}", file=sys.stderr)
            return 2
    if not 0 < args.eps < 1:
        print(f"jaxtruck: error: --eps must lie in (0, 1) (a fraction), got {args.eps}",
              file=sys.stderr)
        return 2
    if args.indicators == "auto":
        indicators = ROLLOVER if scenario.name == "increasing-curve" else ROLLOVER + LANE_DEPARTURE
    else:
        indicators = tuple(i.strip() for i in args.indicators.split(",") if i.strip())
    wrt = tuple(w.strip() for w in args.wrt.split(",") if w.strip())
    try:
        adaptation = SpeedAdaptation(
            limits=Limits.from_degrees(args.roll_limit, args.ltr_limit), indicators=indicators,
            interval=args.interval, horizon=args.horizon)
    except ValueError as e:  # ParameterError included
        print(f"jaxtruck: error: {e}", file=sys.stderr)
        return 2
    dist = Uniform.relative(params, wrt, args.eps)
    model = TractorSemitrailer()
    solve = dict(rtol=args.rtol, atol=args.atol)
    print(f"{scenario.name}: {args.plants} true plants and {args.samples} disturbance models "
          f"from U(mu -+ {100 * args.eps:g} % mu) over {', '.join(wrt)}; decisions every "
          f"{args.interval:g} s over {args.horizon:g} s; indicators {', '.join(indicators)}; "
          f"on {jax.device_count()} device(s)")
    timings = {}
    t0 = time.perf_counter()
    ev = evaluate(model, scenario, dist, plants=args.plants, samples=args.samples,
                  seed=args.seed, adaptation=adaptation, **solve)
    timings["evaluation"] = round(time.perf_counter() - t0, 3)
    nominal_runs = {"without": ev.nominal_without, "with": ev.nominal_with}

    rows = ev.table()
    width = max(len(r[0]) for r in rows)
    print(f"\n{'':{width}}  {'without':>10}  {'with':>10}")
    for name, a, b in rows:
        print(f"{name:{width}}  {a:10.3f}  {b:10.3f}")
    checks = ev.checks()
    print("\nchecks: " + "; ".join(f"{k}: {'pass' if v else 'FAIL'}" for k, v in checks.items()))
    nom_with = nominal_runs["with"]
    first = [int(k) for k in np.flatnonzero(nom_with.level[0] >= Level.WARNING)]
    if first:
        lvl = Level(int(nom_with.level[0, first[0]]))
        print(f"nominal plant: first {lvl.name} at {nom_with.t_decision[first[0]]:g} s: "
              f"{lvl.message}")
    print(f"timings [s]: {timings}")

    arrays = ev.arrays(scenario.route_end)
    meta = {"scenario": scenario.name, "eps": args.eps, "wrt": list(wrt), "plants": args.plants,
            "samples": args.samples, "seed": args.seed, "roll_limit_deg": args.roll_limit,
            "ltr_limit": args.ltr_limit, "indicators": list(indicators),
            "interval_s": args.interval, "horizon_s": args.horizon,
            "duration_s": scenario.duration, "route_end_m": scenario.route_end,
            "law": "S > target: limit = v sqrt(target / S) (>= min_speed); S < release: raise "
                   "by <= raise_step per decision; S the worst predicted ratio",
            "adaptation": {k: float(getattr(adaptation, k)) for k in
                           ("target", "release", "caution", "critical", "min_speed",
                            "raise_step", "tau", "decel_max", "accel_max", "rtol", "atol")},
            "distribution": "independent U(mu - eps |mu|, mu + eps |mu|) per wrt parameter; "
                            "plants and models are separate draws of the seed",
            "layout": WARN_LAYOUT, "levels": [lv.name for lv in Level],
            "table": {r[0]: {"without": r[1], "with": r[2]} for r in rows},
            "checks": checks, "solver": {"name": "Tsit5", "rtol": args.rtol, "atol": args.atol},
            "dtype": "float32" if args.float32 else "float64",
            "devices": [str(d) for d in jax.devices()], "timings_s": timings,
            "versions": _versions(), "params_toml": params_to_toml(params),
            "roll_limit_rad": math.radians(args.roll_limit)}
    if args.out:
        save_npz(args.out, arrays, meta)
        print(f"wrote {args.out}")
    if args.plot:
        from .plotting import plot_adaptation_roll, plot_adaptation_summary

        tag = {"increasing-curve": "fig7_ic", "overtake": "ot"}.get(scenario.name, scenario.name)
        figs = {f"{tag}_speed_adaptation": plot_adaptation_roll(
                    arrays, roll_limit=math.radians(args.roll_limit),
                    title=f"{scenario.name}: trailer roll, nominal plant"),
                f"{scenario.name}_adaptation_summary": plot_adaptation_summary(
                    arrays, roll_limit=math.radians(args.roll_limit),
                    title=f"{scenario.name}, eps {100 * args.eps:g} %: {args.plants} unknown "
                          f"plants")}
        _save_figures(args.plot, figs)
    return 0


def _paper_figures(study, params) -> dict:
    """The figures of one `paper.Study`, by file name (without suffix)."""
    import math

    import numpy as np

    from . import plotting as pl

    a = study.arrays
    if study.name == "sensitivity":
        figs = {"fig2_planar_C_alpha": pl.plot_sensitivity_planar(
                    a, title="Fig 2: planar sensitivities to C_alpha,s (ramp steer, 50 km/h)"),
                "fig3_angles_inertia": pl.plot_sensitivity_angles(
                    a, title="Fig 3: roll and yaw sensitivities to I_xx,s and I_zz,s"),
                "fig4_angles_mass_height": pl.plot_sensitivity_angles(
                    a, ("trailer.m", "trailer.h"),
                    title="Fig 4: roll and yaw sensitivities to m_s and h_s"),
                "sweep_x_t_over_y_t": pl.plot_sweep(
                    a["sweep_speeds_kmh"], a["sweep_steer_deg"], a["sweep_ratio_x_t_y_t"],
                    a["sweep_lift_off"])}
        if "rank_wrt" in a:
            wrt, sig = [str(v) for v in a["rank_wrt"]], [str(v) for v in a["rank_signals"]]
            peak = np.asarray(a["rank_peak"])
            rel = peak / np.where(peak.max(axis=0) > 0, peak.max(axis=0), 1.0)
            order = np.argsort(-rel.max(axis=1))[:25]
            figs["importance_ramp_steer"] = pl.plot_importance(
                [wrt[i] for i in order], sig, rel[order], title="importance on ramp-steer")
        if "cl_t" in a:
            sub = {"t": a["cl_t"], **{k[3:]: v for k, v in a.items() if k.startswith("cl_")}}
            figs["ic_open_closed_sensitivities"] = pl.plot_open_closed(
                sub, [str(w) for w in a["cl_wrt"]],
                title="increasing-curve: open (dashed) against closed loop (solid)")
        return figs
    if study.name.startswith("prediction_"):
        scenario = study.name.split("_", 1)[1]
        tag = {"increasing-curve": "fig5_ic", "overtake": "fig6_ot"}[scenario]
        figs = {f"{tag}_predictions": pl.plot_prediction(
            a, title=f"{'Fig 5' if tag == 'fig5_ic' else 'Fig 6'}: {scenario}, "
                     f"disturbance-model predictions", zoom=scenario == "increasing-curve")}
        if "beyond_window" in a:
            eps = study.measured["beyond"]["eps"]
            figs[f"{scenario}_propagation"] = pl.plot_propagation(
                {**a, "eps": np.array([eps])},
                title=f"{scenario}, window at {float(a['beyond_t0']):g} s:\nsampling, "
                      f"propagation, worst case")
        return figs
    if study.name == "adaptation":
        lim = math.radians(4.0)
        return {"fig7_ic_speed_adaptation": pl.plot_adaptation_roll(
                    a, roll_limit=lim, title="Fig 7: increasing-curve, trailer roll with the "
                                             "disturbance models' speed adaptation"),
                "ic_adaptation_summary": pl.plot_adaptation_summary(
                    a, roll_limit=lim, title=f"increasing-curve, eps 15 %: "
                                             f"{study.measured['plants']} unknown plants")}
    if study.name == "estimation":
        m = study.measured
        return {f"fit_{run}": pl.plot_fit(
                    a[f"{run}_t"], a[f"{run}_measured"], a[f"{run}_start"], a[f"{run}_fitted"],
                    [str(v) for v in a[f"{run}_signals"]],
                    title=f"estimation: {run} "
                          f"({'held out' if run in m['held_out'] else 'training'})")
                for run in m["train"] + m["held_out"]}
    raise ValueError(study.name)


def _cmd_paper(args):
    """Run the paper's studies, draw its figures, write the report; everything is written into
    a staging folder inside --out and moved into place at the end (a run stopped midway leaves
    no file of its own behind). One run at a time per folder (a lock file)."""
    import concurrent.futures as cf
    import fcntl
    import multiprocessing
    import os
    import platform
    import shutil
    import signal
    import tempfile
    from concurrent.futures.process import BrokenProcessPool
    from dataclasses import asdict
    from pathlib import Path

    import jax
    import matplotlib.pyplot as plt

    from . import paper, report
    from .io import _atomic, params_to_toml, save_figure, save_npz

    params = _params(args)
    sizes = paper.QUICK if args.quick else paper.FULL
    stages = paper.STAGES if args.stages == "all" else tuple(dict.fromkeys(
        s.strip() for s in args.stages.split(",") if s.strip()))
    if args.jobs < 1:
        print(f"jaxtruck: error: --jobs must be >= 1, got {args.jobs}", file=sys.stderr)
        return 2
    unknown = [s for s in stages if s not in paper.STAGES]
    if unknown or not stages:
        print(f"jaxtruck: error: unknown --stages {unknown}; known: {', '.join(paper.STAGES)}",
              file=sys.stderr)
        return 2
    out = Path(args.out)
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = open(out / ".paper.lock", "w")  # noqa: SIM115 (held for the whole run)
    except OSError as e:
        print(f"jaxtruck: error: cannot write into --out {out}: {e.strerror or e}; choose a "
              f"folder you can write to", file=sys.stderr)
        return 2
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        print(f"jaxtruck: error: another jaxtruck paper is writing into {out}; wait for it or "
              f"choose another --out", file=sys.stderr)
        lock.close()
        return 2
    for stale in out.glob(".paper-partial-*"):  # left by a killed run (we hold the lock)
        shutil.rmtree(stale, ignore_errors=True)
    staging = Path(tempfile.mkdtemp(prefix=".paper-partial-", dir=out))

    def stop(signum, frame):
        raise KeyboardInterrupt(signum)

    previous = signal.signal(signal.SIGTERM, stop)
    measured, timings, written, pool, ok = {}, {}, [], None, False
    t_all = time.perf_counter()
    try:
        print(f"jaxtruck paper ({sizes.name} size) on {jax.device_count()} device(s), "
              f"{args.jobs} process(es): {len(stages)} stages into {out}/", flush=True)
        # the stages run in worker processes, so that one compiles (single-threaded XLA
        # work) while another computes; the figures are drawn here as each stage finishes.
        # A worker that dies raises BrokenProcessPool here instead of hanging.
        pool = cf.ProcessPoolExecutor(min(args.jobs, len(stages)),
                                      mp_context=multiprocessing.get_context("spawn"),
                                      initializer=_paper_worker_init, initargs=(os.getpid(),))
        toml = params_to_toml(params)
        order = sorted(stages, key=paper.STAGES_BY_COST.index)  # the longest first
        futures = {pool.submit(_paper_stage, name, toml, args.quick): name for name in order}
        for done, future in enumerate(cf.as_completed(futures), start=1):
            name, study = futures[future], future.result()
            t0 = time.perf_counter()
            figs = _paper_figures(study, params)
            for fname, fig in figs.items():
                for suffix in ("png", "pdf"):
                    save_figure(fig, staging / f"{fname}.{suffix}")
                plt.close(fig)
            save_npz(staging / f"{study.name}.npz", study.arrays,
                     {"study": study.name, "sizes": asdict(sizes), "measured": study.measured})
            written += [f"{f}.{s}" for f in figs for s in ("png", "pdf")] + [f"{study.name}.npz"]
            measured[study.name] = study.measured
            timings[name] = study.seconds
            bar = "#" * done + "." * (len(stages) - done)
            print(f"[{bar}] {done}/{len(stages)} {name}: {study.seconds:.1f} s, figures "
                  f"{time.perf_counter() - t0:.1f} s ({', '.join(figs)})", flush=True)
        timings["total"] = time.perf_counter() - t_all
        measured = {n: measured[n] for n in stages}  # the paper's order
        timings = {**{n: timings[n] for n in stages}, "total": timings["total"]}
        meta = {"size": sizes.name, "sizes": asdict(sizes), "stages": list(stages),
                "figures": sorted({w.rsplit(".", 1)[0] for w in written
                                   if w.endswith(".png")}),
                "timings_s": timings, "versions": {**_versions(), "commit": _git_commit()},
                "devices": [str(d) for d in jax.devices()],
                "machine": f"{platform.machine()} {platform.system()}, {os.cpu_count()} cores",
                "params_toml": toml, "files": list(written)}
        for fname, text in (("report.md", report.render_markdown(measured, meta)),
                            ("report.json", report.render_json(measured, meta))):
            _atomic(staging / fname, lambda fh, text=text: fh.write(text.encode()))
        # commit: signals wait until every file is in place (the previous run's leftovers
        # go first, the report last)
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            for fname in _previous_files(out / "report.json") - set(written):
                (out / fname).unlink(missing_ok=True)
            for fname in [*written, "report.md", "report.json"]:
                os.replace(staging / fname, out / fname)
            ok = True
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
        for r in report.verdicts(measured):
            print(f"  {r['verdict']:>10}  {r['id']}: {r['jaxtruck']}")
        print(f"wrote {len(written) + 2} files to {out}/ (report.md, report.json) in "
              f"{timings['total']:.1f} s")
        return 0
    except KeyboardInterrupt as e:
        signum = e.args[0] if e.args and isinstance(e.args[0], int) else signal.SIGINT
        if not ok:
            print("jaxtruck: interrupted: nothing of this run was written", file=sys.stderr)
        return 128 + int(signum)
    except BrokenProcessPool as e:
        print(f"jaxtruck: error: a worker process died ({e}); nothing of this run was "
              f"written", file=sys.stderr)
        return 1
    finally:
        if pool is not None:
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()
            pool.shutdown(wait=True, cancel_futures=True)
        signal.signal(signal.SIGTERM, previous)
        shutil.rmtree(staging, ignore_errors=True)
        (out / ".paper.lock").unlink(missing_ok=True)
        lock.close()
        if created and not ok and not any(out.iterdir()):
            out.rmdir()


def _paper_worker_init(parent: int):
    """A worker of `jaxtruck paper` ends when its parent does (even a killed one)."""
    import os
    import threading

    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def _git_commit():
    """The checkout's commit, when jaxtruck runs from a git checkout (else None)."""
    import subprocess
    from pathlib import Path

    try:
        r = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                           cwd=Path(__file__).parent, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() or None if r.returncode == 0 else None


def _paper_stage(name: str, params_toml: str, quick: bool):
    """One stage of `jaxtruck paper`, in a worker process (float64, the parameters as TOML)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from . import paper
    from .io import params_from_toml

    return paper.run_stage(name, params_from_toml(params_toml), paper.QUICK if quick
                           else paper.FULL)


def _previous_files(report_json) -> set:
    """The files an earlier `jaxtruck paper` run listed in its report.json (plain names only:
    nothing outside the folder, nothing it did not write)."""
    import json

    try:
        files = json.loads(report_json.read_text())["meta"]["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return set()
    return {f for f in files if isinstance(f, str) and "/" not in f and "\\" not in f
            and not f.startswith(".")}


def _find_suite():
    """`benchmarks/run.py` of the source checkout: next to the package (an editable install or
    a source tree), else in the working directory or one above it."""
    from pathlib import Path

    here = Path(__file__).resolve().parents[1]
    for root in (here, Path.cwd(), *Path.cwd().parents):
        suite = root / "benchmarks" / "run.py"
        if suite.is_file():
            return suite
    return None


def _bench(suite_args) -> int:
    """Run the benchmark suite (`benchmarks/run.py`) in a fresh process, so that its host
    devices (XLA_FLAGS) are set before JAX starts; its JSON goes to stdout. Every argument
    after `bench` is the suite's (`jaxtruck bench --help` prints its help)."""
    import subprocess

    suite = _find_suite()
    if suite is None:
        print("jaxtruck: error: bench runs benchmarks/run.py of a source checkout (the "
              "benchmarks and their baselines are not installed with the package); run it "
              "from a clone of the repository, after pip install -e '.[bench]'", file=sys.stderr)
        return 2
    return subprocess.call([sys.executable, str(suite), *suite_args])


def _host_settings(argv):
    """The CPU backend's settings (`host.configure_host`), before JAX starts it: `predict`,
    `warn` and `paper` shard their samples over host devices, one per core by default (one
    CPU device uses one core for this workload); every command keeps the model's small dots
    out of YNNPACK. An XLA_FLAGS set by the user wins. (An in-process caller of main() whose
    backend already runs keeps its settings; the environment keeps the flags for the
    processes it starts later.)"""
    import os

    from .host import host_flags

    n = None
    if argv[:1] in (["predict"], ["warn"], ["paper"]):
        n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        for i, a in enumerate(argv):
            if a == "--devices" or a.startswith("--devices="):
                v = a.split("=", 1)[1] if "=" in a else (argv[i + 1] if i + 1 < len(argv) else "")
                n = int(v) if v.isdigit() else 0
                if n < 1:
                    raise SystemExit(f"jaxtruck: error: --devices must be an integer >= 1, got "
                                     f"{v!r}")
    os.environ["XLA_FLAGS"] = host_flags(n)


def main(argv=None) -> int:
    import jax

    # float64 is the reference; it must be in force before any array of the package is made
    argv = sys.argv[1:] if argv is None else list(argv)
    jax.config.update("jax_enable_x64", "--float32" not in argv)
    if argv[:1] == ["bench"]:  # all further arguments are the suite's (argparse would eat them;
        return _bench(argv[1:])  # the suite sets its own XLA flags, --ynn-dots included)
    _host_settings(argv)
    from .adaptation import WARN_LAYOUT
    from .params import ParameterError
    from .scenarios import SCENARIOS
    from .sensitivity import METHODS, PAPER_PARAMETERS

    ap = _Parser(prog="jaxtruck", allow_abbrev=False, description=(
        "jaxtruck: a differentiable 8-DOF tractor-semitrailer simulator (JAX, Equinox, "
        "Diffrax) after Westny, Olofsson & Frisk. Start with `jaxtruck paper --quick` (every "
        "figure of the paper and a report of its claims, a few minutes), then `jaxtruck "
        "simulate --scenario increasing-curve --plot run.png`. `jaxtruck <command> --help` "
        "explains each command; SI units throughout, parameters by dotted name "
        "(`jaxtruck params` lists them)."))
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

    pr = sub.add_parser(
        "predict", help="the paper's re-initialised horizon predictions of sampled models",
        description="Run the scenario in closed loop at the nominal parameters and store its "
                    "inputs; every --reinit seconds restart --samples models drawn from "
                    "U(mu - eps mu, mu + eps mu) over the --wrt parameters (and the nominal "
                    "model) from the nominal state and predict --horizon seconds with the stored "
                    "inputs. npz layout: t0 (W,), t (T,), eps, wrt, run_<state>, "
                    "nominal_<state> (W, T); per eps prefix eps<eps>_ (eps0.05_...): values "
                    "(N, P), status (W, N), <state> (W, N, T), min_/max_<state> (W, T), "
                    "q_<state> (Q, W, T); beyond_* with --beyond.")
    pr.add_argument("--scenario", default="increasing-curve", choices=sorted(SCENARIOS))
    add_params(pr)
    pr.add_argument("--eps", default="0.05,0.10,0.15",
                    help="relative half-widths of the uniform distributions (fractions)")
    pr.add_argument("--samples", type=int, default=100, help="sampled models per eps")
    pr.add_argument("--seed", type=int, default=0, help="random seed (same seed, same arrays)")
    pr.add_argument("--reinit", type=float, default=1.0, help="time between restarts [s]")
    pr.add_argument("--horizon", type=float, default=5.0, help="prediction horizon [s]")
    pr.add_argument("--dt", type=float, default=0.05, help="save step of the predictions [s]")
    pr.add_argument("--wrt", default=",".join(PAPER_PARAMETERS),
                    help="comma-separated dotted names of the perturbed parameters (default: "
                         "the paper's six)")
    pr.add_argument("--quantiles", default="0.05,0.5,0.95", help="envelope quantiles")
    pr.add_argument("--states", default="all",
                    help="comma-separated states to write (default all; the figures need x_s, "
                         "y_s, roll_s)")
    pr.add_argument("--beyond", action="store_true",
                    help="also Monte Carlo (--mc-samples) vs linearised vs sigma-point "
                         "propagation and the worst-case search of peak trailer roll, on the "
                         "window with the largest nominal peak")
    pr.add_argument("--mc-samples", type=int, default=10_000)
    pr.add_argument("--chunk-size", type=int, default=512,
                    help="rollouts per compiled batch (512 ran fastest here: larger batches "
                         "fall out of cache)")
    pr.add_argument("--progress", action="store_true", help="progress bar on stderr")
    pr.add_argument("--devices", type=int, default=None,
                    help="CPU host devices to shard the samples over (default: one per core; "
                         "sets XLA_FLAGS=--xla_force_host_platform_device_count before JAX "
                         "starts, unless XLA_FLAGS already sets it)")
    pr.add_argument("--out", metavar="PRED.npz", help="write the arrays by name")
    pr.add_argument("--plot", metavar="DIR", help="write the figures into DIR")
    add_solver(pr, 1e-6, 1e-8)
    pr.set_defaults(func=_cmd_predict)

    wa = sub.add_parser(
        "warn", help="rollover / lane-departure warning and speed adaptation on unknown plants",
        description="Draw --plants true vehicles and --samples disturbance models (separate "
                    "draws) from U(mu - eps mu, mu + eps mu) over the --wrt parameters; run each "
                    "plant through the scenario without and with the ensemble-based speed "
                    "adaptation (a decision every --interval s from closed-loop predictions "
                    "over --horizon s) and print the comparison and the checks. npz layout: "
                    + WARN_LAYOUT)
    wa.add_argument("--scenario", default="increasing-curve", choices=["increasing-curve",
                                                                      "overtake"])
    add_params(wa)
    wa.add_argument("--eps", type=float, default=0.15,
                    help="relative half-width of the uniform distribution (a fraction)")
    wa.add_argument("--plants", type=int, default=50, help="true plants (unknown to the "
                                                          "supervisor)")
    wa.add_argument("--samples", type=int, default=100, help="the supervisor's sampled models")
    wa.add_argument("--seed", type=int, default=0, help="random seed (same seed, same arrays)")
    wa.add_argument("--roll-limit", type=float, default=4.0, help="roll limit [deg]")
    wa.add_argument("--ltr-limit", type=float, default=0.8, help="load-transfer ratio limit [-]")
    wa.add_argument("--indicators", default="auto",
                    help="comma-separated indicators that act, of roll_t, roll_s, ltr, lane "
                         "(default auto: roll_t,roll_s,ltr on increasing-curve, where the "
                         "trailer's low-speed off-tracking leaves the lane at any speed; all "
                         "four on overtake)")
    wa.add_argument("--interval", type=float, default=1.0, help="time between decisions [s]")
    wa.add_argument("--horizon", type=float, default=5.0, help="prediction horizon [s]")
    wa.add_argument("--wrt", default=",".join(PAPER_PARAMETERS),
                    help="comma-separated dotted names of the uncertain parameters (default: "
                         "the paper's six)")
    wa.add_argument("--devices", type=int, default=None,
                    help="CPU host devices to split the plants over (default: one per core)")
    wa.add_argument("--out", metavar="WARN.npz", help="write the arrays by name")
    wa.add_argument("--plot", metavar="DIR", help="write Fig 7 and the summary figure into DIR")
    add_solver(wa, 1e-6, 1e-8)
    wa.set_defaults(func=_cmd_warn)

    md = sub.add_parser(
        "make-data", help="synthetic recordings of identification manoeuvres with noise",
        description="Simulate manoeuvres with the (true) parameters and write one recording "
                    "per manoeuvre (inputs delta_f, kappa_left, kappa_right; measured the "
                    "signals it excites: vx where the speed changes, yaw_rate_t, yaw_rate_s, "
                    "roll_t, roll_s, ay_t, ay_s, articulation where it steers; white noise "
                    "0.01 m/s, 0.002 rad/s, 0.05 deg, 0.05 m/s^2) and true_params.toml into "
                    "--out.")
    add_params(md)
    md.add_argument("--out", required=True, metavar="DIR")
    md.add_argument("--manoeuvres", default="all",
                    help="comma-separated: ramp-steer, sine-steer, lane-change, slalom, "
                         "acceleration, increasing-curve, overtake (default all)")
    md.add_argument("--seed", type=int, default=0, help="noise seed")
    md.add_argument("--dt", type=float, default=0.02, help="sample interval [s]")
    md.add_argument("--noise-free", action="store_true", help="no measurement noise")
    md.add_argument("--format", default="npz", choices=["npz", "csv"])
    md.set_defaults(func=_cmd_make_data)

    ft = sub.add_parser(
        "fit", help="fit parameters to recorded runs (prediction-error method)",
        description="Fit the --free parameters (dotted names, or the groups tyres, suspension, "
                    "inertias, cog) of the start parameters (--params / --set, default "
                    "nominal) to the recordings in --data (a file or a directory; see "
                    "jaxtruck.io.RECORDING_DOC), holding out the runs named in --holdout. "
                    "Writes the fitted parameters as TOML and a JSON report (estimates, "
                    "standard errors, correlations, unidentifiable flags, fit % on the "
                    "training and held-out runs, loss history).")
    add_params(ft)
    ft.add_argument("--data", required=True, metavar="DIR_OR_FILE")
    ft.add_argument("--free", required=True, help="comma-separated names or groups")
    ft.add_argument("--method", default="lm", choices=["lm", "lbfgs", "adam"])
    ft.add_argument("--loss", default="output-error",
                    choices=["output-error", "multiple-shooting"],
                    help="simulate each run from its start, or in segments of --segment "
                         "seconds from jointly estimated states")
    ft.add_argument("--segment", type=float, default=5.0, metavar="S",
                    help="multiple-shooting segment length [s] (default 5)")
    ft.add_argument("--holdout", default="", help="comma-separated run names to hold out")
    ft.add_argument("--steps", type=int, default=100, help="optimiser steps (most)")
    ft.add_argument("--progress", action="store_true", help="loss per step on stderr")
    ft.add_argument("--out", metavar="FITTED.toml", help="write the fitted parameters")
    ft.add_argument("--report", metavar="FIT.json", help="write the report")
    ft.add_argument("--plot", metavar="DIR", help="measured vs start vs fitted, per run")
    add_solver(ft, 1e-6, 1e-8)
    ft.set_defaults(func=_cmd_fit)

    pa = sub.add_parser(
        "paper", help="reproduce the paper: every figure and a report of its claims",
        description="Run the paper's studies on the built-in defaults: the sensitivity study "
                    "(Figs 2-4), the closed-loop predictions on IC and OT for eps = 5/10/15 % "
                    "(Figs 5-6), the speed adaptation (Fig 7) and a parameter-estimation "
                    "example; write every figure as PNG and PDF, each study's arrays as npz, "
                    "and report.md / report.json: every claim of the paper's text beside "
                    "jaxtruck's number and a verdict computed from the run. Files appear only "
                    "when the run completes (each replaced atomically).")
    add_params(pa)
    pa.add_argument("--quick", action="store_true",
                    help="small sample counts (20 models per eps, 4 plants, one training run): "
                         "a few minutes on 2 cores; default: the paper's sizes")
    pa.add_argument("--out", default="paper", metavar="DIR", help="output folder (default "
                                                                   "./paper)")
    pa.add_argument("--stages", default="all",
                    help="comma-separated subset of: sensitivity, prediction_increasing-curve, "
                         "prediction_overtake, adaptation, estimation (default all)")
    pa.add_argument("--devices", type=int, default=None,
                    help="CPU host devices of each worker (default: one per core)")
    pa.add_argument("--jobs", type=int, default=2,
                    help="worker processes running stages side by side (default 2: one "
                         "compiles while another computes)")
    pa.set_defaults(func=_cmd_paper)

    bn = sub.add_parser(
        "bench", help="the benchmark suite against SciPy and CasADi baselines (source checkout)",
        description="Runs benchmarks/run.py (see its --help and benchmarks/README.md): every "
                    "further argument is passed on, e.g. jaxtruck bench --cases window,"
                    "throughput --repeats 7 --out bench.json.")
    bn.add_argument("suite_args", nargs="*", help="arguments of benchmarks/run.py")

    pp = sub.add_parser("params", help="print the (nominal or given) parameters as TOML")
    add_params(pp)
    pp.set_defaults(func=_cmd_params)

    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except ParameterError as e:
        print(f"jaxtruck: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # an output (or input) path that cannot be used
        where = f" {e.filename}" if e.filename else ""
        print(f"jaxtruck: error: cannot use{where}: {e.strerror or e}; check the path, or "
              f"choose a folder you can write to", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
