"""Figures of one run: time series, the plan view of a closed-loop run, and a fitted run."""

import numpy as np

from ._style import STYLE, plt


def plot_trajectory(cols: dict[str, np.ndarray], title: str = ""):
    """The main time series of one run: speed, steering, yaw rates, roll angles, LTR, path.

    `cols` are the named columns of `simulate.trajectory_columns` (or an npz written by
    `jaxtruck simulate`)."""
    t = cols["t"]
    deg = np.degrees
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(3, 2, figsize=(9, 7.5), constrained_layout=True)
        ax[0, 0].plot(t, cols["vx"] * 3.6)
        ax[0, 0].set(ylabel="hitch speed vx [km/h]")
        ax[0, 1].plot(t, deg(cols["delta_f"]), label="delta_f [deg]")
        ax[0, 1].plot(t, 100 * cols["kappa_left"], label="kappa [%]")
        ax[0, 1].set(ylabel="inputs")
        ax[0, 1].legend()
        ax[1, 0].plot(t, deg(cols["yaw_rate_t"]), label="tractor")
        ax[1, 0].plot(t, deg(cols["yaw_rate_s"]), label="semitrailer")
        ax[1, 0].set(ylabel="yaw rate [deg/s]")
        ax[1, 0].legend()
        ax[1, 1].plot(t, deg(cols["roll_t"]), label="tractor")
        ax[1, 1].plot(t, deg(cols["roll_s"]), label="semitrailer")
        ax[1, 1].set(ylabel="roll angle [deg]")
        ax[1, 1].legend()
        ax[2, 0].plot(t, cols["LTR_t"], label="tractor")
        ax[2, 0].plot(t, cols["LTR_s"], label="semitrailer")
        ax[2, 0].axhline(1.0, color="k", lw=0.8, ls="--")
        ax[2, 0].set(xlabel="time [s]", ylabel="load-transfer ratio [-]", ylim=(-0.1, 1.1))
        mark_regime_exits([ax[2, 0], *ax[:2].ravel()], cols)
        ax[2, 0].legend()
        ax[2, 1].plot(cols["x_t"], cols["y_t"], label="tractor CoG")
        ax[2, 1].plot(cols["x_s"], cols["y_s"], label="semitrailer CoG")
        ax[2, 1].set(xlabel="X [m]", ylabel="Y [m]", aspect="equal")
        ax[2, 1].legend()
        for a in ax[:2].ravel():
            a.set_xlabel("time [s]")
        if title:
            fig.suptitle(title)
    return fig


def _spans(t, flag):
    """(start, end) [s] of each run of True in `flag`."""
    f = np.concatenate([[False], np.asarray(flag, bool), [False]])
    edges = np.flatnonzero(np.diff(f.astype(int)))
    return [(t[a], t[min(b, len(t) - 1)]) for a, b in zip(edges[::2], edges[1::2])]


def mark_regime_exits(axes, cols: dict[str, np.ndarray]) -> None:
    """Shade, on every time axis of `axes`, where the run left the model's regime: a wheel
    lifted off (any `lift_off_*` column; red) or a wheel's speed fell below the tyre's floor
    (`low_speed`; grey)."""
    t = cols["t"]
    lift = [v for k, v in cols.items() if k.startswith("lift_off_")]
    kinds = []
    if lift:
        kinds.append((np.any(np.stack(lift) > 0.5, axis=0), "C3", "wheel lift-off"))
    if "low_speed" in cols:
        kinds.append((np.asarray(cols["low_speed"]) > 0.5, "0.5", "low speed"))
    for i, a in enumerate(axes):
        for flag, color, label in kinds:
            for k, (t0, t1) in enumerate(_spans(t, flag)):
                a.axvspan(t0, t1, color=color, alpha=0.12, lw=0,
                          label=label if i == 0 and k == 0 else None)


def _outline(hx, hy, yaw, x_front, x_rear, width):
    bx = np.array([x_front, x_front, x_rear, x_rear, x_front])
    by = np.array([width, -width, -width, width, width]) / 2
    c, s = np.cos(yaw), np.sin(yaw)
    return hx + c * bx - s * by, hy + s * bx + c * by


