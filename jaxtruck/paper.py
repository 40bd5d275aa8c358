"""The paper's studies, each as one function that computes what its figures show and the numbers
its text claims (`jaxtruck paper` runs them, draws the figures and writes the report; see
`report.py` for the claims and their verdicts).

Every study returns a `Study`: the named arrays its figures read (the layouts of the
`jaxtruck sensitivity` / `predict` / `warn` / `fit` npz files) and `measured`, the
quantities the claims are judged on (plain floats, lists and dicts, JSON-ready). Sizes come
from `QUICK` or `FULL` (the paper's: 100 disturbance models per eps; 50 true plants in the
speed adaptation, as issue 5 asked).

Choices (where the paper is silent):
- sensitivities are normalised, p dx/dp (the paper's "multiplied by their respective
  parameter"), by `jax.jacfwd` through the solve at rtol 1e-8;
- "displacement" of a prediction is the offset [m] of a sampled model's trailer CoG from the
  nominal model's at the same time in the same window, across the nominal direction of
  travel (the paper's "+-"; the distance, which also counts being ahead or behind, is
  reported beside it), its worst over windows and samples;
- an "oscillation" is a roll-rate sign change between samples above 0.02 rad/s
  (`warning.oscillations`, the threshold of `adaptation.evaluate`); a sample "oscillates"
  with at least 2 in one window (a full cycle), and Fig 7's predicted envelopes are checked
  the same way on their time derivative;
- the estimation example fits the eight parameters in which the shipped data set's "true"
  truck differs from the nominal one (`TRUTH`, as `data/make_synthetic.sh`), from nominal,
  by Levenberg-Marquardt, on synthetic recordings with the documented noise; its
  "prediction accuracy" is the fit % on held-out runs against the noise-free truth (the
  paper's reference, TruckMaker, was noise-free) and against the noisy recording.
"""

import dataclasses
import time
from collections.abc import Sequence

import jax
import numpy as np

from .adaptation import SpeedAdaptation, evaluate
from .distributions import Uniform
from .ensemble import make_protocol, predict
from .estimation import Experiment, fit, fits, predictions, synthetic_recording
from .model import TractorSemitrailer
from .params import TruckParams
from .propagation import PeakRoll, linearised, monte_carlo, unscented, worst_case
from .scenarios import get_scenario, ramp_steer
from .sensitivity import PAPER_PARAMETERS, importance, sensitivities, speed_steer_sweep
from .warning import LANE_DEPARTURE, ROLLOVER, Limits, oscillations


EPS = (0.05, 0.10, 0.15)
ROLL_LIMIT_DEG = 4.0  # the paper's rollover threshold (section V-B)
OSCILLATION_RATE = 0.02  # [rad/s] roll-rate magnitude for counting sign changes
SETTLE = 1.5  # [s] after a restart: about one roll period of the trailer (1.1 s), the
# transient of a sampled model started from the nominal state, not its own equilibrium
# coordinates of the geometry, whose p dx/dp depends on where their origin is (left out of
# the ranking judged for "other parameters have less impact"; the CoG heights stay in)
COORDINATES = ("x_G", "x", "x_a", "h_a", "x_front", "x_rear", "width", "b", "w", "h_H")

# the shipped data set's truth (data/make_synthetic.sh): factor on the nominal value
TRUTH = {"axles.front.C_alpha": 0.9, "axles.drive.C_alpha": 1.1, "axles.trailer.C_alpha": 0.92,
         "trailer.h": 1.05, "trailer.Ixx": 1.15, "trailer.Izz": 0.9, "tractor.Izz": 1.1,
         "axles.trailer.k_arb": 0.85}


