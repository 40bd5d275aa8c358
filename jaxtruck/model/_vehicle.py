"""The 8-DOF tractor-semitrailer: mass matrix, forcing, vector field, implicit residual, outputs.

Equations of motion by Kane's method (docs/model.md §6.1), in two formulations that must agree to
round-off (tests check it):

* `mass_and_forcing` (production): each sprung body's share of M_u and f_u is computed in its own
  unsprung frame for both bodies at once (arrays over bodies and tyre stations, 3-vectors as
  tuples of components, `_kinematics.py`), seeing only its five generalised speeds, so no
  structural zero is ever multiplied. The vector field then solves
  M_u u' = f_u by block elimination: the two bodies' 3x3 rotational blocks are decoupled given the
  hitch acceleration, which leaves a 2x2 Schur complement.
* `mass_and_forcing_ad` (the statement of the physics and the test oracle): velocities of every
  point where a force acts, as plain world-frame functions of (q, u); partial velocities by
  `jax.jacfwd`, bias accelerations by a JVP along q', conservative forces as the gradient of one
  potential energy, dampers as the gradient of a Rayleigh dissipation function. Adding a body or a
  force element is declaring it there.
"""

from collections.abc import Callable
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from .._types import AnyArray, Bool, Float, Inputs, InputsLike, RealScalar, State, StateLike
from . import _forces as forces, _kane_ad, _kinematics as kin, _scalar
from ._layout import StationLayout
from ._params import TRACTOR, TRAILER, TruckParams
from ._state import I_VX, I_VY, SL_ALPHA, SL_ANGLES, SL_POS, SL_RATES, state_names
from ._tyres import AbstractTyreModel, LinearTyre, TyreStations, wheel_velocity


class Outputs(eqx.Module):
    """Model outputs at one instant (docs/model.md §2.3). Per-unit arrays are (tractor, trailer)."""

    Fz: Float[AnyArray, "*time stations"]  # normal load per tyre station [N]
    Fy: Float[AnyArray, "*time stations"]  # lateral tyre force per station, wheel axes [N]
    LTR: Float[AnyArray, "*time 2"]  # load-transfer ratio per unit [-], > 0 in a left turn
    ay: Float[AnyArray, "*time 2"]  # lateral acceleration of each unit's CoG [m/s^2]
    articulation: Float[AnyArray, "*time"]  # Gamma = yaw_t - yaw_s [rad]
    hitch_x: Float[AnyArray, "*time"]  # hitch ground position X_H [m]
    hitch_y: Float[AnyArray, "*time"]  # hitch ground position Y_H [m]
    lift_off: Float[AnyArray, "*time stations"]  # 1.0 where the normal load has reached zero
    low_speed: Float[AnyArray, "*time"]  # 1.0 when a wheel's speed is below v_min


def output_names(params: TruckParams) -> dict[str, tuple[str, ...]]:
    """Flat names of every output column, keyed by the `Outputs` field."""
    st = params.axles.station_names()
    return {"Fz": tuple(f"Fz_{s}" for s in st), "Fy": tuple(f"Fy_{s}" for s in st),
            "LTR": ("LTR_t", "LTR_s"), "ay": ("ay_t", "ay_s"), "articulation": ("articulation",),
            "hitch_x": ("hitch_x",), "hitch_y": ("hitch_y",),
            "lift_off": tuple(f"lift_off_{s}" for s in st), "low_speed": ("low_speed",)}


OUTPUT_UNITS = {"Fz": "N", "Fy": "N", "LTR": "-", "ay": "m/s^2", "articulation": "rad",
                "hitch_x": "m", "hitch_y": "m", "lift_off": "-", "low_speed": "-"}

# generalised-speed indices (into the 8-vector u) seen by each body
_BODY_SPEEDS = np.array([[0, 1, 2, 3, 4], [0, 1, 5, 6, 7]])


FORMS = ("arrays", "scalar")
"""The forms of `TractorSemitrailer.vector_field` (its `form`)."""


