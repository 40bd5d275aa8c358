"""Figures of the warning and speed adaptation (the paper's Fig 7) and its evaluation on
unknown plants."""

import numpy as np

from ..model import ROLL_LIMIT_DEG
from ._style import STYLE, plt


# ------------------------------------------------------------------ warning and adaptation
# They take the named arrays of a `jaxtruck warn` npz (`adaptation.Evaluation.arrays`).
_LEVEL_COLORS = ("none", "0.85", "C1", "C3")  # NONE, CAUTION, WARNING, CRITICAL


def plot_adaptation_roll(arrays, roll_limit: float = np.radians(ROLL_LIMIT_DEG),
                         title: str = ""):
    """The paper's Fig 7 against its Fig 5, for the nominal plant: the trailer roll predicted
    at each decision (min-max of the models over the horizon, the nominal model's prediction)
    and the plant's own roll, without (top) and with (middle) speed adaptation; the decisions'
    warning levels shaded; and the speeds (bottom). `roll_limit` [rad]."""
    lim = np.degrees(roll_limit)
    td, tp = arrays["t_decision"], arrays["t_prediction"]
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(3, 1, figsize=(7.5, 8.0), sharex=True, constrained_layout=True,
                               gridspec_kw={"height_ratios": [3, 3, 2]})
        for a, flag, label in ((ax[0], "without", "without adaptation"),
                               (ax[1], "with", "with speed adaptation")):
            p = f"nominal_{flag}_"
            lvl = arrays[p + "level"]
            t_end = float(arrays.get(p + "t_end", np.inf))
            for k, tk in enumerate(td):
                if tk >= t_end:
                    break
                if lvl[k] > 0:
                    a.axvspan(tk, tk + (td[1] - td[0] if len(td) > 1 else 1.0),
                              color=_LEVEL_COLORS[int(lvl[k])], alpha=0.25, lw=0)
                a.fill_between(tk + tp, np.degrees(arrays[p + "roll_s_lower"][k]),
                               np.degrees(arrays[p + "roll_s_upper"][k]), color="C0",
                               alpha=0.15, lw=0, label="models: min-max" if k == 0 else None)
                a.plot(tk + tp, np.degrees(arrays[p + "roll_s_nominal"][k]), color="C0",
                       lw=0.5, label="nominal model" if k == 0 else None)
            t = arrays[p + "t"]
            a.plot(t[t <= t_end], np.degrees(arrays[p + "roll_s"][t <= t_end]), "k", lw=1.2,
                   label="plant")
            a.axhline(lim, color="k", ls=":", lw=0.8)
            a.axhline(-lim, color="k", ls=":", lw=0.8, label=f"{lim:g} deg")
            for i, name in ((2, "WARNING"), (3, "CRITICAL"), (1, "CAUTION")):
                a.fill_between([], [], [], color=_LEVEL_COLORS[i], alpha=0.25, label=name)
            a.set(ylabel="trailer roll [deg]", title=label)
            a.legend(loc="lower left", ncol=3, fontsize=6)
        for flag, c in (("without", "0.5"), ("with", "k")):
            p = f"nominal_{flag}_"
            t = arrays[p + "t"]
            on = t <= float(arrays.get(p + "t_end", np.inf))
            ax[2].plot(t[on], 3.6 * arrays[p + "vx"][on], color=c, lw=1.2,
                       label=f"speed, {flag} adaptation")
            if flag == "with":
                ax[2].plot(t[on], 3.6 * arrays[p + "target"][on], "C3--", lw=0.8,
                           label="target speed, with adaptation")
        ax[2].set(xlabel="time [s]", ylabel="speed [km/h]")
        ax[2].legend(loc="lower left")
        if title:
            fig.suptitle(title)
    return fig