@dataclasses.dataclass(frozen=True)
class Sizes:
    """How big each study is.

    `samples`: disturbance models per eps (Figs 5-6); `mc_samples`: Monte Carlo samples of the
    propagation comparison; `plants`, `adaptation_samples`: true plants and the supervisor's
    models of the speed adaptation (Fig 7); `sweep_speeds_kmh`, `sweep_steer_deg`: the grid of
    the x_t / y_t sensitivity ratio; `rank`: rank every parameter of the model by its
    sensitivity (a jacfwd in every direction, 61 in the nominal layout); `closed_loop`:
    closed- against open-loop sensitivities on IC; `train`, `held_out`: the estimation
    example's manoeuvres;
    `fit_steps`: most Levenberg-Marquardt steps (it converged in 8 on the quick example);
    `worst_case`: the gradient-ascent worst-case search beside the propagation."""

    name: str
    samples: int
    mc_samples: int
    plants: int
    adaptation_samples: int
    sweep_speeds_kmh: tuple[float, ...]
    sweep_steer_deg: tuple[float, ...]
    rank: bool
    closed_loop: bool
    train: tuple[str, ...]
    held_out: tuple[str, ...]
    fit_steps: int
    worst_case: bool


_SWEEP = dict(sweep_speeds_kmh=(20.0, 30.0, 40.0, 50.0, 60.0, 70.0),
              sweep_steer_deg=(2.0, 4.0, 6.0, 8.0, 10.0, 12.0))
QUICK = Sizes(name="quick", samples=20, mc_samples=500, plants=4, adaptation_samples=20,
              rank=False, closed_loop=False, train=("sine-steer",), held_out=("slalom",),
              fit_steps=8, worst_case=False, **_SWEEP)
FULL = Sizes(name="full", samples=100, mc_samples=10_000, plants=50, adaptation_samples=100,
             rank=True, closed_loop=True,
             train=("ramp-steer", "sine-steer", "lane-change", "increasing-curve", "overtake"),
             held_out=("slalom", "acceleration"), fit_steps=100, worst_case=True, **_SWEEP)


@dataclasses.dataclass
class Study:
    """One study's result: `arrays` for the figures (npz layout of the matching subcommand),
    `measured` for the claims, `seconds` its wall time (compilation included)."""

    name: str
    arrays: dict
    measured: dict
    seconds: float = 0.0


def _f(x) -> float:
    return float(np.asarray(x))


def _timed(fn):
    def run(*args, **kwargs):
        t0 = time.perf_counter()
        study = fn(*args, **kwargs)
        study.seconds = time.perf_counter() - t0
        return study

    run.__doc__, run.__name__ = fn.__doc__, fn.__name__
    return run


def _oscillating(rate) -> np.ndarray:
    """Sign changes of `rate` [rad/s] above `OSCILLATION_RATE` along the last axis (NaN, e.g.
    beyond a route's end, counts as below it)."""
    r = np.asarray(rate)
    flat = r.reshape(-1, r.shape[-1])
    count = jax.vmap(lambda v: oscillations(v, OSCILLATION_RATE))(np.nan_to_num(flat))
    return np.asarray(count).reshape(r.shape[:-1])


def envelope_oscillations(envelope, dt: float) -> np.ndarray:
    """Sign changes of the rate of a predicted envelope `(..., T)` [rad] sampled every `dt`
    [s] (above `OSCILLATION_RATE`); NaN samples (beyond a route's end) are left out, never
    read as a drop to zero."""
    return _oscillating(np.diff(np.asarray(envelope), axis=-1) / dt)


def lateral_offset(x, y, x_nom, y_nom) -> np.ndarray:
    """The offset [m] of points `(x, y)` `(W, N, T)` from the nominal ones `(W, T)` at the same
    times, across the nominal direction of travel (positive to its left)."""
    hx, hy = np.gradient(np.asarray(x_nom), axis=-1), np.gradient(np.asarray(y_nom), axis=-1)
    norm = np.hypot(hx, hy)
    dx, dy = np.asarray(x) - x_nom[:, None], np.asarray(y) - y_nom[:, None]
    return (hx[:, None] * dy - hy[:, None] * dx) / norm[:, None]


