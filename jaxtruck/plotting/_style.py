"""The figures' style and how they are written: matplotlib without a display (Agg), every
figure saved atomically and closed."""

import os
from pathlib import Path
from typing import Any

import matplotlib


matplotlib.use("Agg")
import matplotlib.pyplot as plt

from ..io import save_figure


STYLE: dict[Any, Any] = {"figure.dpi": 110, "axes.grid": True, "grid.alpha": 0.3,
                         "font.size": 9, "axes.titlesize": 9, "legend.fontsize": 8}


def figure_formats() -> set[str]:
    """The file suffixes (without the dot) matplotlib can write a figure as."""
    from matplotlib.backend_bases import FigureCanvasBase

    return set(FigureCanvasBase.get_supported_filetypes())


def save_figures(figs: dict, directory: str | os.PathLike,
                 suffixes: tuple[str, ...] = ("png",)) -> list[str]:
    """Write each figure of `figs` ({name: Figure}) as `<directory>/<name>.<suffix>`
    (atomically), close it, and return the file names written."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    names = []
    for name, fig in figs.items():
        for suffix in suffixes:
            save_figure(fig, out / f"{name}.{suffix}")
            names.append(f"{name}.{suffix}")
        plt.close(fig)
    return names
