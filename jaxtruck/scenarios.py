"""Named scenarios as pure descriptions: duration, initial speed, and the driver.

`ramp-steer` is the paper's sensitivity scenario (its section V-A): start in straight running at
50 km/h (hitch at the origin heading along +X, every angle, rate and slip zero), steer open loop
with delta_f rising linearly from 0 to 8 degrees over 5 s, and hold 50 km/h with the PI slip
controller. Near the end of the ramp the trailer approaches wheel lift-off (LTR near 1): that is
the paper's scenario, kept as it is.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .controllers import AbstractController, Constant, PathFollower, Ramp, SteerWithSpeedControl
from .paths import (
    Path,
    Segment,
    SpeedProfile,
    arc,
    clothoid,
    constant_speed,
    lane_change,
    straight,
)
from .state import straight_running


class Scenario(eqx.Module):
    """A manoeuvre: `duration` [s], initial `speed` [m/s] in straight running, the `controller`
    that produces the inputs, the output sample interval `dt_save` [s] (100 Hz by default: the
    stored inputs are replayable), and the reference `path` of a closed-loop scenario."""

    name: str = eqx.field(static=True)
    duration: float = eqx.field(static=True)
    speed: jax.Array = eqx.field(converter=lambda v: jnp.asarray(v, jnp.result_type(float)))
    controller: AbstractController
    dt_save: float = eqx.field(static=True, default=0.01)
    path: Path | None = None

    def __check_init__(self):
        if not self.duration > 0:
            raise ValueError(f"scenario duration = {self.duration} [s] must be > 0")
        if not self.dt_save > 0:
            raise ValueError(f"scenario dt_save = {self.dt_save} [s] must be > 0")

    def initial_state(self, params) -> jax.Array:
        """The flat initial state (`straight_running(params, speed)`)."""
        return straight_running(params, self.speed)

    @property
    def route_end(self) -> float | None:
        """Arc length [m] along `path` where the manoeuvre's road ends (the path goes on `TAIL`
        metres beyond it, for the look-ahead); None without a path. Host-side (concrete)."""
        return None if self.path is None else self.path.length - TAIL

    def save_times(self) -> np.ndarray:
        """Output times [s], from 0 to `duration` every `dt_save`."""
        n = int(round(self.duration / self.dt_save)) + 1
        return np.linspace(0.0, self.duration, n)


def ramp_steer(*, speed_kmh: float = 50.0, delta_final_deg: float = 8.0, ramp_time: float = 5.0,
               duration: float = 5.0, dt_save: float = 0.01) -> Scenario:
    """The paper's sensitivity scenario: speed held at `speed_kmh` by the PI slip controller,
    delta_f rising linearly from 0 to `delta_final_deg` over `ramp_time` [s]."""
    v = speed_kmh / 3.6
    ctrl = SteerWithSpeedControl(steer=Ramp(math.radians(delta_final_deg), ramp_time),
                                 target=Constant(v))
    return Scenario(name="ramp-steer", duration=duration, speed=v, controller=ctrl,
                    dt_save=dt_save)


# Closed-loop scenarios. Geometry: the hitch starts at the origin heading along +X; the path
# starts LEAD metres behind it (so the whole combination starts on the path) and continues the
# last segment's curvature for TAIL metres beyond the manoeuvre (so the look-ahead and preview
# always find the same road, and the run ends without an artificial change of curvature).
# Arc lengths below are measured from the hitch's start position.
LEAD, TAIL = 20.0, 80.0


def _path(segments, lane_width):
    k_end = float(segments[-1].curvature(segments[-1].length))
    return Path.from_segments([straight(LEAD), *segments, Segment(TAIL, k_end, k_end)],
                              start=(-LEAD, 0.0), lane_width=lane_width)


def increasing_curve(*, speed_kmh: float = 45.0, radius: float = 35.0, duration: float = 22.4,
                     lane_width: float = 3.5, dt_save: float = 0.01) -> Scenario:
    """IC (the paper's increasing curve): 45 km/h; 30 m straight, a clothoid whose curvature
    rises linearly from 0 to 1/35 1/m over 200 m, then 50 m of the 35 m-radius arc (left turn).
    Nominal peak lateral acceleration v^2 / R = 4.46 m/s^2, close to the rollover region of
    this vehicle: that is the point of the scenario. 22.4 s take the hitch to the end of the
    50 m of arc."""
    v = speed_kmh / 3.6
    path = _path([straight(30.0), clothoid(200.0, 0.0, 1.0 / radius), arc(50.0, radius)],
                 lane_width)
    ctrl = PathFollower(path=path, speed=constant_speed(v))
    return Scenario(name="increasing-curve", duration=duration, speed=v, controller=ctrl,
                    dt_save=dt_save, path=path)


def overtake(*, speed_kmh: float = 65.0, final_speed_kmh: float = 85.0, lane_width: float = 3.5,
             duration: float = 22.0, dt_save: float = 0.01) -> Scenario:
    """OT (the paper's overtake): starts at 65 km/h in the right lane; 30 m straight, a lane
    change to the left lane (3.5 m) over 90 m, 150 m in the left lane while the target speed
    rises to 85 km/h (a smoothstep in arc length of the drive axle, `SpeedProfile`), a lane
    change back over 110 m, then straight at 85 km/h. 22 s end about 80 m after the return to
    the right lane."""
    v0, v1 = speed_kmh / 3.6, final_speed_kmh / 3.6
    path = _path([straight(30.0), lane_change(90.0, lane_width), straight(150.0),
                  lane_change(110.0, -lane_width), straight(100.0)], lane_width)
    s_left = LEAD + 30.0 + 90.0  # path arc length where the left-lane section starts
    speed = SpeedProfile(s=jnp.array([0.0, s_left, s_left + 150.0]), v=jnp.array([v0, v0, v1]))
    ctrl = PathFollower(path=path, speed=speed)
    return Scenario(name="overtake", duration=duration, speed=v0, controller=ctrl,
                    dt_save=dt_save, path=path)


SCENARIOS = {"ramp-steer": ramp_steer, "increasing-curve": increasing_curve,
             "overtake": overtake}


def get_scenario(name: str, **kwargs) -> Scenario:
    """The scenario registered as `name` (see `SCENARIOS`)."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    return SCENARIOS[name](**kwargs)