# ------------------------------------------------------------------ Figs 2-4
@_timed
def sensitivity_study(params: TruckParams, sizes: Sizes) -> Study:
    """Figs 2-4: ramp steer 0 -> 8 deg at 50 km/h over 5 s, the normalised sensitivities to the
    paper's six trailer parameters; the x_t / y_t ratio over speed and steering; with
    `sizes.rank` every parameter ranked; with `sizes.closed_loop` open against closed loop on
    IC."""
    sens = sensitivities(ramp_steer(), params, PAPER_PARAMETERS)
    arrays = sens.arrays()
    t = np.asarray(sens.t)
    n = np.asarray(sens.normalised)  # (P, T, m)

    def series(sig, par):
        return n[sens.wrt.index(par), :, sens.names.index(sig)]

    ca = "axles.trailer.C_alpha"
    peak = {s: {p: _f(np.abs(series(s, p)).max()) for p in sens.wrt}
            for s in ("x_t", "y_t", "roll_s", "yaw_s", "roll_t", "yaw_t")}
    # periodicity of the roll sensitivity to I_xx,s: its extrema, the sign changes of its rate
    # between samples whose rate exceeds 5 % of the largest (small wiggles ignored)
    r = series("roll_s", "trailer.Ixx")
    dr = np.gradient(r, t)
    big = np.flatnonzero(np.abs(dr) > 0.05 * np.abs(dr).max())
    flips = big[1:][np.sign(dr[big[1:]]) != np.sign(dr[big[:-1]])]
    ext_t = t[flips]
    # the roll sensitivity to I_zz,s against the roll angle (cross-coupling through the roll)
    izz_roll = np.abs(series("roll_s", "trailer.Izz"))
    roll = np.abs(np.asarray(sens.signals)[:, sens.names.index("roll_s")])
    corr = _f(np.corrcoef(izz_roll, roll)[0, 1])
    measured = {
        "peak_x_t_over_y_t_C_alpha": peak["x_t"][ca] / peak["y_t"][ca],
        "peak": {k: {p: (np.degrees(v) if k.startswith(("roll", "yaw")) else v)
                     for p, v in d.items()} for k, d in peak.items()},
        "peak_units": {"x_t": "m", "y_t": "m", "roll_s": "deg", "yaw_s": "deg",
                       "roll_t": "deg", "yaw_t": "deg"},
        "roll_s_Ixx_extrema_s": [round(float(v), 3) for v in ext_t],
        "roll_s_Ixx_period_s": _f(2 * np.mean(np.diff(ext_t))) if len(ext_t) > 2 else None,
        "roll_s_Izz_over_Ixx": peak["roll_s"]["trailer.Izz"] / peak["roll_s"]["trailer.Ixx"],
        "roll_s_Izz_corr_with_roll": corr,
    }
    sweep = speed_steer_sweep(params, sizes.sweep_speeds_kmh, sizes.sweep_steer_deg)
    ratio, lifted = np.asarray(sweep.ratio()), np.asarray(sweep.lift_off)
    arrays.update(sweep_speeds_kmh=np.asarray(sizes.sweep_speeds_kmh),
                  sweep_steer_deg=np.asarray(sizes.sweep_steer_deg),
                  sweep_ratio_x_t_y_t=ratio, sweep_lift_off=lifted)
    ok = ~lifted
    speeds, steer = np.meshgrid(sizes.sweep_speeds_kmh, sizes.sweep_steer_deg, indexing="ij")
    y_more, x_more = ok & (ratio < 1), ok & (ratio >= 1)

    def mean(a, where):
        return float(a[where].mean()) if where.any() else None

    planar = np.asarray(sweep.peak)  # (S, D, 4): x_t, y_t, x_s, y_s
    both_ok = (ok[:, 1:] & ok[:, :-1])[..., None] & np.ones(planar.shape[-1], bool)
    rises = np.diff(planar, axis=1) > 0  # from one final angle to the next
    at = {v: k for k, v in enumerate(sizes.sweep_speeds_kmh)}
    d8 = {v: k for k, v in enumerate(sizes.sweep_steer_deg)}.get(8.0)
    measured["growth_with_steering"] = {
        "rising_steps": int(rises[both_ok].sum()), "steps": int(both_ok.sum()),
        "at_50_kmh": ({sig: planar[at[50.0], :, k].tolist()
                       for k, sig in enumerate(sweep.signals)} if 50.0 in at else None)}
    measured["lift_off_at_paper_point"] = (bool(lifted[at[50.0], d8])
                                           if 50.0 in at and d8 is not None else None)
    measured["sweep"] = {
        "ratio_x_t_over_y_t": np.where(ok, ratio, np.nan).tolist(),
        "speeds_kmh": list(sizes.sweep_speeds_kmh), "steer_deg": list(sizes.sweep_steer_deg),
        "lift_off": lifted.tolist(),
        "points_y_t_more_sensitive": np.stack([speeds[y_more], steer[y_more]], 1).tolist(),
        "mean_speed_kmh_y_t_more": mean(speeds, y_more),
        "mean_speed_kmh_x_t_more": mean(speeds, x_more),
        "mean_steer_deg_y_t_more": mean(steer, y_more),
        "mean_steer_deg_x_t_more": mean(steer, x_more),
    }
    if sizes.rank:
        ranked = importance(sensitivities(ramp_steer(), params, params.leaf_names()))
        arrays.update(rank_wrt=np.array(ranked.wrt), rank_signals=np.array(ranked.signals),
                      rank_peak=np.asarray(ranked.peak))
        measured["ranking"] = {sig: [name for name, _ in ranked.ranking(sig)[:8]]
                               for sig in ranked.signals}
        measured["ranking_without_coordinates"] = {
            sig: [name for name, _ in ranked.ranking(sig)
                  if name.split(".")[-1] not in COORDINATES][:8] for sig in ranked.signals}
    if sizes.closed_loop:
        ic = get_scenario("increasing-curve")
        closed = sensitivities(ic, params, PAPER_PARAMETERS, open_loop=False)
        opened = sensitivities(ic, params, PAPER_PARAMETERS, open_loop=True)
        cl = closed.arrays(prefix="cl_")
        cl.update(opened.arrays(prefix="cl_open_"))
        cl["cl_t"] = cl.pop("t")
        arrays.update(cl)
        measured["closed_loop"] = {
            sig: {p: {"open": _f(np.abs(opened.series(sig, p)).max()),
                      "closed": _f(np.abs(closed.series(sig, p)).max())}
                  for p in PAPER_PARAMETERS}
            for sig in ("lateral_s", "roll_s")}
    return Study("sensitivity", arrays, measured)


