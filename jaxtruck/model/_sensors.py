"""Accelerations at points of a sprung body other than its CoG (where an accelerometer sits):
rigid-body kinematics a_P = a_G + alpha x rho + omega x (omega x rho), rho = R r_P the point's
offset from the CoG, every vector in the unit's unsprung frame (docs/model.md §4.2)."""

import jax.numpy as jnp

from .._types import AnyArray, Float, FloatLike, Inputs, RealScalar, State
from . import _kinematics as kin
from ._params import TruckParams
from ._state import SL_ANGLES, SL_RATES


def point_acceleration_offset(x: State, xdot: State, unit: int, r: FloatLike
                              ) -> Float[AnyArray, " 3"]:
    """a_P - a_G `(3,)` [m/s^2] of the point P of sprung body `unit` (0 tractor, 1 trailer) at
    `r` `(3,)` [m] from the body's CoG in the body frame (x forward, y left, z up; it rolls
    and pitches with the body), in the unit's unsprung frame (yawed, horizontal), from the
    state `x` and its derivative `xdot`: alpha x rho + omega x (omega x rho) with rho = R r,
    omega the body's angular velocity and alpha its angular acceleration. Exactly 0 at
    r = 0."""
    rates, angles, accel = x[SL_RATES], x[SL_ANGLES], xdot[SL_RATES]
    i = 3 * unit
    roll, pitch = angles[i], angles[i + 1]
    cf, sf, ct, st = jnp.cos(roll), jnp.sin(roll), jnp.cos(pitch), jnp.sin(pitch)
    fr = kin.UnitFrames(cf, sf, ct, st, rates[i], rates[i + 1], rates[i + 2])
    r = jnp.asarray(r, x.dtype)
    rho = kin.matvec(fr.R, (r[0], r[1], r[2]))
    alpha = kin.vadd(*(kin.scale(accel[i + k], e) for k, e in enumerate(fr.axes)),
                     fr.omega_dot0)
    w = fr.omega
    da = kin.vadd(kin.cross(alpha, rho), kin.cross(w, kin.cross(w, rho)))
    return jnp.stack([jnp.asarray(c, x.dtype) * jnp.ones((), x.dtype) for c in da])


def lateral_acceleration_at(model, t: RealScalar, x: State, u: Inputs, params: TruckParams,
                            unit: int, r: FloatLike) -> Float[AnyArray, ""]:
    """The lateral acceleration [m/s^2] along the unsprung y axis of unit `unit` (0 tractor,
    1 trailer) at the body point `r` `(3,)` [m] from its CoG (body frame: x forward, y left,
    z up), as an accelerometer there measures it without gravity: the output `ay` of the
    unit (its CoG's) plus `point_acceleration_offset`; at r = 0 exactly `ay`."""
    xdot = model.vector_field(t, x, u, params)
    ay = model.outputs(x, u, params).ay[unit]
    return ay + point_acceleration_offset(x, xdot, unit, r)[1]
