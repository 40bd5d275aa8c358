"""The plan view of a truck on its road, one instant (`plan_view`, `plan_view_rgb`) or as an
animation of a run (`animate`, GIF or MP4 through matplotlib), as `jaxtruck.env` renders."""

import os
import tempfile
from pathlib import Path

import numpy as np

from .._errors import InputError
from ._runs import _outline
from ._style import STYLE, plt


_YAW_T, _YAW_S, _X_T, _Y_T = 14, 17, 2, 3  # indices in every flat state


def _road(ax, scenario):
    path = scenario.path
    if path is None:
        raise InputError(f"plan view needs a scenario with a path; {scenario.name!r} has none")
    px, py, heading = (np.asarray(a) for a in (path.x, path.y, path.heading))
    nx, ny = -np.sin(heading), np.cos(heading)
    ax.plot(px, py, "k--", lw=0.8)
    for sgn in (1, -1):
        ax.plot(px + sgn * nx * path.lane_width / 2, py + sgn * ny * path.lane_width / 2,
                color="0.5", lw=0.8)


def _truck(ax, x, truck):
    """The two outlines at the flat state `x`; returns the artists."""
    yt, ys = float(x[_YAW_T]), float(x[_YAW_S])
    xg = float(truck.tractor.x_G)
    hx, hy = float(x[_X_T]) - xg * np.cos(yt), float(x[_Y_T]) - xg * np.sin(yt)
    lines = []
    for unit, yaw, color in ((truck.tractor, yt, "C0"), (truck.trailer, ys, "C1")):
        ox, oy = _outline(hx, hy, yaw, float(unit.x_front), float(unit.x_rear),
                          float(unit.width))
        lines += ax.plot(ox, oy, color=color, lw=1.2)
    return lines, (hx, hy)


def plan_view(scenario, x, truck, *, t: float | None = None, window: float = 40.0, ax=None):
    """The plan view at the flat state `x` `(n,)` of the parameter set `truck` on the road of
    `scenario` (path, lane edges, tractor and trailer outlines), centred on the hitch in a
    `window` [m] square. Returns the Figure."""
    with plt.rc_context(STYLE):
        if ax is None:
            fig, ax = plt.subplots(figsize=(4, 4), dpi=80, constrained_layout=True)
        else:
            fig = ax.figure
        _road(ax, scenario)
        _, (hx, hy) = _truck(ax, np.asarray(x), truck)
        ax.set(xlim=(hx - window / 2, hx + window / 2), ylim=(hy - window / 2, hy + window / 2),
               aspect="equal", xlabel="X [m]", ylabel="Y [m]")
        if t is not None:
            ax.set_title(f"t = {t:.1f} s, {3.6 * float(np.asarray(x)[0]):.0f} km/h")
    return fig


def plan_view_rgb(scenario, x, truck, *, t: float | None = None,
                  window: float = 40.0) -> np.ndarray:
    """`plan_view` as an `(H, W, 3)` uint8 RGB array (what `render` returns)."""
    fig = plan_view(scenario, x, truck, t=t, window=window)
    fig.canvas.draw()
    rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()  # type: ignore[attr-defined]
    plt.close(fig)
    return rgb


def animate(scenario, xs, truck, path: str | os.PathLike, *, dt: float, every: int = 1,
            window: float = 40.0) -> Path:
    """Write the run `xs` `(T, n)` (flat states `dt` [s] apart) of the parameter set `truck`
    on the road of `scenario` as an animation of its plan view, every `every`-th state: a GIF
    (`.gif`, through Pillow) or an MP4 (`.mp4`, through ffmpeg). The file is written whole
    or not at all. Returns its path."""
    from matplotlib import animation

    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise InputError(f"animate: the file must end in .gif or .mp4, got {out.name!r}")
    if not dt > 0 or not every >= 1:
        raise InputError(f"animate: dt = {dt} [s] must be > 0 and every = {every} >= 1")
    xs = np.asarray(xs)[::every]
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(4, 4), dpi=80, constrained_layout=True)
        _road(ax, scenario)
        ax.set(aspect="equal", xlabel="X [m]", ylabel="Y [m]")
        drawn: list = []

        def frame(k):
            for a in drawn:
                a.remove()
            drawn[:], (hx, hy) = _truck(ax, xs[k], truck)
            ax.set(xlim=(hx - window / 2, hx + window / 2),
                   ylim=(hy - window / 2, hy + window / 2),
                   title=f"t = {k * every * dt:.1f} s, {3.6 * xs[k][0]:.0f} km/h")
            return drawn

        fps = max(1, round(1.0 / (dt * every)))
        anim = animation.FuncAnimation(fig, frame, frames=len(xs), blit=False)
        writer = (animation.PillowWriter(fps=fps) if suffix == ".gif"
                  else animation.FFMpegWriter(fps=fps))
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=suffix, dir=out.parent, prefix=f".{out.stem}.")
        os.close(fd)
        try:
            anim.save(tmp, writer=writer)
            os.replace(tmp, out)
        finally:
            plt.close(fig)
            if os.path.exists(tmp):
                os.remove(tmp)
    return out