# ------------------------------------------------------------------ Figs 5-6 and beyond
@_timed
def prediction_study(params: TruckParams, sizes: Sizes, scenario: str, *, seed: int = 0,
                     beyond: bool = False) -> Study:
    """Figs 5 (IC) and 6 (OT): the nominal closed-loop run's inputs replayed by `sizes.samples`
    models per eps of U(mu -+ eps mu) over the paper's six parameters, restarted from the
    nominal state every 1 s over a 5 s horizon. With `beyond` also, on the window of the
    largest nominal trailer roll, Monte Carlo against linearised and sigma-point propagation
    and the worst-case search, at eps 15 %."""
    sc = get_scenario(scenario)
    protocol = make_protocol(sc, params, reinit=1.0, horizon=5.0, dt=0.05)
    names = protocol.state_names
    arrays = {"t0": np.asarray(protocol.t0), "t": np.asarray(protocol.t),
              "eps": np.asarray(EPS), "wrt": np.array(PAPER_PARAMETERS),
              "run_t": np.asarray(protocol.run.t)}
    for i, name in enumerate(names):
        arrays[f"run_{name}"] = np.asarray(protocol.run.x[:, i])
    arrays["path_x"], arrays["path_y"] = np.asarray(sc.path.x), np.asarray(sc.path.y)
    keep = ("x_s", "y_s", "roll_s", "roll_rate_s")
    measured = {"scenario": sc.name, "samples": sizes.samples, "windows": len(protocol.t0),
                "eps": {}}
    nominal = None
    for eps in EPS:
        pred = predict(protocol, Uniform.relative(params, PAPER_PARAMETERS, eps),
                       n=sizes.samples, seed=seed)
        if nominal is None:
            nominal = pred.nominal
            for i, name in enumerate(names):
                arrays[f"nominal_{name}"] = pred.nominal[..., i]
        arrays.update(pred.arrays(f"eps{eps:g}_", keep))
        dx = pred.state("x_s") - nominal[:, None, :, names.index("x_s")]
        dy = pred.state("y_s") - nominal[:, None, :, names.index("y_s")]
        dist = np.hypot(dx, dy)  # (W, N, T)
        lateral = lateral_offset(pred.state("x_s"), pred.state("y_s"),
                                 nominal[..., names.index("x_s")],
                                 nominal[..., names.index("y_s")])
        roll = np.degrees(np.abs(pred.state("roll_s")))
        osc = _oscillating(pred.state("roll_rate_s"))  # (W, N)
        settled = _oscillating(pred.state("roll_rate_s")[..., pred.t >= SETTLE])
        ok = pred.status == 0
        measured["eps"][f"{eps:g}"] = {
            "max_displacement_m": _f(np.nanmax(dist)),
            "max_lateral_displacement_m": _f(np.nanmax(np.abs(lateral))),
            "p95_displacement_m": _f(np.nanquantile(np.nanmax(dist, axis=(0, 2)), 0.95)),
            "peak_roll_deg": _f(np.nanmax(roll)),
            "samples_over_limit": int(np.sum(np.nanmax(roll, axis=(0, 2)) > ROLL_LIMIT_DEG)),
            "samples_oscillating": int(np.sum(np.any((osc >= 2) & ok, axis=0))),
            "samples_oscillating_after_settling": int(np.sum(np.any((settled >= 2) & ok,
                                                                    axis=0))),
            "failed": int(np.sum(~ok)),
        }
    measured["nominal_peak_roll_deg"] = _f(np.degrees(np.abs(nominal[..., names.index("roll_s")]
                                                             ).max()))
    measured["nominal_oscillating_windows"] = int(np.sum(
        _oscillating(nominal[..., names.index("roll_rate_s")]) >= 2))
    if beyond:
        arrays_b, measured["beyond"] = _beyond(protocol, params, sizes, seed, nominal, names)
        arrays.update(arrays_b)
    return Study(f"prediction_{sc.name}", arrays, measured)


