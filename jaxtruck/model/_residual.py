"""A learned residual beside the physics (the hybrid model): generalised forces
added to the 8 equations of motion of `model.TractorSemitrailer` (`ResidualForces`, generic),
or a learned tyre law that reaches them the same way: an MLP correction of the lateral force
(`TyreResidual`) or a learned saturation curve in the similarity form (`SaturationResidual`,
the one that generalises to held-out runs on saturating tyres).

`ResidualForces` maps the state and input to 8 generalised forces on the generalised speeds
(v_x, v_y [N]; roll, pitch, yaw of the tractor, then of the trailer [N m]) that
`TractorSemitrailer(learned=...)` adds to the forcing f_u of M_u u' = f_u (docs/model.md §6.1,
§6.6), so the residual acts through the same mass matrix as every physical force. Any Equinox module
with the call signature `(x, u) -> (8,)` works; this one is a small `eqx.nn.MLP` on a
physically chosen, scaled feature vector:

- features: lateral speed, the four roll and yaw rates, both roll angles, the articulation
  angle, every tyre station's slip angle and the steering angle, each divided by a typical
  magnitude (`FEATURE_SCALE`) so that the network sees numbers of order one; absolute
  position and heading are left out (the physics does not depend on them, and a residual that
  did would not generalise to another road);
- output: the network's 8 values times `force_scale` (default 1e4 N and 1e4 N m);
- the last layer starts at zero, so an untrained hybrid is the physics exactly.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._types import AnyArray, Float, Inputs, State
from ._state import I_VY, SL_ALPHA, SL_ANGLES, SL_RATES
from ._tyres import AbstractTyreModel, LinearTyre


FEATURE_SCALE = {"vy": 1.0, "rate": 0.3, "roll": 0.05, "articulation": 0.2, "alpha": 0.05,
                 "delta_f": 0.05}
"""Typical magnitudes [m/s, rad/s, rad, rad, rad, rad] the features are divided by."""


def _zero_last_layer(net: eqx.nn.MLP) -> eqx.nn.MLP:
    """`net` with its last layer's weight and bias zero: its output is 0 until trained."""
    last = net.layers[-1]
    return eqx.tree_at(lambda n: (n.layers[-1].weight, n.layers[-1].bias), net,
                       (jnp.zeros_like(last.weight), jnp.zeros_like(jnp.asarray(last.bias))))


def features(x: State, u: Inputs) -> Float[AnyArray, " features"]:
    """The residual's scaled inputs (see the module docstring) of one state `x` and input `u`:
    `(9 + n_stations,)`."""
    rates, angles = x[SL_RATES], x[SL_ANGLES]
    s = FEATURE_SCALE
    return jnp.concatenate([
        x[I_VY][None] / s["vy"],
        jnp.stack([rates[0], rates[2], rates[3], rates[5]]) / s["rate"],
        jnp.stack([angles[0], angles[3]]) / s["roll"],
        (angles[2] - angles[5])[None] / s["articulation"],
        x[SL_ALPHA] / s["alpha"],
        u[:1] / s["delta_f"],
    ])


class ResidualForces(eqx.Module):
    """Generalised forces `(8,)` = `force_scale * net(features(x, u))`."""

    net: eqx.nn.MLP
    force_scale: Float[AnyArray, " 8"] = eqx.field(converter=jnp.asarray)  # [N, N, N m x 6]

    @classmethod
    def mlp(cls, key, *, n_stations: int = 6, width: int = 16, depth: int = 2,
            force_scale=(1e4,) * 8) -> "ResidualForces":
        """An MLP residual (tanh, `depth` hidden layers of `width`) for a truck with
        `n_stations` tyre stations (6 for the three-group nominal truck), last layer zero."""
        net = eqx.nn.MLP(9 + n_stations, 8, width, depth, activation=jax.nn.tanh, key=key)
        return cls(_zero_last_layer(net), np.asarray(force_scale, float))

    def __call__(self, x: State, u: Inputs) -> Float[AnyArray, " 8"]:
        f = jnp.asarray(features(x, u))
        return (self.force_scale * self.net(f.astype(self.force_scale.dtype))).astype(x.dtype)


