"""Figures, as functions that take results (the named arrays of the npz layouts) and return
matplotlib Figures; the sets of figures each command and each stage of `jaxtruck paper`
draws; `save_figures`. The only part of jaxtruck that imports matplotlib.
"""

from ._adaptation import (
    plot_adaptation_roll as plot_adaptation_roll,
    plot_adaptation_summary as plot_adaptation_summary,
)
from ._animate import (
    animate as animate,
    plan_view as plan_view,
    plan_view_rgb as plan_view_rgb,
)
from ._learning import plot_learning_curves as plot_learning_curves
from ._planning import (
    plan_figures as plan_figures,
    plot_plan_risk as plot_plan_risk,
    plot_plan_tradeoff as plot_plan_tradeoff,
    plot_plans as plot_plans,
)
from ._runs import (
    plot_closed_loop as plot_closed_loop,
    plot_fit as plot_fit,
    plot_trajectory as plot_trajectory,
)
from ._sensitivity import (
    plot_importance as plot_importance,
    plot_open_closed as plot_open_closed,
    plot_sensitivity_angles as plot_sensitivity_angles,
    plot_sensitivity_planar as plot_sensitivity_planar,
    plot_sweep as plot_sweep,
)
from ._sets import (
    fit_figures as fit_figures,
    paper_figures as paper_figures,
    prediction_figures as prediction_figures,
    run_figure as run_figure,
    sensitivity_figures as sensitivity_figures,
    warn_figures as warn_figures,
)
from ._style import STYLE as STYLE, figure_formats as figure_formats, save_figures as save_figures
from ._uncertainty import plot_prediction as plot_prediction, plot_propagation as plot_propagation


def __getattr__(name):  # names that moved out in 0.10 (deprecated)
    from .._compat import renamed

    return renamed(__name__, name)