def _beyond(protocol, params, sizes, seed, nominal, names):
    eps = EPS[-1]
    w = int(np.argmax(np.abs(nominal[..., names.index("roll_s")]).max(axis=1)))
    dist = Uniform.relative(params, PAPER_PARAMETERS, eps)
    risk = PeakRoll()
    timings = {}
    t0 = time.perf_counter()
    mc = monte_carlo(protocol, dist, risk, n=sizes.mc_samples, seed=seed, windows=[w],
                     states=False)
    t1 = time.perf_counter()
    lin = linearised(protocol, dist, risk, windows=[w])
    t2 = time.perf_counter()
    ut = unscented(protocol, dist, risk, windows=[w])
    t3 = time.perf_counter()
    wc = (worst_case(protocol, dist, risk, windows=[w], seed=seed + 10_000)
          if sizes.worst_case else None)
    t4 = time.perf_counter()
    timings = {"monte_carlo": t1 - t0, "linearised": t2 - t1, "unscented": t3 - t2,
               "worst_case": t4 - t3 if wc is not None else None}
    p = f"beyond_eps{eps:g}_"
    arrays = {"beyond_window": np.asarray(w), "beyond_t0": np.asarray(protocol.t0[w]),
              p + "mc_risk": mc.risk_samples[0], p + "lin_mean": lin.risk_mean[0],
              p + "lin_std": lin.risk_std[0], p + "ut_mean": ut.risk_mean[0],
              p + "ut_std": ut.risk_std[0]}
    if wc is not None:
        arrays.update({p + "worst_risk": wc.risk[0], p + "worst_values": wc.values[0]})
    deg = np.degrees
    samples = np.asarray(mc.risk_samples[0])
    measured = {
        "eps": eps, "window_t0_s": _f(protocol.t0[w]), "mc_samples": sizes.mc_samples,
        "risk": "peak |trailer roll| over the horizon [deg]",
        "monte_carlo": {"mean": _f(deg(mc.risk_mean[0])), "std": _f(deg(mc.risk_std[0])),
                        "max": _f(deg(np.nanmax(samples)))},
        "linearised": {"mean": _f(deg(lin.risk_mean[0])), "std": _f(deg(lin.risk_std[0]))},
        "unscented": {"mean": _f(deg(ut.risk_mean[0])), "std": _f(deg(ut.risk_std[0]))},
        "worst_case": _f(deg(wc.risk[0])) if wc is not None else None,
        "worst_of_100_samples": _f(deg(np.nanmax(samples[:100]))),
        "seconds": timings,
    }
    return arrays, measured


