"""Figures, as functions that take results and return a matplotlib Figure (the only module, with
the CLI, that imports matplotlib)."""

import matplotlib


matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


STYLE = {"figure.dpi": 110, "axes.grid": True, "grid.alpha": 0.3, "font.size": 9,
         "axes.titlesize": 9, "legend.fontsize": 8}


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
        for i, (label, series) in enumerate(panels):
            a = fig.add_subplot(gs[1 + i // 2, i % 2])
            for y, name in series:
                a.plot(t, y, label=name or None)
            a.set(xlabel="time [s]", ylabel=label)
            if label.startswith("lane"):
                a.axhline(0.0, color="k", lw=0.8, ls="--")
            if any(name for _, name in series):
                a.legend()
        if title:
            fig.suptitle(title)
    return fig


# ------------------------------------------------------------------ sensitivity figures
# Sensitivity figures take the named arrays of `Sensitivities.arrays()` (or a `jaxtruck
# sensitivity` npz): `t`, `wrt`, and `n_<signal>` `(P, T)`, the normalised sensitivities.
_ANGLES = ("roll_t", "roll_s", "yaw_t", "yaw_s")
_LABEL = {"x_t": "x_t (tractor)", "y_t": "y_t (tractor)", "x_s": "x_s (semitrailer)",
          "y_s": "y_s (semitrailer)", "roll_t": "roll, tractor", "roll_s": "roll, semitrailer",
          "yaw_t": "yaw, tractor", "yaw_s": "yaw, semitrailer",
          "lateral_t": "lateral deviation, tractor", "lateral_s": "lateral deviation, semitrailer",
          "LTR_t": "LTR, tractor", "LTR_s": "LTR, semitrailer"}
_SYMBOL = {"trailer.m": "m_s", "trailer.h": "h_s", "trailer.Ixx": "I_xx,s",
           "trailer.Izz": "I_zz,s", "axles.trailer.C_alpha": "C_alpha,s",
           "axles.trailer.sigma": "sigma_s"}


def _sens(arrays, signal, parameter, prefix=""):
    wrt = [str(w) for w in arrays[f"{prefix}wrt"]]
    if parameter not in wrt:
        raise ValueError(f"no sensitivity to {parameter!r} in these arrays (wrt: {wrt})")
    return np.asarray(arrays[f"{prefix}n_{signal}"])[wrt.index(parameter)]


def plot_sensitivity_planar(arrays, parameter: str = "axles.trailer.C_alpha", title: str = ""):
    """The paper's Fig 2: the planar states' normalised sensitivities p dx/dp [m] (the change
    for a 100 % perturbation, to first order) to one parameter."""
    t = np.asarray(arrays["t"])
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(5.5, 3.4), constrained_layout=True)
        for sig in ("x_t", "y_t", "x_s", "y_s"):
            ax.plot(t, _sens(arrays, sig, parameter), label=_LABEL[sig],
                    ls="-" if sig.endswith("_t") else "--")
        ax.set(xlabel="time [s]", ylabel=f"p dx/dp [m], p = {_SYMBOL.get(parameter, parameter)}",
               title=title or f"planar sensitivities to {parameter}")
        ax.legend()
    return fig


def plot_sensitivity_angles(arrays, parameters=("trailer.Ixx", "trailer.Izz"), title: str = ""):
    """The paper's Figs 3 and 4: roll and yaw angle sensitivities p d angle / dp [deg], one
    panel per parameter."""
    t = np.asarray(arrays["t"])
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(1, len(parameters), figsize=(4.2 * len(parameters), 3.4),
                                 constrained_layout=True, squeeze=False)
        for ax, par in zip(axes[0], parameters):
            for sig in _ANGLES:
                ax.plot(t, np.degrees(_sens(arrays, sig, par)), label=_LABEL[sig],
                        ls="-" if sig.startswith("roll") else "--")
            ax.set(xlabel="time [s]", ylabel="p d angle / dp [deg]",
                   title=f"p = {_SYMBOL.get(par, par)} ({par})")
            ax.legend()
        if title:
            fig.suptitle(title)
    return fig


def plot_open_closed(arrays, parameters, signals=("lateral_t", "lateral_s", "roll_s", "LTR_s"),
                     title: str = ""):
    """Open- against closed-loop sensitivities side by side: one panel per signal, one colour
    per parameter; dashed open loop (`open_` arrays: the nominal inputs replayed), solid closed
    loop (the controllers react). Angles in degrees."""
    t = np.asarray(arrays["t"])
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(2, (len(signals) + 1) // 2, figsize=(10, 6.4),
                                 constrained_layout=True, squeeze=False)
        for ax, sig in zip(axes.ravel(), signals):
            f = np.degrees if sig.startswith(("roll", "yaw")) else (lambda v: v)
            unit = "deg" if sig.startswith(("roll", "yaw")) else ("-" if "LTR" in sig else "m")
            for k, par in enumerate(parameters):
                ax.plot(t, f(_sens(arrays, sig, par)), color=f"C{k}",
                        label=_SYMBOL.get(par, par))
                ax.plot(t, f(_sens(arrays, sig, par, "open_")), color=f"C{k}", ls="--", lw=0.9)
            ax.set(xlabel="time [s]", ylabel=f"p d/dp [{unit}]", title=_LABEL.get(sig, sig))
        axes.ravel()[0].legend(title="solid closed, dashed open loop")
        if title:
            fig.suptitle(title)
    return fig


def plot_importance(wrt, signals, relative, title: str = "", floor: float = 1e-4):
    """The importance ranking as a heat map: rows the parameters (most important first, as
    given), columns the signals, colour log10 of the peak |p d signal / dp| relative to the
    largest of that signal (0 = the most important; below `floor`, including exactly zero,
    drawn at the floor)."""
    rel = np.log10(np.maximum(np.asarray(relative), floor))
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(1.0 + 0.6 * len(signals), 1.0 + 0.19 * len(wrt)),
                               constrained_layout=True)
        im = ax.imshow(rel, aspect="auto", cmap="viridis", vmin=np.log10(floor), vmax=0)
        ax.set_xticks(range(len(signals)), signals, rotation=45, ha="right")
        ax.set_yticks(range(len(wrt)), wrt, fontsize=6)
        ax.grid(False)
        fig.colorbar(im, ax=ax, label="log10 relative peak |p d signal / dp|")
        ax.set_title(title or "parameter importance")
    return fig


