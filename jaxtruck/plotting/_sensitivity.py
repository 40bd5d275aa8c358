"""Figures of sensitivity studies: the paper's Figs 2-4, open against closed loop, the
importance ranking and the speed / steering sweep."""

import numpy as np

from ._style import STYLE, plt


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
