"""The paper's claims, each with a verdict function over what `jaxtruck paper` measured.

The paper's figure files are not available, so its text is what is compared: the
quantitative and qualitative statements of sections II-B and V that a run can measure (its
interpretations, e.g. that steering magnitude matters more than speed on OT, are left to the
reader of the numbers), each as a `Claim` with the
paper's words, how jaxtruck measures it and a verdict function over the studies' `measured`
dicts (`Study.measured`, keyed by study name). Verdicts are computed from the run:
`reproduced`, `differs` (with the numbers), or `not run` (its study was not part of this
run). Thresholds that turn a qualitative word into a number ("well above", "several",
"approx 0.5 m") are stated in `how`.
"""

import dataclasses
from collections.abc import Callable

from ..model import PAPER_PARAMETERS


@dataclasses.dataclass(frozen=True)
class Claim:
    """`id`, `where` (section / figure of the paper), `text` (the paper's words), `how` (what
    jaxtruck measures and the threshold), `study` (the study it needs), `judge(measured) ->
    (verdict_ok: bool, ours: str)` with `measured` that study's dict."""

    id: str
    where: str
    text: str
    how: str
    study: str
    judge: Callable[[dict], tuple[bool | None, str]]


def _g(v, digits=3) -> str:
    return "n/a" if v is None or v != v else f"{v:.{digits}g}"


def _pem(m):
    clean = [v for run in m["fit_held_out_noise_free"].values() for v in run.values()]
    noisy = [v for run in m["fit_held_out"].values() for v in run.values()]
    start = [v for run in m.get("fit_held_out_noise_free_at_start", {}).values()
             for v in run.values()]
    ok = min(clean) >= 95.0
    return ok, (f"held-out runs {', '.join(m['held_out'])} (trained on "
                f"{', '.join(m['train'])}; {m.get('steps', '?')} LM steps, "
                f"{'converged' if m.get('converged') else 'not converged to tolerance'}): "
                f"fit against the noise-free truth {min(clean):.1f}-{max(clean):.1f} % "
                + (f"(nominal start {min(start):.1f}-{max(start):.1f} %)" if start else "")
                + f", against the noisy recording {min(noisy):.1f}-{max(noisy):.1f} %")


def _growth(m):
    g = m["growth_with_steering"]
    r, n = g["rising_steps"], g["steps"]
    at50 = g.get("at_50_kmh") or {}
    line = "; at 50 km/h " + ", ".join(
        f"{k} " + "/".join(_g(v, 2) for v in vals) + " m" for k, vals in at50.items()) \
        if at50 else ""
    return n > 0 and r >= 0.9 * n, (
        f"peak |p dx/dp| (C_alpha,s) rises with the final steering angle in {r} of {n} steps "
        f"of the grid (2-12 deg, below lift-off, x_t y_t x_s y_s){line} over 2-12 deg")


def _xt_yt(m):
    r = m["peak_x_t_over_y_t_C_alpha"]
    lift = (" (in this model a wheel of that run lifts off near its end)"
            if m.get("lift_off_at_paper_point") else "")
    return r > 1, f"peak |p dx_t/dC| / peak |p dy_t/dC| = {r:.3g} at 50 km/h, 8 deg{lift}"


def _sweep(m):
    s = m["sweep"]
    below = s["points_y_t_more_sensitive"]
    lo_v, hi_v = s["mean_speed_kmh_y_t_more"], s["mean_speed_kmh_x_t_more"]
    lo_d, hi_d = s["mean_steer_deg_y_t_more"], s["mean_steer_deg_x_t_more"]
    ok = bool(below) and hi_v is not None and lo_v < hi_v and lo_d > hi_d
    trend = ""
    if "steer_deg" in s and 8.0 in s["steer_deg"]:
        j = s["steer_deg"].index(8.0)
        trend = ("; the ratio at 8 deg over " + "/".join(f"{v:g}" for v in s["speeds_kmh"])
                 + " km/h: " + "/".join(_g(row[j], 2) for row in s["ratio_x_t_over_y_t"])
                 + " (n/a: a wheel lifted off)")
    return ok, (f"y_t more sensitive at {len(below)} of the grid's points (without lift-off); "
                f"mean speed there {_g(lo_v)} km/h against {_g(hi_v)} km/h where x_t is, mean "
                f"final steering {_g(lo_d)} deg against {_g(hi_d)} deg{trend}")


