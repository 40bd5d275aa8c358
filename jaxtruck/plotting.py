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
