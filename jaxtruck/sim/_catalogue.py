"""The named scenarios (`SCENARIOS`), each a function of documented settings, and routes of
one's own (`route`).

- `ramp-steer`: the paper's sensitivity scenario (its section V-A): straight running at
  50 km/h (hitch at the origin heading along +X, every angle, rate and slip zero), delta_f
  rising linearly from 0 to 8 degrees over 5 s open loop, the speed held by the PI slip
  controller. Near the end of the ramp the trailer approaches wheel lift-off (LTR near 1):
  that is the paper's scenario, kept as it is.
- `increasing-curve` (IC) and `overtake` (OT): the paper's closed-loop scenarios (its section
  V-B), pure pursuit and PI slip control along a road.
- `sine-steer`, `slalom`, `lane-change`, `acceleration`: identification manoeuvres (open-loop
  steering, speed by the PI slip controller) that excite the lateral or the longitudinal
  dynamics; `IDENTIFICATION` names the runs of a synthetic data set by these scenarios and
  their settings (its `ramp-steer` run is the ramp steer at 60 km/h to 4 deg).

Every setting has a unit, a default and a range; `SCENARIOS[name](**settings)` (or the
function of the same name, `increasing_curve(speed_kmh=60)`) checks them first and records
them in `Scenario.settings`. Arc lengths below are measured from the hitch's start position.
"""

import functools
import inspect
import math

import jax.numpy as jnp
import numpy as np

from ._controllers import PathFollower, SteerWithSpeedControl
from ._paths import (
    Path,
    Segment,
    SpeedProfile,
    arc,
    clothoid,
    constant_speed,
    lane_change,
    straight,
)
from ._routes import ScenarioError, check_self_approach
from ._scenario import LEAD, TAIL, Scenario, ScenarioSpec, Setting
from ._signals import Constant, Ramp, Sampled, Sine


SCENARIOS: dict[str, ScenarioSpec] = {}
"""{name: its `ScenarioSpec`}: `SCENARIOS[name](**settings)` builds the scenario."""

SPEED = ("km/h", "entry speed (held by the PI slip controller unless said otherwise)", 3.6, 150.0)
DURATION = ("s", "length of the run", None, 600.0)
DT_SAVE = ("s", "output sample interval", None, 1.0)
LANE = ("m", "lane width (the path is the lane's centre)", 2.6, 10.0)


def named(name: str, settings: dict[str, tuple], closed_loop: bool = False):
    """Register the scenario builder `build(**settings)` as `name`: its keyword defaults are
    the settings' defaults, `settings` gives each one's (unit, meaning, low, high[, positive]).
    The function returned checks the settings and records them."""
    def wrap(build):
        def setting(key, default):
            unit, doc, low, high, *positive = settings[key]
            return Setting(key, unit, doc, float(default), low, high,
                           positive[0] if positive else True)

        spec = ScenarioSpec(
            name=name, doc=(inspect.getdoc(build) or "").split("\n\n")[0].replace("\n", " "),
            settings=tuple(setting(k, p.default)
                           for k, p in inspect.signature(build).parameters.items()),
            build=build, closed_loop=closed_loop)
        SCENARIOS[name] = spec

        @functools.wraps(build)
        def make(**values) -> Scenario:
            return spec(**values)

        return make
    return wrap


def _path(segments, lane_width):
    k_end = float(segments[-1].curvature(segments[-1].length))
    path = Path.from_segments([straight(LEAD), *segments, Segment(TAIL, k_end, k_end)],
                              start=(-LEAD, 0.0), lane_width=lane_width)
    check_self_approach(path.s, path.x, path.y, where="the road")
    return path


def _held(name, duration, speed_kmh, steer, dt_save):
    v = speed_kmh / 3.6
    return Scenario(name=name, duration=duration, speed=v, dt_save=dt_save,
                    controller=SteerWithSpeedControl(steer=steer, target=Constant(v)))


@named("ramp-steer", dict(speed_kmh=SPEED,
       delta_final_deg=("deg", "final steering angle", -30, 30, False),
       ramp_time=("s", "time of the steering ramp", None, 600.0), duration=DURATION,
       dt_save=DT_SAVE))
def ramp_steer(*, speed_kmh: float = 50.0, delta_final_deg: float = 8.0, ramp_time: float = 5.0,
               duration: float = 5.0, dt_save: float = 0.01) -> Scenario:
    """The paper's sensitivity scenario: speed held at `speed_kmh` by the PI slip controller,
    delta_f rising linearly from 0 to `delta_final_deg` over `ramp_time` [s]."""
    return _held("ramp-steer", duration, speed_kmh,
                 Ramp(math.radians(delta_final_deg), ramp_time), dt_save)


@named("increasing-curve", dict(speed_kmh=SPEED,
       radius=("m", "radius of the final arc", 15.0, 10_000.0),
       straight_length=("m", "straight before the curve", 0.0, 10_000.0, False),
       clothoid_length=("m", "length over which the curvature rises to 1/radius", None,
                        10_000.0),
       arc_length=("m", "length of the final arc", None, 10_000.0), duration=DURATION,
       lane_width=LANE, dt_save=DT_SAVE), closed_loop=True)
