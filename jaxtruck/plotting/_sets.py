"""The figures of each command and of each stage of `jaxtruck paper`, by file name (without
suffix), drawn from the named arrays of the npz layouts (`jaxtruck.io`)."""

import math

import numpy as np

from ..model import ROLL_LIMIT_DEG, TruckParams
from ._adaptation import plot_adaptation_roll, plot_adaptation_summary
from ._planning import plan_figures
from ._runs import plot_closed_loop, plot_fit, plot_trajectory
from ._sensitivity import (
    plot_importance,
    plot_open_closed,
    plot_sensitivity_angles,
    plot_sensitivity_planar,
    plot_sweep,
)
from ._style import plt
from ._uncertainty import plot_prediction, plot_propagation


_TAGS = {"increasing-curve": "fig5_ic", "overtake": "fig6_ot"}


def run_figure(arrays: dict, params: TruckParams, lane_width: float | None = None,
               title: str = ""):
    """One run (the `simulate` layout): the plan view and time series of a closed-loop run
    (with `lane_width` [m]), else the main time series."""
    if lane_width is None:
        return plot_trajectory(arrays, title=title)
    outline = {u: tuple(float(getattr(getattr(params, u), f))
                        for f in ("x_G", "x_front", "x_rear", "width"))
               for u in ("tractor", "trailer")}
    return plot_closed_loop(arrays, (arrays["path_x"], arrays["path_y"]),
                            arrays["path_heading"], lane_width, outline, title=title)


def sensitivity_figures(arrays: dict, scenario: str = "ramp-steer",
                        closed_loop: bool = False) -> dict:
    """The figures of a `sensitivity` npz: Figs 2-4 where it has their parameters (else the
    angles of its first two), open against closed loop, the ranking, the sweep."""
    wrt = [str(w) for w in arrays["wrt"]]
    figs, has = {}, set(wrt)
    if "axles.trailer.C_alpha" in has:
        figs["fig2_planar_C_alpha"] = plot_sensitivity_planar(arrays)
    if {"trailer.Ixx", "trailer.Izz"} <= has:
        figs["fig3_angles_inertia"] = plot_sensitivity_angles(arrays)
    if {"trailer.m", "trailer.h"} <= has:
        figs["fig4_angles_mass_height"] = plot_sensitivity_angles(arrays,
                                                                  ("trailer.m", "trailer.h"))
    if not figs:  # none of the paper's parameters: angles for the first (up to) two
        figs["angles"] = plot_sensitivity_angles(arrays, wrt[:2])
    if closed_loop:
        figs["open_closed"] = plot_open_closed(arrays, wrt, title=scenario)
    if "rank_wrt" in arrays:
        figs[f"importance_{scenario}"] = _importance(arrays, None, f"importance on {scenario}")
    if "sweep_ratio_x_t_y_t" in arrays:
        figs["sweep_x_t_over_y_t"] = _sweep(arrays)
    return figs


def _importance(arrays, top, title):
    wrt, sig = [str(v) for v in arrays["rank_wrt"]], [str(v) for v in arrays["rank_signals"]]
    peak = np.asarray(arrays["rank_peak"])
    rel = peak / np.where(peak.max(axis=0) > 0, peak.max(axis=0), 1.0)
    order = np.argsort(-rel.max(axis=1), kind="stable")[:top]
    return plot_importance([wrt[i] for i in order], sig, rel[order], title=title)


def _sweep(arrays):
    return plot_sweep(arrays["sweep_speeds_kmh"], arrays["sweep_steer_deg"],
                      arrays["sweep_ratio_x_t_y_t"], arrays["sweep_lift_off"])


def prediction_figures(arrays: dict, scenario: str, title: str | None = None) -> dict:
    """The figures of a `predict` npz: the paper's Fig 5 or 6 (when it has x_s, y_s and
    roll_s), and with `beyond_*` the propagation against sampling."""
    figs, tag = {}, _TAGS.get(scenario, scenario)
    first = f"eps{float(np.atleast_1d(arrays['eps'])[0]):g}_"
    if all(first + s in arrays for s in ("x_s", "y_s", "min_roll_s")):
        figs[f"{tag}_predictions"] = plot_prediction(
            arrays, title=title or f"{scenario}: disturbance-model predictions",
            zoom=scenario == "increasing-curve")
    if "beyond_window" in arrays:
        eps = [e for e in np.atleast_1d(arrays["eps"])
               if f"beyond_eps{float(e):g}_mc_risk" in arrays]
        figs[f"{scenario}_propagation"] = plot_propagation(
            {**arrays, "eps": np.array(eps)},
            title=f"{scenario}, window at {float(arrays['beyond_t0']):g} s:\nsampling, "
                  f"propagation, worst case")
    return figs