def _izz(m):
    r, c = m["roll_s_Izz_over_Ixx"], m["roll_s_Izz_corr_with_roll"]
    return r >= 0.1, (f"peak roll sensitivity to I_zz,s {r:.3g}x that to I_xx,s; correlation "
                      f"of |p d roll_s/dI_zz| with |roll_s| over the run {c:.2f}")


def _period(m):
    ext, period = m["roll_s_Ixx_extrema_s"], m["roll_s_Ixx_period_s"]
    return len(ext) >= 4, (f"{len(ext)} extrema of p d roll_s/dI_xx,s in 5 s, period "
                           f"{_g(period)} s")


def _mh(m):
    peaks = m["peak"]["roll_s"]
    top = sorted(peaks, key=peaks.get, reverse=True)[:2]
    yaw = m["peak"]["yaw_s"]
    return set(top) == {"trailer.m", "trailer.h"}, (
        "largest peak roll_s sensitivities: " + ", ".join(
            f"{p} {peaks[p]:.3g} deg" for p in sorted(peaks, key=peaks.get, reverse=True)[:3])
        + "; yaw_s: m " + f"{yaw['trailer.m']:.3g} deg, h {yaw['trailer.h']:.3g} deg")


def _others(m):
    if "ranking_without_coordinates" not in m:
        return None, "the ranking of every parameter runs at the full size only"
    lines, ok = [], True
    for sig in ("y_s", "roll_s"):
        ranked = m["ranking_without_coordinates"][sig]
        trailer = [n for n in ranked if n.startswith(("trailer.", "axles.trailer."))]
        first = trailer[0] if trailer else None
        ok &= first in PAPER_PARAMETERS
        lines.append(f"{sig}: most influential trailer parameter {first} (top 3: "
                     + ", ".join(ranked[:3]) + "; with the coordinates: "
                     + ", ".join(m["ranking"][sig][:3]) + ")")
    return ok, "; ".join(lines)


def _c_alpha(m):
    if "ranking_without_coordinates" not in m:
        return None, "the ranking of every parameter runs at the full size only"
    tops = {sig: m["ranking_without_coordinates"][sig][:3] for sig in ("y_t", "y_s")}
    ok = all(any(n.endswith(".C_alpha") for n in top) for top in tops.values())
    return ok, "; ".join(f"{sig}: top 3 " + ", ".join(top) for sig, top in tops.items())


def _displacement(m):
    d = m["eps"]["0.15"]["max_lateral_displacement_m"]
    each = ", ".join(f"eps {100 * float(e):g} % {v['max_lateral_displacement_m']:.2f} m "
                     f"({v['max_displacement_m']:.2f} m in distance)"
                     for e, v in m["eps"].items())
    return 0.25 <= d <= 1.0, ("worst lateral offset of the trailer CoG from the nominal "
                              f"prediction: {each}")


def _roll(m):
    e = m["eps"]["0.15"]
    ok = e["peak_roll_deg"] >= 1.25 * 4.0 and e["samples_over_limit"] >= 1
    return ok, (f"peak predicted trailer roll {e['peak_roll_deg']:.2f} deg at eps 15 % "
                f"({e['samples_over_limit']}/{m['samples']} samples over 4 deg), "
                f"{m['eps']['0.1']['peak_roll_deg']:.2f} at 10 %, "
                f"{m['eps']['0.05']['peak_roll_deg']:.2f} at 5 %, nominal "
                f"{m['nominal_peak_roll_deg']:.2f} deg")


def _osc(m):
    e = m["eps"]["0.15"]
    return e["samples_oscillating"] >= 2, (
        f"{e['samples_oscillating']}/{m['samples']} samples at eps 15 % with a roll-rate "
        f"cycle above 0.02 rad/s in a window ({m['eps']['0.1']['samples_oscillating']} at 10 %, "
        f"{m['eps']['0.05']['samples_oscillating']} at 5 %; the nominal model in "
        f"{m['nominal_oscillating_windows']} windows); after the first 1.5 s of each window "
        f"(the restart transient) {e.get('samples_oscillating_after_settling', 'n/a')} at "
        f"15 %")