class TyreResidual(AbstractTyreModel):
    """A learned correction of the tyres' lateral force, seated where the physics is wrong
    when tyres saturate: F_y = F_y,base + `force_scale * net(alpha / 0.05, F_z / fz_scale)`
    per station, one network shared by every station. The correction enters the equations of
    motion as a generalised force through each station's partial velocities, exactly as the
    physical tyre force does, so it generalises across manoeuvres wherever the physics of the
    force's *seat* holds (a force that depends on the slip and the load only). `base` gives
    the slip relaxation and the longitudinal force. Last layer zero: untrained, it is `base`."""

    base: AbstractTyreModel
    net: eqx.nn.MLP
    force_scale: float = eqx.field(static=True, default=1e4)  # [N]
    fz_scale: float = eqx.field(static=True, default=3e4)  # [N]

    @classmethod
    def mlp(cls, key, *, base: AbstractTyreModel | None = None, width: int = 16,
            depth: int = 2) -> "TyreResidual":
        net = eqx.nn.MLP(2, "scalar", width, depth, activation=jax.nn.tanh, key=key)
        return cls(LinearTyre() if base is None else base, _zero_last_layer(net))

    def slip_rate(self, alpha, vx_n, vy_n, sigma, v_min):
        return self.base.slip_rate(alpha, vx_n, vy_n, sigma, v_min)

    def forces(self, alpha, kappa, fz, C_alpha, C_kappa, mu):
        fx, fy = self.base.forces(alpha, kappa, fz, C_alpha, C_kappa, mu)
        feats = jnp.stack([alpha / 0.05, fz / self.fz_scale], -1)
        dfy = jax.vmap(self.net)(feats.astype(self.net.layers[0].weight.dtype))
        return fx, fy + self.force_scale * dfy.astype(fy.dtype)


class SaturationResidual(AbstractTyreModel):
    """A learned saturation curve of the tyre force, in the normalised form of Pacejka's
    similarity method: per station, the linear force (F_x,lin, F_y,lin) of `base` is scaled by
    a learned gain s(u) of its friction utilisation u = |F_lin| / F_z (dimensionless),

        F = s(u) F_lin,    s(u) = 1 - sum_k w_k relu(1 - b_k / u),

    that is |F| / F_z = g(u) = u - sum_k w_k relu(u - b_k): a linear spline in u with slope 1
    below the first knot b_1 and a slope change -w_k at each fixed knot `knots` (b_k), one
    curve shared by every station. The direction of the force is the linear tyre's (the
    combined slip shares one curve, as on a friction circle); nothing here knows mu, the shape
    of the curve or where it bends: those are the weights `w` [-], fitted from the data (by
    Levenberg-Marquardt together with the cornering stiffnesses; few weights, so each gets a
    forward tangent). Below b_1 the tyre is exactly `base`, so the cornering stiffnesses keep
    their meaning (the curve cannot trade against C_alpha at small slip), and beyond the last
    knot the curve goes on with its last slope. `w = 0` (the start): exactly `base`. The gain
    is clamped at s >= 0 (a friction force never points against the slip), and F_z is floored
    at `fz_min` in u (a lifted wheel, F_z = 0, keeps finite gradients).

    Fit it with a small ridge (`fit(..., weight_decay=1e-2)`): the weights of knots that
    few samples reach are otherwise poorly determined, and they swing (docs/guide/hybrid.md).

    Why this form and not an MLP on the slip (`TyreResidual`): the tyre force is a function of
    slip and load that the similarity method normalises to one curve of u, and a spline with
    fixed knots and a ridge on its slope changes goes on straight where the data end instead
    of wherever a tanh network bends; with it the hybrid gains on held-out runs where the MLPs
    lost (docs/guide/hybrid.md, docs/design-notes.md)."""

    base: AbstractTyreModel
    w: Float[AnyArray, " knots"]  # [-] minus the slope changes of g(u) at the knots
    knots: tuple[float, ...] = eqx.field(static=True)  # (K,) [-] b_k, utilisations
    fz_min: float = eqx.field(static=True, default=1.0)  # [N] floor of F_z in u

    @classmethod
    def init(cls, *, base: AbstractTyreModel | None = None,
             knots=tuple(round(0.15 * k, 2) for k in range(1, 21))) -> "SaturationResidual":
        """Knots every 0.15 from 0.15 to 3.0 (20 weights), all zero."""
        knots = tuple(float(b) for b in knots)
        if not knots or min(knots) <= 0 or any(b >= c for b, c in zip(knots, knots[1:])):
            raise ValueError(f"SaturationResidual: knots must be positive, strictly "
                             f"increasing utilisations [-], got {knots}")
        return cls(LinearTyre() if base is None else base, jnp.zeros(len(knots)), knots)

    def slip_rate(self, alpha, vx_n, vy_n, sigma, v_min):
        return self.base.slip_rate(alpha, vx_n, vy_n, sigma, v_min)

    def gain(self, u):
        """s(u) [-] at utilisations `u` (any shape)."""
        u = jnp.maximum(u, 1e-9)[..., None]
        b = jnp.asarray(self.knots, self.w.dtype)
        return 1.0 - jnp.sum(self.w * jax.nn.relu(1.0 - b / u), -1)

    def forces(self, alpha, kappa, fz, C_alpha, C_kappa, mu):
        fx, fy = self.base.forces(alpha, kappa, fz, C_alpha, C_kappa, mu)
        u = jnp.sqrt(fx**2 + fy**2 + 1e-12) / jnp.maximum(fz, self.fz_min)
        # a friction force never points against the slip: s >= 0 whatever the weights
        s = jnp.maximum(self.gain(u), 0.0).astype(fx.dtype)
        return s * fx, s * fy
