"""Safety: rollover and lane-departure indicators, their risk over an ensemble of predictions
and warning levels, and the ensemble-based speed adaptation with its evaluation on plants the
supervisor does not know.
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
    level as level,
    oscillations as oscillations,
    severity as severity,
)