def _minor(m):
    over = {e: v["samples_over_limit"] for e, v in m["eps"].items()}
    first = min((float(e) for e, n in over.items() if n), default=None)
    return first is not None and first <= 0.10, (
        "samples over 4 deg at 45 km/h: "
        + ", ".join(f"eps {100 * float(e):g} % {n}/{m['samples']}" for e, n in over.items()))


def _ot_spread(m):
    ic, ot = m["prediction_increasing-curve"], m["prediction_overtake"]
    a, b = (x["eps"]["0.15"]["max_lateral_displacement_m"] for x in (ic, ot))
    return b < a, f"worst lateral offset at eps 15 %: OT {b:.2f} m, IC {a:.2f} m"


def _fig7(m):
    w, wo = m["with"], m["without"]
    ok = (w["envelope_oscillations"] == 0 and w["predicted_peak_roll_deg"] <= 4.0
          and w["plant_peak_roll_deg"] <= 4.0)
    return ok, (f"nominal plant's predictions (eps 15 %): oscillating envelope windows "
                f"{wo['envelope_oscillations']} without, {w['envelope_oscillations']} with "
                f"adaptation ({wo.get('envelope_oscillations_after_settling', 'n/a')} and "
                f"{w.get('envelope_oscillations_after_settling', 'n/a')} after the first 1.5 s "
                f"of each window); predicted peak roll {wo['predicted_peak_roll_deg']:.2f} -> "
                f"{w['predicted_peak_roll_deg']:.2f} deg; plant's peak "
                f"{wo['plant_peak_roll_deg']:.2f} -> {w['plant_peak_roll_deg']:.2f} deg; route "
                f"end at {wo['t_end_s']:.1f} s -> {w['t_end_s']:.1f} s")


