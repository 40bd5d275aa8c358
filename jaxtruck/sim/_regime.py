"""Where a run left the regime the model is made for, as an outcome of the run (not a solver
failure: the solve went on, and its numbers are what the model says beyond its validity).

- **Wheel lift-off** at a tyre station: the load a wheel on the ground would carry has reached
  zero. The contact is unilateral (docs/model.md): the lifted wheel carries nothing, the axle's
  load rests on its other wheel and the suspension's roll moment is limited to what that wheel
  can react, so the roll beyond lift-off is the roll-plane physics of an axle pivoting on one
  wheel. A unit's load-transfer ratio reaches 1 only when every inner wheel of the unit is up:
  one axle group lifts earlier (on the nominal tractor the drive axle lifts before the front
  axle), so `LTR` is no lift-off indicator; these flags are.
- **Rollover** of a unit: every wheel of one of its sides is off the ground at once (|LTR| = 1):
  nothing on that side can restore the roll any more, and a unit held there by no less lateral
  acceleration rolls over. The run goes on to its end (a finite continuation, not a solver
  failure) and the outcome is reported with its time.
- **Low speed**: a wheel's longitudinal speed below the tyre model's floor `v_min` (1 m/s by
  default), where the slip relaxation is regularised and the forces are no longer the tyre's.
- **Reversing**: the tractor's longitudinal speed v_x below zero.

`regime_exits` gives the first time of each; `RegimeExits.code` packs them into bits
(`REGIME_EXITS`), which the ensembles keep per sample.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import AnyArray, Float, Int
from ..model import I_VX, UNIT_NAMES, TractorSemitrailer, TruckParams


REGIME_EXITS = ("wheel lift-off", "low speed", "reversing", "rollover")
"""The regime exits by bit of `RegimeExits.code`: bit 0 (1) lift-off, bit 1 (2) low speed,
bit 2 (4) reversing, bit 3 (8) rollover (which comes with a lift-off: code 9 or more)."""


class RegimeExits(eqx.Module):
    """The first time [s] a run left the model's regime, `inf` where it never did (NaN for a
    failed sample of an ensemble): `lift_off` per tyre station (`axles.station_names()`),
    `low_speed`, `reversing`, and `rollover` per unit (tractor, trailer). Leading batch axes as
    the trajectory's."""

    lift_off: Float[AnyArray, "*batch stations"]
    low_speed: Float[AnyArray, "*batch"]
    reversing: Float[AnyArray, "*batch"]
    rollover: Float[AnyArray, "*batch 2"]

    @property
    def code(self) -> Int[AnyArray, "*batch"]:
        """Bits of `REGIME_EXITS`: 0 when the run stayed in the regime throughout."""
        lifted = jnp.any(jnp.isfinite(self.lift_off), axis=-1)
        rolled = jnp.any(jnp.isfinite(self.rollover), axis=-1)
        return (lifted.astype(jnp.int32) + 2 * jnp.isfinite(self.low_speed).astype(jnp.int32)
                + 4 * jnp.isfinite(self.reversing).astype(jnp.int32)
                + 8 * rolled.astype(jnp.int32))

    def describe(self, params: TruckParams) -> list[str]:
        """One phrase per exit of a single run ("wheel lift-off: drive_R from 4.86 s, ..."),
        empty when it stayed in the regime. Host-side."""
        lift = np.asarray(self.lift_off, float)
        if lift.ndim != 1:
            raise ValueError("RegimeExits.describe takes a single run (no batch axes)")
        out = []
        roll = np.asarray(self.rollover, float)
        for i in np.argsort(roll):
            if np.isfinite(roll[i]):
                out.append(f"rollover: the {UNIT_NAMES[i]} from {roll[i]:.2f} s (every wheel of "
                           f"one side off the ground)")
        order = np.argsort(lift)
        up = [f"{params.axles.station_names()[i]} from {lift[i]:.2f} s" for i in order
              if np.isfinite(lift[i])]
        if up:
            out.append("wheel lift-off: " + ", ".join(up))
        for what, t in (("low speed (a wheel below the tyre's speed floor)", self.low_speed),
                        ("reversing", self.reversing)):
            if np.isfinite(float(t)):
                out.append(f"{what} from {float(t):.2f} s")
        return out

    def summary(self, params: TruckParams) -> dict:
        """JSON-ready: {"lift_off_s": {station: first time}, "low_speed_s", "reversing_s",
        "rollover_s": {unit: first time}} of a single run, None where never."""
        f = lambda v: float(v) if np.isfinite(float(v)) else None  # noqa: E731
        return {"lift_off_s": {n: f(v) for n, v in zip(params.axles.station_names(),
                                                      np.asarray(self.lift_off, float))
                               if np.isfinite(v)},
                "low_speed_s": f(self.low_speed), "reversing_s": f(self.reversing),
                "rollover_s": {n: f(v) for n, v in zip(UNIT_NAMES, np.asarray(self.rollover,
                                                                                float))
                               if np.isfinite(v)}}


def _first(t, flag, axis):
    return jnp.min(jnp.where(flag, t, jnp.inf), axis=axis)


def regime_exits(traj, params: TruckParams | None, model: TractorSemitrailer | None = None
                 ) -> RegimeExits:
    """The `RegimeExits` of a trajectory simulated with `params`: from its outputs when it has
    them (any batch axes), else those the fixed-step solve recorded (`Trajectory.regime`), else
    from `model.regime_flags` at every saved time (one run; traceable, so `jax.vmap` it over a
    batch)."""
    model = TractorSemitrailer() if model is None else model
    if traj.outputs is not None:
        lift, low = traj.outputs.lift_off > 0.5, traj.outputs.low_speed > 0.5
        # a lifted wheel carries exactly 0 N, so |LTR| is exactly 1 when one side is all up
        over = jnp.abs(traj.outputs.LTR) >= 1.0
        return _exits(jnp.asarray(traj.t), traj.x, lift, low, over)
    if getattr(traj, "regime", None) is not None:
        return traj.regime
    if traj.x.ndim == 2 and params is not None:
        lift, low = jax.vmap(model.regime_flags, in_axes=(0, 0, None))(traj.x, traj.u, params)
        return exits_from_flags(traj.t, traj.x, lift, low, params)
    raise ValueError("regime_exits of a run without outputs needs its parameter set, and "
                     "of a batch without outputs jax.vmap: one run at a time")


def exits_from_flags(t, x, lift, low, params: TruckParams) -> RegimeExits:
    """The `RegimeExits` of one run from `model.regime_flags` at its saved times `t` `(T,)`
    (`lift` `(T, stations)`, `low` `(T,)`) and its states `x` `(T, n)`."""
    body = np.repeat(np.asarray(params.axles.unit), 2)
    side = np.tile([True, False], params.axles.n)
    over = jnp.stack([jnp.any(jnp.stack([jnp.all(lift[..., (body == u) & (side == s)], -1)
                                         for s in (True, False)]), 0) for u in (0, 1)], -1)
    return _exits(jnp.asarray(t), x, lift, low, over)


def _exits(t, x, lift, low, over) -> RegimeExits:
    return RegimeExits(lift_off=_first(t[..., None], lift, -2), low_speed=_first(t, low, -1),
                       reversing=_first(t, x[..., I_VX] < 0, -1),
                       rollover=_first(t[..., None], over, -2))
