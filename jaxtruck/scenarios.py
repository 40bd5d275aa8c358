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

from .controllers import AbstractController, Constant, PISlip, Ramp, SteerWithSpeedControl
from .state import straight_running


class Scenario(eqx.Module):
    """A manoeuvre: `duration` [s], initial `speed` [m/s] in straight running, the `controller`
    that produces the inputs, and the output sample interval `dt_save` [s]."""

    name: str = eqx.field(static=True)
    duration: float = eqx.field(static=True)
    speed: jax.Array = eqx.field(converter=lambda v: jnp.asarray(v, jnp.result_type(float)))
    controller: AbstractController
    dt_save: float = eqx.field(static=True, default=0.01)

    def __check_init__(self):
        if not self.duration > 0:
            raise ValueError(f"scenario duration = {self.duration} [s] must be > 0")
        if not self.dt_save > 0:
            raise ValueError(f"scenario dt_save = {self.dt_save} [s] must be > 0")

    def initial_state(self, params) -> jax.Array:
        """The flat initial state (`straight_running(params, speed)`)."""
        return straight_running(params, self.speed)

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
                                 speed=PISlip(target=Constant(v)))
    return Scenario(name="ramp-steer", duration=duration, speed=v, controller=ctrl,
                    dt_save=dt_save)


SCENARIOS = {"ramp-steer": ramp_steer}


def get_scenario(name: str, **kwargs) -> Scenario:
    """The scenario registered as `name` (see `SCENARIOS`)."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    return SCENARIOS[name](**kwargs)