# ------------------------------------------------------------------ Fig 7
@_timed
def adaptation_study(params: TruckParams, sizes: Sizes, *, seed: int = 0) -> Study:
    """Fig 7: IC with the rollover warning driving the speed (eps 15 %, decisions every 1 s
    over a 5 s horizon, roll limit 4 deg, LTR 0.8): the nominal plant's predicted trailer
    roll without and with adaptation, and `sizes.plants` unknown plants compared."""
    sc = get_scenario("increasing-curve")
    adaptation = SpeedAdaptation(limits=Limits.from_degrees(ROLL_LIMIT_DEG, 0.8),
                                 indicators=ROLLOVER, interval=1.0, horizon=5.0)
    dist = Uniform.relative(params, PAPER_PARAMETERS, EPS[-1])
    ev = evaluate(TractorSemitrailer(), sc, dist, plants=sizes.plants,
                  samples=sizes.adaptation_samples, seed=seed, adaptation=adaptation)
    arrays = ev.arrays(sc.route_end)
    measured = {"plants": sizes.plants, "samples": sizes.adaptation_samples, "eps": EPS[-1],
                "indicators": list(ROLLOVER), "unused_indicators": list(LANE_DEPARTURE)}
    dt = float(np.diff(arrays["t_prediction"][:2])[0])
    for flag in ("without", "with"):
        p = f"nominal_{flag}_"
        before = arrays["t_decision"] < arrays[p + "t_end"]
        up, lo = arrays[p + "roll_s_upper"][before], arrays[p + "roll_s_lower"][before]
        env = np.concatenate([up, lo])  # (2K, Tp), NaN beyond the route's end
        osc = envelope_oscillations(env, dt)
        settled = envelope_oscillations(env[:, arrays["t_prediction"] >= SETTLE], dt)
        measured[flag] = {
            "predicted_peak_roll_deg": _f(np.degrees(np.nanmax(np.abs(env)))),
            "envelope_oscillations": int(np.sum(osc >= 2)),
            "envelope_oscillations_after_settling": int(np.sum(settled >= 2)),
            "plant_peak_roll_deg": _f(np.degrees(np.nanmax(np.abs(
                arrays[p + "roll_s"][arrays[p + "t"] <= arrays[p + "t_end"]])))),
            "t_end_s": _f(arrays[p + "t_end"]),
        }
    measured["table"] = {r[0]: {"without": r[1], "with": r[2]} for r in ev.table()}
    measured["checks"] = ev.checks()
    return Study("adaptation", arrays, measured)


# ------------------------------------------------------------------ estimation (section II-B)
def truth(params: TruckParams) -> TruckParams:
    """The "true" truck of the estimation example (`TRUTH` applied to `params`)."""
    names = tuple(TRUTH)
    return params.with_values(names, np.asarray(params.values(names)) * np.array(
        [TRUTH[n] for n in names]))