CLAIMS = (
    Claim("pem-accuracy", "II-B", "Using the PEM, the cornering stiffnesses, friction "
          "coefficients, and coefficients governing the suspension dynamics were determined, "
          "yielding satisfactory results with over 95 % prediction accuracy across several "
          "scenarios.",
          "eight parameters fitted by Levenberg-Marquardt to synthetic recordings with noise; "
          "reproduced if every output of every held-out run fits >= 95 % (MATLAB compare's "
          "fit) against the noise-free truth. An easier test than the paper's: the truth has "
          "this model's structure and differs in exactly the eight fitted parameters (the "
          "paper fitted to TruckMaker, a different model), the inputs are noise-free, and "
          "no friction coefficient is fitted (the linear tyres have none)", "estimation",
          _pem),
    Claim("sens-growth", "V-A, Fig 2", "Unsurprisingly, as the steering angle increases, the "
          "sensitivities increase as well.",
          "the peak |p dx/dp| (C_alpha,s) of x_t, y_t, x_s, y_s over ramps to 2-12 deg at "
          "20-70 km/h: reproduced if it rises from one final angle to the next in at least "
          "90 % of the grid's steps (points with a wheel lift-off left out)", "sensitivity",
          _growth),
    Claim("x-over-y", "V-A, Fig 2", "the tractor longitudinal position x_t is seemingly more "
          "sensitive than its respective lateral position y_t.",
          "peak |p dx_t/dC_alpha,s| / peak |p dy_t/dC_alpha,s| on the ramp steer (50 km/h, "
          "0 -> 8 deg, 5 s): reproduced if > 1", "sensitivity", _xt_yt),
    Claim("x-over-y-speed", "V-A", "This behavior showed strong correlation with the vehicle "
          "speed; for lower speeds and greater steering angles, the opposite behavior was "
          "recorded.",
          "the same ratio over 20-70 km/h and 2-12 deg final steering: reproduced if some "
          "points have y_t more sensitive and they lie at lower mean speed and larger mean "
          "steering than the others", "sensitivity", _sweep),
    Claim("izz-cross", "V-A, Fig 3", "there is an expected cross-correlation when the vehicle "
          "starts rolling or pitching. This phenomenon is clearly visible when studying the "
          "sensitivity toward I_zz,s. As the front wheel steering angle increases, the vehicle "
          "will develop a larger roll angle, affecting the sensitivity trajectory.",
          "the peak roll sensitivity to I_zz,s (a yaw inertia) at least 10 % of that to "
          "I_xx,s (the roll inertia); its correlation with the roll angle reported",
          "sensitivity", _izz),
    Claim("roll-periodic", "V-A, Fig 3", "The periodicity in the roll angle is explained by "
          "the dynamics of the suspension system.",
          "the roll sensitivity to I_xx,s has at least 4 extrema in the 5 s (two periods)",
          "sensitivity", _period),
    Claim("m-h-impact", "V-A, Fig 4", "both of these parameters [m_s, h_s] have significant "
          "impact on the sensitivity trajectories. The trajectories with respect to h_s "
          "precisely illustrate the vulnerability toward minor changes in the trailer "
          "dimensions and their impact on the roll angle.",
          "m_s and h_s have the two largest peak roll_s sensitivities of the six", "sensitivity",
          _mh),
    Claim("c-alpha-lateral", "V-A", "The cornering stiffness is one of the most important "
          "model parameters for accurate prediction of lateral position.",
          "every parameter ranked by peak |p dy/dp| on the ramp steer (the geometry's "
          "coordinates left out: their p dx/dp depends on where their origin is): reproduced "
          "if a cornering stiffness is among the top 3 for both y_t and y_s", "sensitivity",
          _c_alpha),
    Claim("others-less", "V-A", "Additional parameters were investigated but found to have "
          "less impact on the system and were therefore omitted.",
          "every parameter ranked (jacfwd in all directions), the geometry's coordinates (x_G, "
          "axle positions, outline, tracks, h_H) left out, the CoG heights kept: reproduced "
          "if, for y_s and roll_s, the most influential trailer parameter is one of the "
          "paper's six (the ranking with the coordinates is reported beside it)",
          "sensitivity", _others),
    Claim("ic-displacement", "V-B, Fig 5", "the worst-case illustrates a displacement error of "
          "approx +-0.5 m.",
          "the largest lateral offset (across the direction of travel) of a sample's trailer "
          "CoG from the nominal prediction over every window at eps 15 %: reproduced within "
          "a factor 2 (0.25-1 m)",
          "prediction_increasing-curve", _displacement),
    Claim("ic-roll", "V-B, Fig 5", "The roll angle of the trailer, however, reaches hazardous "
          "magnitudes; well above the rollover threshold (approx 4 deg)",
          "peak predicted |roll_s| at eps 15 % at least 5 deg (25 % above 4 deg) and a sample "
          "over 4 deg", "prediction_increasing-curve", _roll),
    Claim("ic-oscillation", "V-B, Fig 5", "and for several unfortunate combinations also "
          "significant oscillations.",
          "at least 2 samples at eps 15 % with a full roll-rate cycle above 0.02 rad/s in a "
          "window of the paper's protocol. The cycles come almost all from the restart: each "
          "model starts from the nominal state, not its own equilibrium, and settles in about "
          "one roll period (1.1 s); the count after the first 1.5 s is reported beside it",
          "prediction_increasing-curve", _osc),
    Claim("ic-minor", "V-B", "Even at modest speeds, the vehicle can enter critical operating "
          "regions for minor perturbations in the parameter values.",
          "a sample over 4 deg at eps 10 % or less (a 10 % error in mass or CoG height is a "
          "minor one)", "prediction_increasing-curve",
          _minor),
    Claim("ot-spread", "V-B, Fig 6", "Despite reaching seemingly high speeds, the position of "
          "the trailer is not as affected by perturbations in this case compared to the IC "
          "scenario.",
          "worst lateral offset at eps 15 % on OT below IC's", "predictions", _ot_spread),
    Claim("fig7", "V-B-1, Fig 7", "Interestingly, all of the oscillations seen in Fig 5 can "
          "be eliminated, and the angle kept within moderate bounds.",
          "the nominal plant with speed adaptation: no predicted envelope (min / max over the "
          "models, the paper's protocol, restart transients included) with a full cycle of "
          "its rate above 0.02 rad/s, and the predicted and the plant's peak roll within "
          "4 deg (the adaptation aims the prediction at 0.9 x 4 deg, so that bound is close "
          "to its design; the plant's is the test)", "adaptation", _fig7),
)
