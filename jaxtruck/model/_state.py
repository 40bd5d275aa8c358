"""The named state and input of the model, and their flat layout at the solver boundary.

State order (docs/model.md §2.1): the paper's 18 states, then one slip angle per tyre station in
axle-group order, left before right. For the nominal layout (three groups) that is 24 states.

| index | name | unit | meaning |
|---|---|---|---|
| 0, 1 | `vx`, `vy` | m/s | hitch velocity in the tractor's unsprung frame |
| 2..5 | `x_t`, `y_t`, `x_s`, `y_s` | m | CoG ground positions (static CoG location) |
| 6..8 | `roll_rate_t`, `pitch_rate_t`, `yaw_rate_t` | rad/s | tractor Euler-angle rates |
| 9..11 | `roll_rate_s`, `pitch_rate_s`, `yaw_rate_s` | rad/s | semitrailer Euler-angle rates |
| 12..14 | `roll_t`, `pitch_t`, `yaw_t` | rad | tractor angles (z-y-x: yaw, pitch, roll) |
| 15..17 | `roll_s`, `pitch_s`, `yaw_s` | rad | semitrailer angles |
| 18.. | `alpha_<group>_<L/R>` | rad | tyre slip angles (relaxation states) |

Signs (ISO 8855, docs/model.md §3.2): x forward, y left, z up; yaw > 0 to the left; roll > 0 to the
right (left side up); pitch > 0 nose down; steering > 0 to the left.
"""

import equinox as eqx
import jax.numpy as jnp

from .._types import AnyArray, Float, RealScalar, State
from ._params import AxleGroups, TruckParams


BASE_STATE_NAMES = (
    "vx", "vy", "x_t", "y_t", "x_s", "y_s",
    "roll_rate_t", "pitch_rate_t", "yaw_rate_t", "roll_rate_s", "pitch_rate_s", "yaw_rate_s",
    "roll_t", "pitch_t", "yaw_t", "roll_s", "pitch_s", "yaw_s",
)
BASE_STATE_UNITS = ("m/s",) * 2 + ("m",) * 4 + ("rad/s",) * 6 + ("rad",) * 6
N_BASE = len(BASE_STATE_NAMES)
INPUT_NAMES = ("delta_f", "kappa_left", "kappa_right")
INPUT_UNITS = ("rad", "-", "-")

# index helpers into the flat state (the eight generalised speeds, and the angles)
I_VX = 0
"""Index of the hitch speed v_x [m/s] in the flat state."""
I_VY = 1
"""Index of the hitch speed v_y [m/s] in the flat state."""
SL_POS = slice(2, 6)
SL_RATES = slice(6, 12)  # (roll, pitch, yaw) rates of tractor then trailer
SL_ANGLES = slice(12, 18)
SL_ALPHA = slice(18, None)


def state_names(axles: AxleGroups) -> tuple[str, ...]:
    """The state names for any axle layout (the number of slip states follows the groups)."""
    return BASE_STATE_NAMES + tuple(f"alpha_{s}" for s in axles.station_names())


def state_units(axles: AxleGroups) -> tuple[str, ...]:
    """The unit of each state, in state order."""
    return BASE_STATE_UNITS + ("rad",) * axles.n_stations


STATE_NAMES = (
    BASE_STATE_NAMES
    + tuple(f"alpha_{g}_{s}" for g in ("front", "drive", "trailer") for s in ("L", "R"))
)
"""State names of the nominal (three-group) layout; `state_names(params.axles)` for any other."""


class TruckInput(eqx.Module):
    """Driver inputs: front steering angle [rad] and drive slip ratios, left and right [-]."""

    delta_f: Float[AnyArray, "*batch"]
    kappa_left: Float[AnyArray, "*batch"]
    kappa_right: Float[AnyArray, "*batch"]

    def ravel(self) -> Float[AnyArray, "*batch 3"]:
        return jnp.stack([self.delta_f, self.kappa_left, self.kappa_right], axis=-1)

    @classmethod
    def unravel(cls, u: Float[AnyArray, "*batch 3"]) -> "TruckInput":
        return cls(u[..., 0], u[..., 1], u[..., 2])


class TruckState(eqx.Module):
    """The state with names. Ravel to the flat vector only at the solver boundary.

    Angles and rates are arrays over the two units `(tractor, trailer)`; `alpha` is over the tyre
    stations.
    """

    vx: Float[AnyArray, "*batch"]  # hitch longitudinal velocity, tractor frame [m/s]
    vy: Float[AnyArray, "*batch"]  # hitch lateral velocity, tractor frame [m/s]
    pos: Float[AnyArray, "*batch 4"]  # (x_t, y_t, x_s, y_s) CoG ground positions [m]
    roll_rate: Float[AnyArray, "*batch 2"]  # [rad/s]
    pitch_rate: Float[AnyArray, "*batch 2"]  # [rad/s]
    yaw_rate: Float[AnyArray, "*batch 2"]  # [rad/s]
    roll: Float[AnyArray, "*batch 2"]  # [rad]
    pitch: Float[AnyArray, "*batch 2"]  # [rad]
    yaw: Float[AnyArray, "*batch 2"]  # [rad]
    alpha: Float[AnyArray, "*batch stations"]  # tyre slip angles [rad]

    def ravel(self) -> Float[AnyArray, "*batch states"]:
        rates = jnp.stack([self.roll_rate, self.pitch_rate, self.yaw_rate], axis=-1)
        angles = jnp.stack([self.roll, self.pitch, self.yaw], axis=-1)
        return jnp.concatenate([
            jnp.stack([self.vx, self.vy], -1), self.pos,
            rates.reshape(rates.shape[:-2] + (6,)), angles.reshape(angles.shape[:-2] + (6,)),
            self.alpha], axis=-1)

    @classmethod
    def unravel(cls, x: Float[AnyArray, "*batch states"]) -> "TruckState":
        rates = x[..., SL_RATES].reshape(x.shape[:-1] + (2, 3))
        angles = x[..., SL_ANGLES].reshape(x.shape[:-1] + (2, 3))
        return cls(vx=x[..., I_VX], vy=x[..., I_VY], pos=x[..., SL_POS],
                   roll_rate=rates[..., 0], pitch_rate=rates[..., 1], yaw_rate=rates[..., 2],
                   roll=angles[..., 0], pitch=angles[..., 1], yaw=angles[..., 2],
                   alpha=x[..., SL_ALPHA])


def straight_running(params: TruckParams, speed: RealScalar) -> State:
    """Flat state of straight running at `speed` [m/s]: hitch at the origin heading along +X, every
    angle, rate and slip zero; the CoG positions are the static ones (x_t = tractor.x_G, x_s =
    trailer.x_G), consistent with the hitch."""
    n = params.axles.n_stations
    dtype = jnp.result_type(float)
    x = jnp.zeros(N_BASE + n, dtype)
    x = x.at[I_VX].set(speed)
    return x.at[SL_POS].set(jnp.stack([params.tractor.x_G, 0.0 * speed, params.trailer.x_G,
                                       0.0 * speed]))