def increasing_curve(*, speed_kmh: float = 45.0, radius: float = 35.0,
                     straight_length: float = 30.0, clothoid_length: float = 200.0,
                     arc_length: float = 50.0, duration: float = 22.4,
                     lane_width: float = 3.5, dt_save: float = 0.01) -> Scenario:
    """IC (the paper's increasing curve): 45 km/h; 30 m straight, a clothoid whose curvature
    rises linearly from 0 to 1/35 1/m over 200 m, then 50 m of the 35 m-radius arc (left turn).

    Nominal peak lateral acceleration v^2 / R = 4.46 m/s^2, close to the rollover region of
    this vehicle: that is the point of the scenario. 22.4 s take the hitch to the end of the
    50 m of arc."""
    v = speed_kmh / 3.6
    first = [straight(straight_length)] if straight_length > 0 else []
    path = _path([*first, clothoid(clothoid_length, 0.0, 1.0 / radius),
                  arc(arc_length, radius)], lane_width)
    return Scenario(name="increasing-curve", duration=duration, speed=v, dt_save=dt_save,
                    controller=PathFollower(path=path, speed=constant_speed(v)), path=path)


@named("overtake", dict(speed_kmh=SPEED,
       final_speed_kmh=("km/h", "target speed in the left lane and after", 3.6, 150.0),
       lane_offset=("m", "lateral shift of each lane change (> 0: to the left, then back)",
                    -20.0, 20.0, False),
       change_length=("m", "length of the lane change to the left", None, 10_000.0),
       left_length=("m", "length driven in the left lane", None, 10_000.0),
       return_length=("m", "length of the lane change back", None, 10_000.0),
       duration=DURATION, lane_width=LANE, dt_save=DT_SAVE), closed_loop=True)
def overtake(*, speed_kmh: float = 65.0, final_speed_kmh: float = 85.0,
             lane_offset: float = 3.5, change_length: float = 90.0, left_length: float = 150.0,
             return_length: float = 110.0, duration: float = 22.0, lane_width: float = 3.5,
             dt_save: float = 0.01) -> Scenario:
    """OT (the paper's overtake): starts at 65 km/h in the right lane; 30 m straight, a lane
    change to the left lane (3.5 m) over 90 m, 150 m in the left lane while the target speed
    rises to 85 km/h, a lane change back over 110 m, then 100 m straight at 85 km/h.

    The speed rises as a smoothstep in the arc length of the drive axle (`SpeedProfile`). 22 s
    end about 80 m after the return to the right lane."""
    v0, v1 = speed_kmh / 3.6, final_speed_kmh / 3.6
    path = _path([straight(30.0), lane_change(change_length, lane_offset),
                  straight(left_length), lane_change(return_length, -lane_offset),
                  straight(100.0)], lane_width)
    s_left = LEAD + 30.0 + change_length  # path arc length where the left-lane section starts
    speed = SpeedProfile(s=jnp.array([0.0, s_left, s_left + left_length]),
                         v=jnp.array([v0, v0, v1]))
    return Scenario(name="overtake", duration=duration, speed=v0, dt_save=dt_save,
                    controller=PathFollower(path=path, speed=speed), path=path)


_SINE = dict(speed_kmh=SPEED, amplitude_deg=("deg", "steering amplitude", -30, 30, False),
             frequency_hz=("Hz", "steering frequency", None, 10.0),
             t_start=("s", "start of the steering", 0.0, 600.0, False), duration=DURATION,
             dt_save=DT_SAVE)


@named("sine-steer", _SINE)
def sine_steer(*, speed_kmh: float = 60.0, amplitude_deg: float = math.degrees(0.03),
               frequency_hz: float = 0.5, t_start: float = 0.5, duration: float = 6.0,
               dt_save: float = 0.01) -> Scenario:
    """Identification: a sine of the steering angle, 1.7 deg at 0.5 Hz from 0.5 s, 6 s at
    60 km/h."""
    return _held("sine-steer", duration, speed_kmh,
                 Sine(math.radians(amplitude_deg), frequency_hz, t_start), dt_save)


@named("slalom", _SINE)
def slalom(*, speed_kmh: float = 60.0, amplitude_deg: float = math.degrees(0.07),
           frequency_hz: float = 0.3, t_start: float = 0.5, duration: float = 10.0,
           dt_save: float = 0.01) -> Scenario:
    """Identification: a slalom, 4 deg at 0.3 Hz from 0.5 s, 10 s at 60 km/h (lateral
    acceleration up to about 2.9 m/s^2, the trailer rolling 2.9 deg, well below rollover)."""
    return _held("slalom", duration, speed_kmh,
                 Sine(math.radians(amplitude_deg), frequency_hz, t_start), dt_save)


def _grid(duration):
    """The sample times of the sampled signals below: 100 Hz over at least 10 s."""
    return np.arange(0.0, max(10.0, duration) + 1e-9, 0.01)


