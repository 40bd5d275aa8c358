"""The learning curves of policies trained on `jaxtruck.env` (`jaxtruck learn`)."""

import numpy as np

from ._style import STYLE, plt


def plot_learning_curves(histories: dict, title: str = ""):
    """Per method ({name: history} of `env.train_apg`'s form: `env_steps`, `wall_s`,
    `return`, `completed`, `*_exceeded`): the evaluation return against environment steps and
    against wall time, and the fractions of trucks completing the route and leaving the
    lane."""
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(2, 2, figsize=(9, 6), constrained_layout=True)
        for i, (name, h) in enumerate(histories.items()):
            color = f"C{i}"
            steps = np.asarray(h["env_steps"])
            axes[0, 0].plot(steps, h["return"], "o-", color=color, ms=3, label=name)
            axes[0, 1].plot(h["wall_s"], h["return"], "o-", color=color, ms=3, label=name)
            axes[1, 0].plot(steps, 100 * np.asarray(h["completed"]), "o-", color=color, ms=3,
                            label=name)
            axes[1, 1].plot(steps, 100 * np.asarray(h["lane_exceeded"]), "o-", color=color,
                            ms=3, label=f"{name}: lane")
            axes[1, 1].plot(steps, 100 * np.asarray(h["ltr_exceeded"]), "s--", color=color,
                            ms=3, label=f"{name}: LTR")
        axes[0, 0].set(xlabel="environment steps", ylabel="mean episode return")
        axes[0, 1].set(xlabel="wall time [s]", ylabel="mean episode return")
        axes[1, 0].set(xlabel="environment steps", ylabel="trucks completing the route [%]")
        axes[1, 1].set(xlabel="environment steps", ylabel="trucks exceeding [%]")
        for a in axes.flat:
            a.legend()
        if title:
            fig.suptitle(title)
    return fig
