"""Fig 7 (the speed adaptation, the paper's section V-B-1) and the estimation example (its
section II-B), and the stages of `jaxtruck paper`."""

from collections.abc import Sequence

import jax
import numpy as np

from .._core import to_float as _f
from .._errors import InputError
from ..estimation import Experiment, fit, fits, predictions, synthetic_recording
from ..model import PAPER_PARAMETERS, ROLL_LIMIT_DEG, TractorSemitrailer, TruckParams
from ..safety import LANE_DEPARTURE, ROLLOVER, Limits, SpeedAdaptation, evaluate
from ..sim import get_scenario
from ..uncertainty import Uniform
from ._limits import limits_study
from ._planning import planning_study
from ._predictions import prediction_study
from ._sensitivity import sensitivity_study
from ._sizes import EPS, SETTLE, TRUTH, Sizes, Study, envelope_oscillations, timed


@timed
def adaptation_study(params: TruckParams, sizes: Sizes, *, seed: int = 0,
                     model: TractorSemitrailer | None = None) -> Study:
    """Fig 7: IC with the rollover warning driving the speed (eps 15 %, decisions every 1 s
    over a 5 s horizon, roll limit 4 deg, LTR 0.8): the nominal plant's predicted trailer
    roll without and with adaptation, and `sizes.plants` unknown plants compared."""
    sc = get_scenario("increasing-curve")
    adaptation = SpeedAdaptation(limits=Limits.from_degrees(ROLL_LIMIT_DEG, 0.8),
                                 indicators=ROLLOVER, interval=1.0, horizon=5.0)
    dist = Uniform.relative(params, PAPER_PARAMETERS, EPS[-1])
    ev = evaluate(model or TractorSemitrailer(), sc, dist, plants=sizes.plants,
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


def truth(params: TruckParams) -> TruckParams:
    """The "true" truck of the estimation example (`TRUTH` applied to `params`)."""
    names = tuple(TRUTH)
    return params.with_values(names, np.asarray(params.values(names)) * np.array(
        [TRUTH[n] for n in names]))


@timed
def estimation_study(params: TruckParams, sizes: Sizes, *, seed: int = 0,
                     model: TractorSemitrailer | None = None) -> Study:
    """The paper's parameterisation by the prediction-error method (its section II-B), on
    synthetic recordings of a "true" truck: the eight parameters it changes fitted from
    `params` by Levenberg-Marquardt (output error) on `sizes.train`, and the fit on
    `sizes.held_out` against the noisy recordings and against the noise-free truth (`model`
    both makes the recordings and is fitted; default the linear-tyre truck)."""
    model = model or TractorSemitrailer()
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
    arrays = {**res.arrays(), "truth": tv}
    exps = train + held
    for e, y0, y1 in zip(exps, predictions(model, params, exps), predictions(model, res.params,
                                                                            exps)):
        arrays[f"{e.name}_t"] = np.asarray(e.t)
        arrays[f"{e.name}_measured"] = np.where(np.asarray(e.mask), np.asarray(e.y), np.nan)
        arrays[f"{e.name}_start"], arrays[f"{e.name}_fitted"] = y0, y1
        arrays[f"{e.name}_signals"] = np.array(e.measured)
    return Study("estimation", arrays, measured)


STAGES: Sequence[str] = ("sensitivity", "prediction_increasing-curve", "prediction_overtake",
                         "adaptation", "estimation", "limits", "planning")
# the order to start them in, the longest first (measured at the quick size)
STAGES_BY_COST: Sequence[str] = ("planning", "adaptation", "estimation",
                                 "prediction_increasing-curve", "limits", "sensitivity",
                                 "prediction_overtake")


def run_stage(name: str, params: TruckParams, sizes: Sizes,
              model: TractorSemitrailer | None = None) -> Study:
    """The study of the stage `name` (one of `STAGES`) with `model` (default the linear-tyre
    truck)."""
    if name == "sensitivity":
        return sensitivity_study(params, sizes, model=model)
    if name == "prediction_increasing-curve":
        return prediction_study(params, sizes, "increasing-curve", beyond=True, model=model)
    if name == "prediction_overtake":
        return prediction_study(params, sizes, "overtake", model=model)
    if name == "adaptation":
        return adaptation_study(params, sizes, model=model)
    if name == "estimation":
        return estimation_study(params, sizes, model=model)
    if name == "limits":
        return limits_study(params, sizes, model)
    if name == "planning":
        return planning_study(params, sizes, model=model)
    raise InputError(f"unknown stage {name!r}; known: {', '.join(STAGES)}")
