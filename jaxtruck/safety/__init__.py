"""Safety: rollover and lane-departure indicators, their risk over an ensemble of predictions
and warning levels, the ensemble-based speed adaptation with its evaluation on plants the
supervisor does not know, and the robust planner that optimises speed and lane offset by
gradient through the ensemble.
"""

from ._adaptation import (
    AdaptedRun as AdaptedRun,
    SpeedAdaptation as SpeedAdaptation,
    adapt as adapt,
)
from ._evaluation import (
    WARN_LAYOUT as WARN_LAYOUT,
    Evaluation as Evaluation,
    Outcome as Outcome,
    evaluate as evaluate,
    outcome as outcome,
    time_at as time_at,
)
from ._indicators import (
    INDICATORS as INDICATORS,
    LANE_DEPARTURE as LANE_DEPARTURE,
    OSCILLATION_RATE as OSCILLATION_RATE,
    ROLLOVER as ROLLOVER,
    Level as Level,
    Limits as Limits,
    Risk as Risk,
    ensemble_risk as ensemble_risk,
    exceedance_events as exceedance_events,
    first_exceedance as first_exceedance,
    indicator_indices as indicator_indices,
    lane_ratios as lane_ratios,
    level as level,
    oscillations as oscillations,
    severity as severity,
)
from ._plan_eval import (
    METHODS as METHODS,
    PlanningComparison as PlanningComparison,
    compare as compare,
)
from ._plan_online import OnlineDecision as OnlineDecision, OnlinePlanner as OnlinePlanner
from ._plan_risk import (
    RiskGradients as RiskGradients,
    plan_risk as plan_risk,
    risk_gradients as risk_gradients,
)
from ._plan_run import PlannedRun as PlannedRun, lane_margins as lane_margins, plan_run as plan_run
from ._plan_search import (
    Context as Context,
    Decision as Decision,
    Search as Search,
    decide as decide,
)
from ._planning import (
    PLAN_INDICATORS as PLAN_INDICATORS,
    Plan as Plan,
    PlanRisk as PlanRisk,
    RobustPlanner as RobustPlanner,
    cvar as cvar,
    plan_ratios as plan_ratios,
)