@named("lane-change", _SINE)
def lane_change_steer(*, speed_kmh: float = 60.0, amplitude_deg: float = math.degrees(0.04),
                      frequency_hz: float = 0.4, t_start: float = 1.0, duration: float = 8.0,
                      dt_save: float = 0.01) -> Scenario:
    """Identification: one period of a sine of the steering angle, 2.3 deg at 0.4 Hz from 1 s
    (a lane change), 8 s at 60 km/h."""
    t = _grid(duration)
    phase = 2 * np.pi * frequency_hz * (t - t_start)
    steer = np.where((t >= t_start) & (phase <= 2 * np.pi),
                     math.radians(amplitude_deg) * np.sin(phase), 0.0)
    return _held("lane-change", duration, speed_kmh, Sampled(t, steer), dt_save)


@named("acceleration", dict(speed_kmh=SPEED,
       speed_gain_kmh=("km/h", "rise of the target speed", -150.0, 150.0, False),
       t_start=("s", "start of the rise", 0.0, 600.0, False),
       rise_time=("s", "time of the linear rise", None, 600.0), duration=DURATION,
       dt_save=DT_SAVE))
def acceleration(*, speed_kmh: float = 60.0, speed_gain_kmh: float = 20.0, t_start: float = 1.0,
                 rise_time: float = 6.0, duration: float = 8.0,
                 dt_save: float = 0.01) -> Scenario:
    """Identification: straight, the target speed rising by 20 km/h over 6 s from 1 s, 8 s from
    60 km/h."""
    v, t = speed_kmh / 3.6, _grid(duration)
    target = v + np.clip((t - t_start) / rise_time, 0.0, 1.0) * speed_gain_kmh / 3.6
    return Scenario(name="acceleration", duration=duration, speed=v, dt_save=dt_save,
                    controller=SteerWithSpeedControl(Constant(0.0), Sampled(t, target)))


IDENTIFICATION: dict[str, tuple[str, dict[str, float]]] = {
    "ramp-steer": ("ramp-steer", {"speed_kmh": 60.0, "delta_final_deg": 4.0}),
    "sine-steer": ("sine-steer", {}),
    "lane-change": ("lane-change", {}),
    "slalom": ("slalom", {}),
    "acceleration": ("acceleration", {}),
    "increasing-curve": ("increasing-curve", {}),
    "overtake": ("overtake", {}),
}
"""The runs of a synthetic identification data set (`jaxtruck make-data`): {run name:
(scenario, settings)}; `speed_kmh` of the open-loop runs may be changed (60 km/h by default),
the closed-loop ones run at their own speeds."""


ROUTE_SETTINGS = (
    Setting("speed_kmh", *SPEED[:2], 50.0, *SPEED[2:]),
    Setting("lane_width", *LANE[:2], 3.5, *LANE[2:]),
    Setting("duration", "s", "length of the run (0: the time to drive the route at the speed)",
            0.0, 0.0, 600.0, False),
    Setting("dt_save", *DT_SAVE[:2], 0.01, *DT_SAVE[2:]),
)
"""The settings of `route`."""


def route(x, y, *, name: str = "route", **settings) -> Scenario:
    """A route of one's own: the path through the points `x`, `y` [m] (`Path.from_points`),
    driven in closed loop (pure pursuit, PI slip control) at a constant `speed_kmh`, the hitch
    starting at the first point heading along the route. Settings: `ROUTE_SETTINGS`."""
    known = {s.name: s for s in ROUTE_SETTINGS}
    for k in settings:
        if k not in known:
            raise ScenarioError(f"{name} has no setting {k!r}; its settings: "
                                + ", ".join(f"{s.name} [{s.unit}]" for s in ROUTE_SETTINGS))
    values = {k: s.default for k, s in known.items()}
    values.update({k: known[k].check(name, v) for k, v in settings.items()})
    path, heading = Path.from_points(x, y, lane_width=values["lane_width"], lead=LEAD,
                                     tail=TAIL)
    v = values["speed_kmh"] / 3.6
    duration = values["duration"] or round((path.length - LEAD - TAIL) / v, 2)
    x0, y0 = float(np.asarray(x)[0]), float(np.asarray(y)[0])
    return Scenario(name=name, duration=duration, speed=v, dt_save=values["dt_save"],
                    controller=PathFollower(path=path, speed=constant_speed(v)), path=path,
                    start=(x0, y0, heading), settings=tuple(values.items()))


def get_scenario(name: str, **settings) -> Scenario:
    """The scenario registered as `name` with `settings` (see `SCENARIOS`)."""
    if name not in SCENARIOS:
        import difflib

        close = ([n for n in SCENARIOS if n.startswith(name)]
                 or difflib.get_close_matches(name, SCENARIOS, n=1))
        hint = f"did you mean {close[0]}? " if close else ""
        raise ScenarioError(f"unknown scenario {name!r}; {hint}known: {', '.join(SCENARIOS)}")
    return SCENARIOS[name](**settings)
