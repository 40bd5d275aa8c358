"""The closed loop: reference paths, signals and controllers, scenarios (named, parameterised,
or a route of one's own), the solver settings, and `simulate`, the one place where model,
controller and scenario are composed into a Diffrax solve.
"""

from ._catalogue import (
    IDENTIFICATION as IDENTIFICATION,
    ROUTE_SETTINGS as ROUTE_SETTINGS,
    SCENARIOS as SCENARIOS,
    acceleration as acceleration,
    get_scenario as get_scenario,
    increasing_curve as increasing_curve,
    lane_change_steer as lane_change_steer,
    overtake as overtake,
    ramp_steer as ramp_steer,
    route as route,
    sine_steer as sine_steer,
    slalom as slalom,
)
from ._config import SolveConfig as SolveConfig
from ._controllers import (
    AbstractController as AbstractController,
    InputReplay as InputReplay,
    OpenLoop as OpenLoop,
    PathFollower as PathFollower,
    PISlip as PISlip,
    Planned as Planned,
    PurePursuit as PurePursuit,
    Resumed as Resumed,
    SpeedLimited as SpeedLimited,
    SteerWithSpeedControl as SteerWithSpeedControl,
)
from ._paths import (
    DS as DS,
    Path as Path,
    Segment as Segment,
    SpeedProfile as SpeedProfile,
    arc as arc,
    clothoid as clothoid,
    constant_speed as constant_speed,
    lane_change as lane_change,
    straight as straight,
)
from ._regime import (
    REGIME_EXITS as REGIME_EXITS,
    RegimeExits as RegimeExits,
    regime_exits as regime_exits,
)
from ._routes import ScenarioError as ScenarioError
from ._run import ScenarioRun as ScenarioRun, run_scenario as run_scenario
from ._scenario import (
    LEAD as LEAD,
    TAIL as TAIL,
    Scenario as Scenario,
    ScenarioSpec as ScenarioSpec,
    Setting as Setting,
)
from ._signals import (
    AbstractSignal as AbstractSignal,
    Constant as Constant,
    Ramp as Ramp,
    Sampled as Sampled,
    Sine as Sine,
)
from ._simulate import (
    PATH_OUTPUT_UNITS as PATH_OUTPUT_UNITS,
    ClosedLoop as ClosedLoop,
    PathOutputs as PathOutputs,
    Trajectory as Trajectory,
    check_fixed_steps as check_fixed_steps,
    path_outputs as path_outputs,
    simulate as simulate,
    trajectory_columns as trajectory_columns,
)
from ._solvers import RK4 as RK4, rk4_scan as rk4_scan