def plot_closed_loop(cols: dict[str, np.ndarray], path_xy: tuple[np.ndarray, np.ndarray],
                     path_heading: np.ndarray, lane_width: float, outline: dict, title: str = "",
                     every: float = 2.0):
    """A closed-loop run: plan view (path, lane edges, tractor and trailer outlines every
    `every` seconds) and time series of speed, steering, drive slip, roll angles and lateral
    deviation. `outline` maps "tractor"/"trailer" to (x_G, x_front, x_rear, width) [m]."""
    t = cols["t"]
    deg = np.degrees
    px, py = path_xy
    nx, ny = -np.sin(path_heading), np.cos(path_heading)
    with plt.rc_context(STYLE):
        fig = plt.figure(figsize=(10, 9), constrained_layout=True)
        gs = fig.add_gridspec(4, 2, height_ratios=[1.6, 1, 1, 1])
        ax = fig.add_subplot(gs[0, :])
        ax.plot(px, py, "k--", lw=0.8, label="path")
        for sgn in (1, -1):
            ax.plot(px + sgn * nx * lane_width / 2, py + sgn * ny * lane_width / 2, color="0.5",
                    lw=0.8, label="lane edges" if sgn > 0 else None)
        stride = max(int(round(every / (t[1] - t[0]))), 1)
        for k in range(0, len(t), stride):
            yt, ys = cols["yaw_t"][k], cols["yaw_s"][k]
            xg_t = outline["tractor"][0]
            hx = cols["x_t"][k] - xg_t * np.cos(yt)
            hy = cols["y_t"][k] - xg_t * np.sin(yt)
            for name, yaw, color in (("tractor", yt, "C0"), ("trailer", ys, "C1")):
                _, xf, xr, w = outline[name]
                ax.plot(*_outline(hx, hy, yaw, xf, xr, w), color=color, lw=0.9)
        ax.plot(cols["x_t"], cols["y_t"], "C0", lw=0.6, label="tractor CoG")
        ax.plot(cols["x_s"], cols["y_s"], "C1", lw=0.6, label="semitrailer CoG")
        span_x, span_y = np.ptp(px), np.ptp(py) + lane_width
        if span_y / span_x > 0.15:
            ax.set(xlabel="X [m]", ylabel="Y [m]", aspect="equal")
        else:  # a long straight manoeuvre: stretch Y so that the lanes can be seen
            ax.set(xlabel="X [m]", ylabel="Y [m] (stretched)")
        ax.legend(loc="best")
        panels = [
            ("speed vx [km/h]", [(cols["vx"] * 3.6, "hitch")]),
            ("steering delta_f [deg]", [(deg(cols["delta_f"]), "")]),
            ("drive slip kappa [%]", [(100 * cols["kappa_left"], "")]),
            ("roll angle [deg]", [(deg(cols["roll_t"]), "tractor"),
                                  (deg(cols["roll_s"]), "semitrailer")]),
            ("lateral deviation [m]", [(cols["lateral_t"], "tractor CoG"),
                                       (cols["lateral_s"], "semitrailer CoG")]),
            ("lane margin [m]", [(cols["lane_margin_t"], "tractor"),
                                 (cols["lane_margin_s"], "semitrailer")]),
        ]
        axes = []
        for i, (label, series) in enumerate(panels):
            a = fig.add_subplot(gs[1 + i // 2, i % 2])
            axes.append(a)
            for y, name in series:
                a.plot(t, y, label=name or None)
            a.set(xlabel="time [s]", ylabel=label)
            if label.startswith("lane"):
                a.axhline(0.0, color="k", lw=0.8, ls="--")
        mark_regime_exits(axes[3:4] + axes[:3] + axes[4:], cols)
        for a, (_, series) in zip(axes, panels):
            if any(name for _, name in series) or a is axes[3]:
                a.legend()
        if title:
            fig.suptitle(title)
    return fig


def plot_fit(t, measured, start, fitted, names, title: str = ""):
    """One run: each measured signal (dots; NaN where missing) against the prediction of the
    start parameters (dashed) and of the fitted ones (line). `measured`, `start`, `fitted`
    `(T, m)` in SI units, `names` the m signal names."""
    m = len(names)
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(m, 1, figsize=(7.0, 1.6 * m + 0.6), sharex=True,
                               constrained_layout=True, squeeze=False)
        for j, (a, name) in enumerate(zip(ax[:, 0], names)):
            a.plot(t, measured[:, j], ".", ms=1.5, color="0.5", label="measured")
            a.plot(t, start[:, j], "C1--", lw=0.8, label="start")
            a.plot(t, fitted[:, j], "C0", lw=1.0, label="fitted")
            a.set_ylabel(name)
        ax[0, 0].legend(loc="best", ncol=3)
        ax[-1, 0].set_xlabel("time [s]")
        if title:
            fig.suptitle(title)
    return fig
