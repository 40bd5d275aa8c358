"""Figures of the disturbance-model predictions (the paper's Figs 5 and 6) and of propagation
beyond sampling."""

import numpy as np

from ..io import eps_prefix
from ._style import STYLE, plt


# ------------------------------------------------------------------ uncertainty figures
# They take the named arrays of a `jaxtruck predict` npz (`ensemble.Prediction.arrays`): `t0` (W,),
# `t` (T,), `eps` (E,), `nominal_<state>` (W, T), and per eps (key prefix `eps<eps>_`, e.g.
# `eps0.05_`) `<state>` (W, N, T) the samples, `min_<state>` / `max_<state>` (W, T).
_EPS_COLORS = ("C0", "C1", "C3", "C2", "C4")


def plot_prediction(arrays, title: str = "", zoom: bool = True, zoom_half_width: float = 6.0):
    """The paper's Figs 5 / 6: trailer CoG position of every window's prediction (each sampled
    model thin, per eps; the nominal model black; with `zoom`, a close-up around the end of the
    last window, where the IC curve is tightest) and the trailer roll angle over time, the
    min-max envelope of the samples per eps and window, with the nominal prediction."""
    from matplotlib.collections import LineCollection

    t0, t, eps = arrays["t0"], arrays["t"], np.atleast_1d(arrays["eps"])
    nx, ny = arrays["nominal_x_s"], arrays["nominal_y_s"]
    with plt.rc_context(STYLE):
        ncols = 3 if zoom else 2
        fig, ax = plt.subplots(1, ncols, figsize=(4.2 * ncols, 4.2), constrained_layout=True)
        pos_axes = ax[:2] if zoom else ax[:1]
        for a in pos_axes:
            if "path_x" in arrays:
                a.plot(arrays["path_x"], arrays["path_y"], "k--", lw=0.7, label="path")
        for k, e in reversed(list(enumerate(eps))):  # widest envelope drawn first
            p = eps_prefix(e)
            xs, ys = arrays[p + "x_s"], arrays[p + "y_s"]
            segs = np.stack([xs, ys], axis=-1).reshape(-1, xs.shape[-1], 2)
            segs = segs[np.isfinite(segs).all(axis=(1, 2))]
            color = _EPS_COLORS[k % len(_EPS_COLORS)]
            for a in pos_axes:
                a.add_collection(LineCollection(list(segs), colors=color, linewidths=0.3,
                                                alpha=0.25))
                a.plot([], [], color=color, label=f"eps = {100 * e:g} %")
            roll = np.degrees
            lo, hi = roll(arrays[p + "min_roll_s"]), roll(arrays[p + "max_roll_s"])
            for w in range(len(t0)):
                ax[-1].fill_between(t0[w] + t, lo[w], hi[w], color=color, alpha=0.25, lw=0,
                                    label=f"eps = {100 * e:g} %" if w == 0 else None)
        for a in pos_axes:
            for w in range(len(t0)):
                a.plot(nx[w], ny[w], "k", lw=0.7, label="nominal" if w == 0 else None)
        m = 10.0  # the run's extent, not the path's lead-in and tail
        span_x, span_y = np.ptp(nx[np.isfinite(nx)]), np.ptp(ny[np.isfinite(ny)])
        if span_y > 0.15 * span_x:
            for a in pos_axes:
                a.set(xlabel="X [m]", ylabel="Y [m]", aspect="equal")
            ax[0].set(xlim=(np.nanmin(nx) - m, np.nanmax(nx) + m),
                      ylim=(np.nanmin(ny) - m, np.nanmax(ny) + m))
        else:  # a long, straight manoeuvre: stretch Y so that the lanes can be seen
            ax[0].set(xlabel="X [m]", ylabel="Y [m] (stretched)",
                      xlim=(np.nanmin(nx) - m, np.nanmax(nx) + m),
                      ylim=(np.nanmin(ny) - 2, np.nanmax(ny) + 2))
        ax[0].set_title("trailer CoG position, every window")
        ax[0].legend(loc="best")
        if zoom:
            cx, cy = nx[-1, -1], ny[-1, -1]
            ax[1].set(xlim=(cx - zoom_half_width, cx + zoom_half_width),
                      ylim=(cy - zoom_half_width, cy + zoom_half_width),
                      title="zoom: end of the last window")
        for w in range(len(t0)):
            ax[-1].plot(t0[w] + t, np.degrees(arrays["nominal_roll_s"][w]), "k", lw=0.7,
                        label="nominal" if w == 0 else None)
        ax[-1].axhline(4.0, color="k", ls=":", lw=0.8)
        ax[-1].axhline(-4.0, color="k", ls=":", lw=0.8, label="4 deg")
        ax[-1].set(xlabel="time [s]", ylabel="trailer roll angle [deg]",
                   title="trailer roll: min-max of the samples per window")
        ax[-1].legend(loc="best")
        if title:
            fig.suptitle(title)
    return fig


def plot_propagation(arrays, title: str = "", risk_label: str = "peak trailer roll",
                     unit_scale: float = 180 / np.pi, unit: str = "deg"):
    """Monte Carlo against linearised and sigma-point propagation and the worst-case search, one
    panel per eps: the histogram of the Monte Carlo risk, each method's mean +- one standard
    deviation, the worst of the first 100 samples and the worst case found. Takes the `beyond_*`
    arrays of `jaxtruck predict --beyond`: per eps prefix `mc_risk` (N,), `lin_mean`,
    `lin_std`, `ut_mean`, `ut_std`, and, where searched, `worst_risk` (scalars)."""
    eps = np.atleast_1d(arrays["eps"])
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(1, len(eps), figsize=(4.2 * len(eps), 3.6),
                               constrained_layout=True, squeeze=False)
        for a, e in zip(ax[0], eps):
            p = "beyond_" + eps_prefix(e)
            raw = arrays[p + "mc_risk"] * unit_scale
            worst100 = np.nanmax(raw[:100])
            r = raw[np.isfinite(raw)]
            a.hist(r, bins=60, color="0.75", density=True, label=f"Monte Carlo ({len(r)})")
            top = a.get_ylim()[1]
            rows = [("Monte Carlo", np.mean(r), np.std(r), "k"),
                    ("linearised", arrays[p + "lin_mean"] * unit_scale,
                     arrays[p + "lin_std"] * unit_scale, "C0"),
                    ("unscented", arrays[p + "ut_mean"] * unit_scale,
                     arrays[p + "ut_std"] * unit_scale, "C1")]
            for k, (name, m, s, c) in enumerate(rows):
                y = top * (0.92 - 0.08 * k)
                a.errorbar(float(m), y, xerr=float(s), fmt="o", color=c, capsize=3,
                           label=f"{name}: {float(m):.2f} +- {float(s):.2f}")
            a.axvline(worst100, color="C2", ls="--", lw=1,
                      label=f"worst of the first {min(100, len(raw))} samples {worst100:.2f}")
            if p + "worst_risk" in arrays:  # (the worst-case search is optional)
                wr = float(arrays[p + "worst_risk"]) * unit_scale
                a.axvline(wr, color="C3", lw=1.2, label=f"worst case found {wr:.2f}")
            a.set(xlabel=f"{risk_label} [{unit}]", ylabel="density",
                  title=f"eps = {100 * e:g} %")
            a.legend(loc="center right", fontsize=6)
        if title:
            fig.suptitle(title)
    return fig