@_timed
def estimation_study(params: TruckParams, sizes: Sizes, *, seed: int = 0) -> Study:
    """The paper's parameterisation by the prediction-error method (its section II-B), on
    synthetic recordings of a "true" truck: the eight parameters it changes fitted from
    `params` by Levenberg-Marquardt (output error) on `sizes.train`, and the fit on
    `sizes.held_out` against the noisy recordings and against the noise-free truth."""
    model = TractorSemitrailer()
    true = truth(params)
    names = tuple(TRUTH)
    runs = sizes.train + sizes.held_out
    keys = jax.random.split(jax.random.key(seed), len(runs))
    recs = {m: synthetic_recording(model, true, m, key=k) for m, k in zip(runs, keys)}
    clean = {m: synthetic_recording(model, true, m, key=keys[0], noise={})
             for m in sizes.held_out}
    train = [Experiment.from_recording(recs[m]) for m in sizes.train]
    res = fit(model, params, train, names, method="lm", steps=sizes.fit_steps)
    held = [Experiment.from_recording(recs[m]) for m in sizes.held_out]
    held_clean = [Experiment.from_recording(clean[m]) for m in sizes.held_out]
    fit_noisy, fit_clean = fits(model, res.params, held), fits(model, res.params, held_clean)
    start_clean = fits(model, params, held_clean)
    tv = np.asarray(true.values(names))
    z = (np.asarray(res.values) - tv) / np.asarray(res.std)
    measured = {
        "free": list(names), "train": list(sizes.train), "held_out": list(sizes.held_out),
        "truth": tv.tolist(), "start": np.asarray(res.start).tolist(),
        "estimate": np.asarray(res.values).tolist(), "std": np.asarray(res.std).tolist(),
        "z": z.tolist(), "rel_error": ((np.asarray(res.values) - tv) / tv).tolist(),
        "unidentifiable": [bool(f) for f in res.unidentifiable],
        "correlation_max": _f(np.max(np.abs(np.asarray(res.correlation)
                                            - np.eye(len(names))))),
        "steps": res.steps, "converged": bool(res.success),
        "loss": [float(res.loss_history[0]), float(res.loss_history[-1])],
        "fit_train": res.fit, "fit_held_out": fit_noisy, "fit_held_out_noise_free": fit_clean,
        "fit_held_out_noise_free_at_start": start_clean,
    }
    arrays = {"names": np.array(names), "truth": tv, "start": np.asarray(res.start),
              "values": np.asarray(res.values), "std": np.asarray(res.std),
              "correlation": np.asarray(res.correlation)}
    exps = train + held
    for e, y0, y1 in zip(exps, predictions(model, params, exps), predictions(model, res.params,
                                                                            exps)):
        arrays[f"{e.name}_t"] = np.asarray(e.t)
        arrays[f"{e.name}_measured"] = np.where(np.asarray(e.mask), np.asarray(e.y), np.nan)
        arrays[f"{e.name}_start"], arrays[f"{e.name}_fitted"] = y0, y1
        arrays[f"{e.name}_signals"] = np.array(e.measured)
    return Study("estimation", arrays, measured)


STAGES: Sequence[str] = ("sensitivity", "prediction_increasing-curve", "prediction_overtake",
                         "adaptation", "estimation")
# the order to start them in, the longest first (measured at the quick size)
STAGES_BY_COST: Sequence[str] = ("estimation", "prediction_increasing-curve", "adaptation",
                                 "sensitivity", "prediction_overtake")


def run_stage(name: str, params: TruckParams, sizes: Sizes) -> Study:
    """The study of the stage `name` (one of `STAGES`)."""
    if name == "sensitivity":
        return sensitivity_study(params, sizes)
    if name == "prediction_increasing-curve":
        return prediction_study(params, sizes, "increasing-curve", beyond=True)
    if name == "prediction_overtake":
        return prediction_study(params, sizes, "overtake")
    if name == "adaptation":
        return adaptation_study(params, sizes)
    if name == "estimation":
        return estimation_study(params, sizes)
    raise ValueError(f"unknown stage {name!r}; known: {', '.join(STAGES)}")
