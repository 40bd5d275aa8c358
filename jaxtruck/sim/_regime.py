"""Where a run left the regime the model is made for, as an outcome of the run (not a solver
failure: the solve went on, and its numbers are what the model says beyond its validity).

- **Wheel lift-off** at a tyre station: its normal load has reached zero. The model then holds
  the load at zero (the contact cannot pull) but keeps the linear tyre and the normal-load
  equations of a wheel on the ground, so what follows is a rough continuation. A unit's
  load-transfer ratio reaches 1 only when every inner wheel of the unit is up: one axle group
  lifts earlier (at |LTR| about 0.98 on the nominal tractor, whose drive axle lifts before its
  front axle), so `LTR` is no lift-off indicator; these flags are.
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
from ..model import I_VX, TractorSemitrailer, TruckParams


REGIME_EXITS = ("wheel lift-off", "low speed", "reversing")
"""The regime exits by bit of `RegimeExits.code`: bit 0 (1) lift-off, bit 1 (2) low speed,
bit 2 (4) reversing."""


class RegimeExits(eqx.Module):
    """The first time [s] a run left the model's regime, `inf` where it never did (NaN for a
    failed sample of an ensemble): `lift_off` per tyre station (`axles.station_names()`),
    `low_speed` and `reversing`. Leading batch axes as the trajectory's."""

    lift_off: Float[AnyArray, "*batch stations"]
    low_speed: Float[AnyArray, "*batch"]
    reversing: Float[AnyArray, "*batch"]

    @property
    def code(self) -> Int[AnyArray, "*batch"]:
        """Bits of `REGIME_EXITS`: 0 when the run stayed in the regime throughout."""
        lifted = jnp.any(jnp.isfinite(self.lift_off), axis=-1)
        return (lifted.astype(jnp.int32) + 2 * jnp.isfinite(self.low_speed).astype(jnp.int32)
                + 4 * jnp.isfinite(self.reversing).astype(jnp.int32))

    def describe(self, params: TruckParams) -> list[str]:
        """One phrase per exit of a single run ("wheel lift-off: drive_R from 4.86 s, ..."),
        empty when it stayed in the regime. Host-side."""
        lift = np.asarray(self.lift_off, float)
        if lift.ndim != 1:
            raise ValueError("RegimeExits.describe takes a single run (no batch axes)")
        out = []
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
        """JSON-ready: {"lift_off_s": {station: first time}, "low_speed_s", "reversing_s"}
        of a single run, None where never."""
        f = lambda v: float(v) if np.isfinite(float(v)) else None  # noqa: E731
        return {"lift_off_s": {n: f(v) for n, v in zip(params.axles.station_names(),
                                                      np.asarray(self.lift_off, float))
                               if np.isfinite(v)},
                "low_speed_s": f(self.low_speed), "reversing_s": f(self.reversing)}


def _first(t, flag, axis):
    return jnp.min(jnp.where(flag, t, jnp.inf), axis=axis)


def regime_exits(traj, params: TruckParams | None, model: TractorSemitrailer | None = None
                 ) -> RegimeExits:
    """The `RegimeExits` of a trajectory simulated with `params`: from its outputs when it has
    them (any batch axes), else from `model.regime_flags` at every saved time (one run;
    traceable, so `jax.vmap` it over a batch)."""
    model = TractorSemitrailer() if model is None else model
    if traj.outputs is not None:
        lift, low = traj.outputs.lift_off > 0.5, traj.outputs.low_speed > 0.5
    elif traj.x.ndim == 2 and params is not None:
        lift, low = jax.vmap(model.regime_flags, in_axes=(0, 0, None))(traj.x, traj.u, params)
    else:
        raise ValueError("regime_exits of a run without outputs needs its parameter set, and "
                         "of a batch without outputs jax.vmap: one run at a time")
    t = jnp.asarray(traj.t)
    return RegimeExits(lift_off=_first(t[..., None], lift, -2), low_speed=_first(t, low, -1),
                       reversing=_first(t, traj.x[..., I_VX] < 0, -1))