def plot_sweep(speeds_kmh, steer_deg, ratio, lift_off, title: str = ""):
    """The ratio peak|p dx_t/dp| / peak|p dy_t/dp| over speed and final steering angle, with
    the ratio = 1 contour; grid points where a wheel of the nominal run lifts off hatched."""
    r = np.log2(np.asarray(ratio))
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(5.5, 4), constrained_layout=True)
        lim = np.nanmax(np.abs(r))
        im = ax.pcolormesh(steer_deg, speeds_kmh, r, cmap="RdBu_r", vmin=-lim, vmax=lim,
                           shading="nearest")
        if np.nanmin(r) < 0 < np.nanmax(r):
            ax.contour(steer_deg, speeds_kmh, r, levels=[0.0], colors="k")
        lo = np.asarray(lift_off, bool)
        ax.scatter(*np.meshgrid(steer_deg, speeds_kmh), s=np.where(lo, 18, 0), marker="x",
                   color="k", label="wheel lift-off in the nominal run")
        fig.colorbar(im, ax=ax, label="log2 (x_t / y_t sensitivity)")
        ax.set(xlabel="final steering angle delta_f [deg]", ylabel="speed [km/h]",
               title=title or "x_t against y_t sensitivity to C_alpha,s")
        ax.legend(loc="lower left")
        ax.grid(False)
    return fig


# ------------------------------------------------------------------ uncertainty figures
# They take the named arrays of a `jaxtruck predict` npz (`ensemble.Prediction.arrays`): `t0` (W,),
# `t` (T,), `eps` (E,), `nominal_<state>` (W, T), and per eps (key prefix `eps<eps>_`, e.g.
# `eps0.05_`) `<state>` (W, N, T) the samples, `min_<state>` / `max_<state>` (W, T).
_EPS_COLORS = ("C0", "C1", "C3", "C2", "C4")


def eps_prefix(eps) -> str:
    """The npz key prefix of one eps in `jaxtruck predict`'s layout: `eps0.05_`, `eps0.1_`."""
    return f"eps{float(eps):g}_"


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
                a.add_collection(LineCollection(segs, colors=color, linewidths=0.3, alpha=0.25))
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


# ------------------------------------------------------------------ warning and adaptation
# They take the named arrays of a `jaxtruck warn` npz (`adaptation.Evaluation.arrays`).
_LEVEL_COLORS = ("none", "0.85", "C1", "C3")  # NONE, CAUTION, WARNING, CRITICAL


def plot_adaptation_roll(arrays, roll_limit: float = np.radians(4.0), title: str = ""):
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


def plot_adaptation_summary(arrays, roll_limit: float = np.radians(4.0), title: str = ""):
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


# ------------------------------------------------------------------ parameter estimation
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
