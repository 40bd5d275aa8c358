"""The paper's remark on x_t against y_t (its section V-A) as a grid: peak sensitivities of
ramp-steer runs over speeds and final steering angles, all grid points as one vmapped batch."""

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import AnyArray, Bool, Float
from ..model import TractorSemitrailer, TruckParams
from ..sim import SolveConfig, ramp_steer, simulate
from ..sim._config import solve_config
from ._sensitivity import SOLVE, _jacfwd, _parametrise, signal_names


class Sweep(eqx.Module):
    """`peak` `(len(speeds), len(steer), len(signals))`: the peak of |p d signal / d p| on
    `ramp-steer` at each speed [km/h] and final steering angle [deg], for the parameter
    `parameter`; `lift_off` where a wheel of the nominal run lifted off (the model is
    non-smooth there and the vehicle near rollover)."""

    speeds_kmh: Float[AnyArray, " speeds"]
    steer_deg: Float[AnyArray, " steer"]
    peak: Float[AnyArray, "speeds steer signals"]
    lift_off: Bool[AnyArray, "speeds steer"]
    parameter: str = eqx.field(static=True)
    signals: tuple[str, ...] = eqx.field(static=True)

    def ratio(self, num: str = "x_t", den: str = "y_t") -> Float[AnyArray, "speeds steer"]:
        """peak(num) / peak(den) over the grid."""
        return (self.peak[..., self.signals.index(num)]
                / self.peak[..., self.signals.index(den)])


@eqx.filter_jit
def _sweep(model, template, params, parameter, idx, solve, v, d):
    """Peak |p d signal/dp| (signals `idx`) and the lift-off flag of ramp-steer runs at the
    speeds `v` [m/s] and final steering angles `d` [rad], vmapped over the grid points."""
    def point(v, d):
        sc = eqx.tree_at(lambda s: (s.speed, s.controller.steer.value, s.controller.target.value),
                         template, (v, d, v))
        _, raw, theta0 = _jacfwd(model, sc, sc.controller, params, (parameter,), solve,
                                 throw=False)
        peak = jnp.max(jnp.abs(theta0[0] * raw[0][:, np.array(idx)]), axis=0)
        traj = simulate(model, sc, params, solve=solve, validate=False, throw=False)
        assert traj.outputs is not None  # (simulate with outputs)
        return peak, jnp.any(traj.outputs.lift_off > 0) | ~traj.success

    return jax.vmap(point)(v, d)


def speed_steer_sweep(params: TruckParams, speeds_kmh: Sequence[float],
                      steer_deg: Sequence[float], parameter: str = "axles.trailer.C_alpha",
                      signals: Sequence[str] = ("x_t", "y_t", "x_s", "y_s"), *,
                      model=None, solve: SolveConfig | None = None, **legacy) -> Sweep:
    """The paper's remark (its section V-A) that x_t is more sensitive than y_t to the trailer
    cornering stiffness at 50 km/h, and the opposite at lower speed and larger steering, as a
    grid: `ramp-steer` (5 s ramp to the final steering angle) at every speed and final angle,
    all grid points as one vmapped batch (jacfwd as in `sensitivities`, and a nominal solve
    for the lift-off flag). A grid point whose solve fails is flagged in `lift_off` and leaves
    the others unchanged."""
    params.validate()
    model = TractorSemitrailer() if model is None else model
    solve = solve_config(solve, "speed_steer_sweep", legacy, default=SOLVE)
    names, _ = signal_names(model, ramp_steer(), params)
    signals = tuple(signals)
    idx = tuple(names.index(s) for s in signals)  # static
    _parametrise(params, (parameter,))  # name errors before any solve
    template = ramp_steer()
    v, d = np.meshgrid(np.asarray(speeds_kmh, float) / 3.6,
                       np.radians(np.asarray(steer_deg, float)), indexing="ij")

    peak, lifted = _sweep(model, template, params, parameter, idx, solve,
                          jnp.asarray(v.ravel()), jnp.asarray(d.ravel()))
    shape = v.shape
    return Sweep(speeds_kmh=jnp.asarray(speeds_kmh, float), steer_deg=jnp.asarray(steer_deg, float),
                 peak=peak.reshape(*shape, len(signals)), lift_off=lifted.reshape(shape),
                 parameter=parameter, signals=signals)