class _Eval(NamedTuple):
    """What one evaluation of the model computes, shared by the vector field, the outputs and
    the residual. Body quantities are arrays over (tractor, trailer); `M` holds the upper
    triangle of each body's 5x5 mass matrix in its speeds (vx, vy, droll, dpitch, dyaw), keyed
    by (k, l), `f` its forcing Q - h."""

    M: dict
    f: list
    cols: tuple
    a0: tuple
    pos_dot: Any
    alpha_dot: Any
    slip_mass: Any
    fz: Any
    fz_raw: Any
    fy: Any
    vx_n: Any
    yaw: Any
    x_G: Any
    lay: StationLayout


class TractorSemitrailer(eqx.Module):
    """The 8-DOF tractor-semitrailer of docs/model.md §1 with any number of axle groups per unit.

    **Arguments:**
    - `tyre`: the tyre model (default the paper's `LinearTyre`).
    - `v_min`: the slip-relaxation speed floor [m/s] (low-speed regularisation, see `LinearTyre`).
    - `v_sign`: the speed scale [m/s] of the smooth sign in the rolling resistance.
    - `learned`: optional learned generalised forces `(x, u) -> (8,)` [N, N, N m x 6] on the
      speeds (v_x, v_y, tractor roll, pitch, yaw, trailer roll, pitch, yaw), added to the
      forcing f_u (e.g. `residual.ResidualForces`; a hybrid model). `None`: physics only.
    - `form`: how `vector_field` is computed, the same equations to round-off: `"arrays"`
      (default) over arrays of the two bodies and of the tyre stations; `"scalar"` written
      out per body and per station (`jaxtruck.model._scalar`): faster for batched forward
      solves with `configure_host(fusion_emitters=True, multi_output_fusion=True)`, slower
      with the default settings and for derivatives, and longer to compile
      (`python benchmarks/bench_form.py` measures both).

    The state is the flat vector of `jaxtruck.state` (`state_names(params.axles)`), the input the
    vector `(delta_f [rad], kappa_left [-], kappa_right [-])`.
    """

    tyre: AbstractTyreModel = LinearTyre()
    v_min: float = eqx.field(static=True, default=1.0)
    v_sign: float = eqx.field(static=True, default=0.1)
    learned: Callable[[jax.Array, jax.Array], jax.Array] | None = None
    form: str = eqx.field(static=True, default="arrays")

    def __check_init__(self):
        if self.form not in FORMS:
            raise InputError(f"form must be one of {', '.join(FORMS)} (how the vector field is "
                             f"computed; no unit), got {self.form!r}")

    def state_names(self, params: TruckParams) -> tuple[str, ...]:
        return state_names(params.axles)

    # ------------------------------------------------------------ production evaluation
    def _evaluate(self, x, u, params: TruckParams) -> _Eval:
        ax = params.axles
        lay = StationLayout(ax)
        vx, vy = x[I_VX], x[I_VY]
        r6, a6 = x[SL_RATES], x[SL_ANGLES]
        droll, dpitch, dyaw = r6[0::3], r6[1::3], r6[2::3]  # (tractor, trailer)
        roll, pitch, yaw = a6[0::3], a6[1::3], a6[2::3]
        alpha = x[SL_ALPHA]
        t, s = params.tractor, params.trailer
        body = lambda name: jnp.stack([getattr(t, name), getattr(s, name)])
        m, x_G, hz = body("m"), body("x_G"), body("h") - params.h_H

        # every angle's cosine and sine, computed once (`kin.store`: otherwise XLA
        # recomputes them inside each of the ~30 fusions that use them)
        ang = jnp.concatenate([roll, pitch, yaw, jnp.stack([yaw[0] - yaw[1], u[0]])])
        cos, sin = kin.store(jnp.cos(ang), jnp.sin(ang))
        cf, ct, cy = cos[0:2], cos[2:4], cos[4:6]
        sf, st, sy = sin[0:2], sin[2:4], sin[4:6]
        cos_art, sin_art, cos_d, sin_d = cos[6], sin[6], cos[7], sin[7]

        # --- kinematics of both bodies in their unit frames (docs/model.md §4.2, §4.3, §6.2)
        fr = kin.UnitFrames(cf, sf, ct, st, droll, dpitch, dyaw)
        c_vx, c_vy = kin.hitch_partials(cos_art, sin_art)
        vH = kin.vadd(kin.scale(vx, c_vx), kin.scale(vy, c_vy))
        rG = kin.store(*kin.matvec(fr.R, (x_G, 0.0, hz)))
        # partial velocities of the CoG and partial angular velocities, speeds k = 0..4
        cols = (c_vx, c_vy) + tuple(kin.cross(e, rG) for e in fr.axes)
        inertia = ((body("Ixx"), 0.0, -body("Ixz")), (0.0, body("Iyy"), 0.0),
                   (-body("Ixz"), 0.0, body("Izz")))
        IE = kin.matmul(kin.matmul(fr.R, inertia), kin.transpose(fr.R))
        i00, i01, i02, i11, i12, i22 = kin.store(IE[0][0], IE[0][1], IE[0][2], IE[1][1],
                                                    IE[1][2], IE[2][2])
        IE = ((i00, i01, i02), (i01, i11, i12), (i02, i12, i22))  # symmetric
        IE_axes = [kin.matvec(IE, e) for e in fr.axes]
        M = {}
        for k in range(5):
            for l in range(k, 5):
                M[k, l] = kin.mul(m, kin.dot(cols[k], cols[l]))
                if k >= 2:
                    M[k, l] = kin.add(M[k, l], kin.dot(fr.axes[k - 2], IE_axes[l - 2]))
        # bias accelerations (docs/model.md §6.1): a0 of the CoG, tau0 of the rotation
        w = fr.omega
        a0 = kin.vadd(kin.scale(dyaw[0], (kin.neg(vH[1]), vH[0], 0.0)),
                      kin.cross(fr.omega_dot0, rG), kin.cross(w, kin.cross(w, rG)))
        a0 = kin.store(*a0)
        tau0 = kin.store(*kin.vadd(kin.matvec(IE, fr.omega_dot0),
                                      kin.cross(w, kin.matvec(IE, w))))
        # --- stations: suspension (docs/model.md §5.2)
        xn, sn = jnp.repeat(ax.x, 2), lay.side
        wn, trk = jnp.repeat(ax.w, 2), jnp.repeat(ax.b, 2)
        dz, l_roll, l_pitch = forces.suspension_deflection(
            xn, sn, wn, lay.spread(cf), lay.spread(sf), lay.spread(ct), lay.spread(st))
        dz_rate = l_roll * lay.spread(droll) + l_pitch * lay.spread(dpitch)
        F0 = params.static_preloads()
        Fs, = kin.store(forces.suspension_force(F0, jnp.repeat(ax.k, 2), jnp.repeat(ax.c, 2),
                                                   dz, dz_rate))

        # --- tyres (docs/model.md §5.5)
        cd = 1.0 + lay.steered * (cos_d - 1.0)  # cos and sin of each wheel's steering angle
        sd = lay.steered * sin_d
        kappa = lay.drive_left * u[1] + lay.drive_right * u[2]
        dyaw_n = lay.spread(dyaw)
        vQx = lay.spread(vH[0]) - dyaw_n * sn * trk / 2
        vQy = lay.spread(vH[1]) + dyaw_n * xn
        vx_n, vy_n = kin.store(*wheel_velocity(vQx, vQy, cd, sd))
        sigma = jnp.repeat(ax.sigma, 2)
        alpha_dot = self.tyre.slip_rate(alpha, vx_n, vy_n, sigma, self.v_min)
        C_alpha, C_kappa = jnp.repeat(ax.C_alpha, 2), jnp.repeat(ax.C_kappa, 2)
        stations = TyreStations(C_alpha, C_kappa, params.mu, F0,
                                jnp.repeat(jnp.asarray(ax.n_tyres, F0.dtype), 2))
        # the axle's lateral force for the load transfer is the linear C_alpha alpha (docs/model.md
        # §5.7): the loads then do not depend on themselves through a saturating tyre (no
        # algebraic loop); with `LinearTyre(saturate=True)` this is the unsaturated force. A
        # model with `refine_load_transfer` (the saturating tyres) takes one fixed-point step:
        # the loads again from its own forces at the first loads.
        Fy_axle = jnp.repeat((C_alpha * alpha * cd).reshape(-1, 2).sum(-1), 2)
        arb_roll = jnp.repeat(ax.k_arb * lay.spread_axles(roll), 2)
        loads = lambda fy_axle: forces.normal_loads(F0, Fs - F0, sn, wn, trk, arb_roll,
                                                    params.h_H, fy_axle)
        fz, fz_raw, lift = loads(Fy_axle)
        if self.tyre.refine_load_transfer:
            fy = self.tyre.station_lateral_forces(alpha, kappa, fz, stations)
            fz, fz_raw, lift = loads(jnp.repeat((cd * fy).reshape(-1, 2).sum(-1), 2))
        fz, = kin.store(fz)
        fx, fy = self.tyre.station_forces(alpha, kappa, fz, stations)
        fx = fx + forces.rolling_resistance(params.c1, params.c2, vx_n, fz, self.v_sign)
        FxU, FyU = cd * fx - sd * fy, sd * fx + cd * fy
        Mz_tyre = lay.sum(xn * FyU - sn * trk / 2 * FxU)

        # --- aerodynamic drag on each sprung body (docs/model.md §5.6)
        r_a = kin.matvec(fr.R, (body("x_a"), 0.0, body("h_a") - params.h_H))
        Fa = forces.aero_drag(params.rho, body("cdA"), vH[0] + kin.cross(w, r_a)[0])
        M_a = kin.cross(r_a, (Fa, 0.0, 0.0))  # moment about H

        # --- generalised forces per body and speed, f = Q - h
        F_lin = (lay.sum(FxU) + Fa, lay.sum(FyU), 0.0)
        q_roll, q_pitch = forces.gravity(m, params.g, x_G, hz, cf, sf, ct, st)
        k_arb = jnp.sum(lay.S_axle * ax.k_arb, -1)  # per body
        q_roll = (q_roll + lay.sum(Fs * l_roll + forces.lift_moment(sn, trk, lift))
                  + forces.anti_roll(k_arb, roll)
                  + forces.fifth_wheel(params.fifth_wheel.k5, params.fifth_wheel.c5, roll, droll))
        q_direct = (q_roll, q_pitch + lay.sum(Fs * l_pitch), Mz_tyre)
        f = [kin.dot(cols[k], F_lin) - kin.mul(m, kin.dot(cols[k], a0)) for k in (0, 1)]
        f += [kin.dot(e, M_a) + q - kin.dot(e, tau0) - kin.mul(m, kin.dot(c, a0))
              for e, q, c in zip(fr.axes, q_direct, cols[2:])]
        if self.learned is not None:
            # learned generalised forces: v_x, v_y (their equations sum both bodies' rows:
            # added to the tractor's), then each body's roll, pitch, yaw
            q = self.learned(x, u)
            zero = jnp.zeros((), q.dtype)
            f = [f[0] + jnp.stack([q[0], zero]), f[1] + jnp.stack([q[1], zero])] + [
                f[2 + i] + jnp.stack([q[2 + i], q[5 + i]]) for i in range(3)]

        pos_dot = kin.cog_ground_velocity(vx, vy, cy, sy, dyaw, x_G)
        return _Eval(M=M, f=f, cols=cols, a0=a0, pos_dot=pos_dot, alpha_dot=alpha_dot,
                     slip_mass=sigma / jnp.maximum(vx_n, self.v_min), fz=fz, fz_raw=fz_raw,
                     fy=fy, vx_n=vx_n, yaw=yaw, x_G=x_G, lay=lay)

    @staticmethod
    def _solve(ev):
        """u' by block elimination (M_u is SPD): each body's 3x3 rotational block is solved
        given the hitch acceleration, which leaves a 2x2 Schur complement for (vx', vy')."""
        M, f = ev.M, ev.f
        B, DinvB, Dinvf = kin.eliminate_rotations(M, f)
        bsum = lambda v: v[0] + v[1]  # over the two bodies
        S = {(j, l): bsum(M[min(j, l), max(j, l)]
                          - kin.add(*(kin.mul(B[i][j], DinvB[i][l]) for i in range(3))))
             for j in (0, 1) for l in (0, 1)}
        g = [bsum(f[j] - kin.add(*(kin.mul(B[i][j], Dinvf[i]) for i in range(3)))) for j in (0, 1)]
        det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        a = ((S[1, 1] * g[0] - S[0, 1] * g[1]) / det, (S[0, 0] * g[1] - S[1, 0] * g[0]) / det)
        r = [Dinvf[i] - DinvB[i][0] * a[0] - DinvB[i][1] * a[1] for i in range(3)]
        return a, r  # hitch accelerations; (roll, pitch, yaw) accelerations over the bodies

    # ------------------------------------------------------------ public API
    def mass_and_forcing(self, x: State, u: Inputs, params: TruckParams
                         ) -> tuple[Float[AnyArray, "8 8"], Float[AnyArray, " 8"]]:
        """(M_u, f_u): the 8x8 mass matrix and forcing of the generalised speeds
        (vx, vy, rates of tractor, rates of trailer), docs/model.md §6.1 (production form, §6.2)."""
        return self._assemble(self._evaluate(x, u, params), x.dtype)

    @staticmethod
    def _assemble(ev, dtype):
        full = lambda v: jnp.broadcast_to(jnp.asarray(v, dtype), (2,))
        Mb = jnp.stack([jnp.stack([full(ev.M[min(k, l), max(k, l)]) for l in range(5)], -1)
                        for k in range(5)], -2)  # (2, 5, 5)
        fb = jnp.stack([full(v) for v in ev.f], -1)  # (2, 5)
        M = jnp.zeros((8, 8), dtype)
        f = jnp.zeros(8, dtype)
        for b in (TRACTOR, TRAILER):
            idx = _BODY_SPEEDS[b]
            M = M.at[np.ix_(idx, idx)].add(Mb[b])
            f = f.at[idx].add(fb[b])
        return M, f

    def vector_field(self, t: RealScalar, x: State, u: Inputs, params: TruckParams) -> State:
        """x' = f(x, u) with the state layout of `jaxtruck.state`. `t` is unused (autonomous)."""
        if self.form == "scalar":
            return _scalar.vector_field(self, x, u, params)
        ev = self._evaluate(x, u, params)
        a, r = self._solve(ev)
        return jnp.concatenate([jnp.stack(a), ev.pos_dot, jnp.stack(r, -1).reshape(6),
                                x[SL_RATES], ev.alpha_dot])

    def implicit_form(self, x: State, u: Inputs, params: TruckParams
                      ) -> tuple[Float[AnyArray, "states states"], State]:
        """(M, f) of the paper's implicit form M x' = f (docs/model.md §6.5), n x n and n, from
        one evaluation of the model."""
        ev = self._evaluate(x, u, params)
        M_u, f_u = self._assemble(ev, x.dtype)
        f = jnp.concatenate([f_u[:2], ev.pos_dot, f_u[2:], x[SL_RATES],
                             ev.slip_mass * ev.alpha_dot])
        return self._full_mass(M_u, ev, x), f

    def mass_matrix(self, x: State, u: Inputs, params: TruckParams
                    ) -> Float[AnyArray, "states states"]:
        """M of the paper's implicit form (docs/model.md §6.5), n x n. It depends on the steering
        input too, through the wheel speeds sigma / v_x,n of the steered tyres."""
        ev = self._evaluate(x, u, params)
        return self._full_mass(self._assemble(ev, x.dtype)[0], ev, x)

    def _full_mass(self, M_u, ev, x):
        n = x.shape[0]
        speeds = np.array([I_VX, I_VY, *range(SL_RATES.start, SL_RATES.stop)])
        diag = jnp.ones(n, x.dtype).at[SL_ALPHA].set(ev.slip_mass)
        return jnp.diag(diag).at[np.ix_(speeds, speeds)].set(M_u)

    def residual(self, t: RealScalar, x: State, xdot: State, u: Inputs,
                 params: TruckParams) -> State:
        """The paper's implicit residual F(x, x', u, p, t) = M x' - f(x, u, p, t)
        (docs/model.md §6.5; M depends on x, p and the steering, see `mass_matrix`): zero exactly
        when x' is the vector field."""
        M, f = self.implicit_form(x, u, params)
        return M @ xdot - f

    def outputs(self, x: State, u: Inputs, params: TruckParams) -> Outputs:
        """Normal loads, LTR, lateral accelerations, articulation, hitch position, lift-off."""
        ev = self._evaluate(x, u, params)
        a, r = self._solve(ev)
        lay = ev.lay
        wdot = (a[0], a[1], *r)  # per body, its five speeds
        ay = kin.add(*(kin.mul(c[1], wd) for c, wd in zip(ev.cols, wdot)), ev.a0[1])
        ay = jnp.broadcast_to(ay, (2,))
        ltr = lay.sum(-lay.side * ev.fz) / lay.sum(ev.fz)
        hx, hy = kin.hitch_position(x[SL_POS], ev.yaw, ev.x_G)
        return Outputs(Fz=ev.fz, Fy=ev.fy, LTR=ltr, ay=ay, articulation=ev.yaw[0] - ev.yaw[1],
                       hitch_x=hx, hitch_y=hy, lift_off=(ev.fz_raw <= 0).astype(x.dtype),
                       low_speed=jnp.any(ev.vx_n < self.v_min).astype(x.dtype))

    def regime_flags(self, x: State, u: Inputs, params: TruckParams
                     ) -> tuple[Bool[AnyArray, " stations"], Bool[AnyArray, ""]]:
        """Where the state lies outside the regime the model is made for: per tyre station,
        whether its normal load has reached zero (the wheel has lifted off: the contact
        cannot pull, and the linear tyre and the normal-load equations no longer hold), and
        whether a wheel's longitudinal speed is below `v_min` (the tyre's low-speed floor).
        The same flags as `outputs`' `lift_off` and `low_speed`, without the accelerations."""
        ev = self._evaluate(x, u, params)
        return ev.fz_raw <= 0, jnp.any(ev.vx_n < self.v_min)

    # ------------------------------------------------------------ the AD statement (oracle)
    def mass_and_forcing_ad(self, x: State, u: Inputs, params: TruckParams
                            ) -> tuple[Float[AnyArray, "8 8"], Float[AnyArray, " 8"]]:
        """(M_u, f_u) by Kane's method with automatic differentiation (docs/model.md §6.3): the
        statement of the physics that the production form is checked against (see
        `jaxtruck.model._kane_ad`)."""
        return _kane_ad.mass_and_forcing_ad(self, x, u, params)


def rhs(x: StateLike, inputs: InputsLike, params: TruckParams) -> State:
    """Flat entry point: x' = f(x, inputs) for the default `TractorSemitrailer()`.

    `x` in the order of `jaxtruck.STATE_NAMES` (or `state_names(params.axles)`), `inputs` =
    `(delta_f [rad], kappa_left [-], kappa_right [-])`.
    """
    return TractorSemitrailer().vector_field(0.0, jnp.asarray(x), jnp.asarray(inputs), params)