def plot_adaptation_summary(arrays, roll_limit: float = np.radians(ROLL_LIMIT_DEG),
                            title: str = ""):
    """The comparison over the true plants: each plant's peak trailer roll and peak LTR ratio
    without against with adaptation, the fractions exceeding the limits or leaving the lane,
    the time lost, and every plant's speed with adaptation. `roll_limit` [rad]."""
    lim = np.degrees(roll_limit)
    ok = ~(arrays["without_failed"] | arrays["with_failed"])
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(2, 2, figsize=(9.0, 7.0), constrained_layout=True)
        a = ax[0, 0]
        b, w = np.degrees(arrays["without_peak_roll_s"][ok]), np.degrees(
            arrays["with_peak_roll_s"][ok])
        a.scatter(b, w, s=12, color="C0")
        hi = max(np.max(b), lim) * 1.1
        a.plot([0, hi], [0, hi], "k-", lw=0.6)
        a.axvline(lim, color="k", ls=":", lw=0.8)
        a.axhline(lim, color="k", ls=":", lw=0.8)
        a.set(xlim=(0, hi), ylim=(0, hi), xlabel="without adaptation [deg]",
              ylabel="with adaptation [deg]", title="peak trailer roll per plant")
        a = ax[0, 1]
        b, w = arrays["without_peak"][ok, 2], arrays["with_peak"][ok, 2]
        a.scatter(b, w, s=12, color="C1")
        hi = max(np.max(b), 1.0) * 1.1
        a.plot([0, hi], [0, hi], "k-", lw=0.6)
        a.axvline(1.0, color="k", ls=":", lw=0.8)
        a.axhline(1.0, color="k", ls=":", lw=0.8)
        a.set(xlim=(0, hi), ylim=(0, hi), xlabel="without adaptation [-]",
              ylabel="with adaptation [-]", title="peak |LTR| / LTR limit per plant")
        a = ax[1, 0]
        active = set(np.atleast_1d(arrays.get("active_indicators", ["lane"])).tolist())
        labels = ["roll > limit", "LTR > limit",
                  "lane departure" + ("" if "lane" in active else "\n(not acted on)")]

        def fractions(prefix):
            peak = arrays[prefix + "peak"][ok]
            return 100 * np.array([np.mean((peak[:, 0] > 1) | (peak[:, 1] > 1)),
                                   np.mean(peak[:, 2] > 1),
                                   np.mean(arrays[prefix + "lane_events"][ok] > 0)])

        x = np.arange(len(labels))
        a.bar(x - 0.2, fractions("without_"), 0.4, color="0.6", label="without")
        a.bar(x + 0.2, fractions("with_"), 0.4, color="C0", label="with")
        a.set_xticks(x, labels)
        osc = (np.mean(arrays["without_oscillations"][ok]),
               np.mean(arrays["with_oscillations"][ok]))
        a.set(ylabel="plants [%]", ylim=(0, 105),
              title=f"limits exceeded (roll-rate sign changes, mean: {osc[0]:.1f} -> "
                    f"{osc[1]:.1f})")
        a.legend(loc="upper right")
        a = ax[1, 1]
        t_all = arrays["with_t"]
        for i in np.flatnonzero(ok):  # each up to the end of its route
            on = t_all <= np.nan_to_num(arrays["with_t_complete"][i], nan=np.inf)
            a.plot(t_all[on], 3.6 * arrays["with_vx"][i][on], color="C0", lw=0.4, alpha=0.5)
        t_done = arrays["with_t_complete"][ok]
        lost = 100 * (t_done - arrays["without_t_complete"][ok]) / arrays["without_t"][-1]
        a.plot(arrays["without_t"], 3.6 * np.nanmean(arrays["without_vx"][ok], axis=0), "k--",
               lw=0.8, label="mean, without")
        a.set(xlabel="time [s]", ylabel="speed with adaptation [km/h]",
              title=f"speed; time lost {np.mean(lost):.1f} % mean, {np.max(lost):.1f} % max")
        a.legend(loc="lower left")
        if title:
            fig.suptitle(title)
    return fig