def warn_figures(arrays: dict, scenario: str, *, eps: float, plants: int,
                 roll_limit_deg: float = ROLL_LIMIT_DEG, names: tuple[str, str] | None = None,
                 title: str | None = None) -> dict:
    """The figures of a `warn` npz: the nominal plant's trailer roll without and with the
    speed adaptation (the paper's Fig 7 on IC) and the summary over the unknown plants;
    `names` their file names (default `<fig7_ic|ot|scenario>_speed_adaptation`,
    `<scenario>_adaptation_summary`)."""
    tag = {"increasing-curve": "fig7_ic", "overtake": "ot"}.get(scenario, scenario)
    roll, summary = names or (f"{tag}_speed_adaptation", f"{scenario}_adaptation_summary")
    lim = math.radians(roll_limit_deg)
    return {roll: plot_adaptation_roll(
                arrays, roll_limit=lim, title=title or f"{scenario}: trailer roll, nominal "
                                                       f"plant"),
            summary: plot_adaptation_summary(
                arrays, roll_limit=lim, title=f"{scenario}, eps {100 * eps:g} %: {plants} "
                                              f"unknown plants")}


def fit_figures(runs: list, held_out=(), title_prefix: str = "") -> dict:
    """One figure per run, `fit_<name>`: `runs` of (name, t, measured, start, fitted, signal
    names)."""
    return {f"fit_{name}": plot_fit(t, y, y0, y1, signals, title=f"{title_prefix}{name} ("
                                    f"{'held out' if name in held_out else 'training'})")
            for name, t, y, y0, y1, signals in runs}


def paper_figures(study: str, arrays: dict, measured: dict) -> dict:
    """The figures of one stage of `jaxtruck paper`, by file name (without suffix)."""
    if study == "sensitivity":
        figs = {"fig2_planar_C_alpha": plot_sensitivity_planar(
                    arrays, title="Fig 2: planar sensitivities to C_alpha,s (ramp steer, "
                                  "50 km/h)"),
                "fig3_angles_inertia": plot_sensitivity_angles(
                    arrays, title="Fig 3: roll and yaw sensitivities to I_xx,s and I_zz,s"),
                "fig4_angles_mass_height": plot_sensitivity_angles(
                    arrays, ("trailer.m", "trailer.h"),
                    title="Fig 4: roll and yaw sensitivities to m_s and h_s"),
                "sweep_x_t_over_y_t": _sweep(arrays)}
        if "rank_wrt" in arrays:
            figs["importance_ramp_steer"] = _importance(arrays, 25, "importance on ramp-steer")
        if "cl_t" in arrays:
            sub = {"t": arrays["cl_t"], **{k[3:]: v for k, v in arrays.items()
                                           if k.startswith("cl_")}}
            figs["ic_open_closed_sensitivities"] = plot_open_closed(
                sub, [str(w) for w in arrays["cl_wrt"]],
                title="increasing-curve: open (dashed) against closed loop (solid)")
        return figs
    if study.startswith("prediction_"):
        scenario = study.split("_", 1)[1]
        fig = "Fig 5" if scenario == "increasing-curve" else "Fig 6"
        return prediction_figures(arrays, scenario, title=f"{fig}: {scenario}, "
                                                          f"disturbance-model predictions")
    if study == "adaptation":
        return warn_figures(arrays, "increasing-curve", eps=measured["eps"],
                            plants=measured["plants"],
                            names=("fig7_ic_speed_adaptation", "ic_adaptation_summary"),
                            title="Fig 7: increasing-curve, trailer roll with the disturbance "
                                  "models' speed adaptation")
    if study == "estimation":
        runs = measured["train"] + measured["held_out"]
        return fit_figures([(r, arrays[f"{r}_t"], arrays[f"{r}_measured"], arrays[f"{r}_start"],
                             arrays[f"{r}_fitted"], [str(v) for v in arrays[f"{r}_signals"]])
                            for r in runs], held_out=measured["held_out"],
                           title_prefix="estimation: ")
    if study == "limits":
        return {"ic_limits_by_friction": _limits(arrays, measured)}
    if study == "planning":
        return plan_figures(arrays, "increasing-curve", eps=measured["eps"],
                            plants=measured["plants"])
    raise ValueError(f"paper_figures: unknown study {study!r}")


def _limits(arrays, measured):
    """When the trailer lifts a wheel and the tractor leaves its lane, over the speed grid,
    for the linear tyre and the Magic Formula tyre at each road friction."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharex=True, constrained_layout=True)
    v = arrays["speeds_kmh"]
    cases = [("linear_all", "linear (any mu)", "k")] + [
        (f"magic_formula_{mu:g}", f"Magic Formula, mu {mu:g}", c)
        for mu, c in zip(measured["mu"], ("C0", "C1", "C3"))]
    for ax, key, what in zip(axes, ("lift_off_t", "lane_departure_t"),
                             ("trailer wheel lift-off", "tractor leaves its lane")):
        for case, label, color in cases:
            t = np.where(np.isfinite(arrays[f"{case}_{key}"]), arrays[f"{case}_{key}"], np.nan)
            ax.plot(v, t, "o-", color=color, label=label, ms=3)
        ax.set(xlabel="speed [km/h]", ylabel="first time [s]", title=what)
    axes[0].legend(fontsize=8)
    fig.suptitle("increasing-curve: limits by road friction (no point: not before the "
                 "route's end)")
    return fig
