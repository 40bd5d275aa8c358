"""jaxtruck: a differentiable 8-DOF tractor-semitrailer simulator in JAX (Equinox + Diffrax)."""

import importlib.metadata

from . import (
    adaptation as adaptation,
    controllers as controllers,
    distributions as distributions,
    ensemble as ensemble,
    forces as forces,
    host as host,
    kinematics as kinematics,
    paths as paths,
    propagation as propagation,
    warning as warning,
)
from .controllers import (
    AbstractController as AbstractController,
    AbstractSignal as AbstractSignal,
    Constant as Constant,
    InputReplay as InputReplay,
    OpenLoop as OpenLoop,
    PathFollower as PathFollower,
    PISlip as PISlip,
    PurePursuit as PurePursuit,
    Ramp as Ramp,
    Resumed as Resumed,
    Sine as Sine,
    SpeedLimited as SpeedLimited,
    SteerWithSpeedControl as SteerWithSpeedControl,
)
from .host import configure_host as configure_host
from .io import (
    load_params as load_params,
    params_from_toml as params_from_toml,
    params_to_toml as params_to_toml,
    save_npz as save_npz,
    save_params as save_params,
)
from .model import (
    Outputs as Outputs,
    TractorSemitrailer as TractorSemitrailer,
    output_names as output_names,
    rhs as rhs,
)
from .params import (
    AxleGroups as AxleGroups,
    FifthWheel as FifthWheel,
    ParameterError as ParameterError,
    TruckParams as TruckParams,
    Unit as Unit,
)
from .paths import Path as Path, SpeedProfile as SpeedProfile
from .scenarios import (
    SCENARIOS as SCENARIOS,
    Scenario as Scenario,
    get_scenario as get_scenario,
    increasing_curve as increasing_curve,
    overtake as overtake,
    ramp_steer as ramp_steer,
)
from .simulate import (
    Trajectory as Trajectory,
    simulate as simulate,
    trajectory_columns as trajectory_columns,
)
from .solvers import RK4 as RK4
from .state import (
    INPUT_NAMES as INPUT_NAMES,
    STATE_NAMES as STATE_NAMES,
    TruckInput as TruckInput,
    TruckState as TruckState,
    state_names as state_names,
    state_units as state_units,
    straight_running as straight_running,
)
from .tyres import AbstractTyreModel as AbstractTyreModel, LinearTyre as LinearTyre


try:
    __version__ = importlib.metadata.version("jaxtruck")
except importlib.metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0.9.0+local"
