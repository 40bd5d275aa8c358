"""Uncertainty: parameter distributions, ensembles (vmapped, chunked, sharded rollouts with a
per-sample status), the paper's re-initialised horizon predictions, propagation beyond
sampling (linearised, sigma points, worst case), and sensitivities.
"""

from ..model import PAPER_PARAMETERS as PAPER_PARAMETERS
from ._distributions import (
    AbstractDistribution as AbstractDistribution,
    LogNormal as LogNormal,
    MultivariateNormal as MultivariateNormal,
    Normal as Normal,
    Uniform as Uniform,
    sigma_points as sigma_points,
)
from ._propagation import (
    PeakLateral as PeakLateral,
    PeakRoll as PeakRoll,
    Propagation as Propagation,
    WorstCase as WorstCase,
    linearised as linearised,
    monte_carlo as monte_carlo,
    unscented as unscented,
    worst_case as worst_case,
)
from ._protocol import (
    Prediction as Prediction,
    Protocol as Protocol,
    envelopes as envelopes,
    make_protocol as make_protocol,
    predict as predict,
)
from ._rollout import (
    AXIS as AXIS,
    STATUS as STATUS,
    Ensemble as Ensemble,
    device_mesh as device_mesh,
    parameter_sets as parameter_sets,
    put_sharded as put_sharded,
    rollout as rollout,
    status_code as status_code,
    to_host as to_host,
)
from ._sensitivity import (
    METHODS as METHODS,
    RANKED_SIGNALS as RANKED_SIGNALS,
    SOLVE as SOLVE,
    Importance as Importance,
    Sensitivities as Sensitivities,
    importance as importance,
    open_loop_driver as open_loop_driver,
    sensitivities as sensitivities,
    signal_names as signal_names,
)
from ._studies import (
    SWEEP_SPEEDS_KMH as SWEEP_SPEEDS_KMH,
    SWEEP_STEER_DEG as SWEEP_STEER_DEG,
    BeyondSampling as BeyondSampling,
    DisturbancePredictions as DisturbancePredictions,
    SensitivityStudy as SensitivityStudy,
    available_memory as available_memory,
    beyond_sampling as beyond_sampling,
    check_prediction_memory as check_prediction_memory,
    disturbance_predictions as disturbance_predictions,
    peak_roll_window as peak_roll_window,
    prediction_memory as prediction_memory,
    rank_arrays as rank_arrays,
    sensitivity_study as sensitivity_study,
    sweep_arrays as sweep_arrays,
)
from ._sweep import Sweep as Sweep, speed_steer_sweep as speed_steer_sweep
