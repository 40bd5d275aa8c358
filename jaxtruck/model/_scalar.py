"""The vector field in scalar form: the production model written out per body and per tyre
station, every intermediate one number per sample.

`TractorSemitrailer._evaluate` computes each body's share of the equations for both bodies at
once, as arrays over (tractor, trailer) and over the tyre stations; under `vmap` those become
`(batch, 2)` and `(batch, stations)` arrays, with stacks and sums over stations between them.
Here the same equations are written with the bodies and the stations as Python loops
(unrolled while tracing), so a vmapped evaluation has only `(batch,)` intermediates. The
kinematic helpers (`_kinematics.py`: 3-vectors as tuples, structural zeros and ones folded)
are the same, and the two forms agree to round-off (`tests/test_scalar_form.py`). Only the
trigonometric terms are stored (`kin.store`).

Whether XLA fuses this form better depends on its settings: with multi-output fusion and the
MLIR emitters it runs batched forward solves faster than the array form, with the settings of
`configure_host` slower (`python benchmarks/bench_form.py`). Only the vector field is written
this way: the outputs, the mass matrix and the implicit form come from `_evaluate`.
"""
import jax.numpy as jnp
import numpy as np

from . import _forces as forces, _kinematics as kin
from ._params import TRACTOR, TRAILER, TruckParams
from ._state import I_VX, I_VY, SL_ALPHA, SL_ANGLES, SL_RATES
from ._tyres import TyreStations, wheel_velocity


def _station_tyre(tyre, i: int):
    """The tyre model of station `i` (a `GroupTyres` holds one per group of stations)."""
    models = getattr(tyre, "models", None)
    return tyre if models is None else models[tyre.station_model[i]]


class _Body:
    """One sprung body's kinematics in its unit frame (docs/model.md §4.2, §4.3, §6.2): its
    partial velocities `cols` (speeds vx, vy, droll, dpitch, dyaw), the upper triangle of its
    5 x 5 mass matrix `M`, the bias accelerations `a0` and `tau0`, and its trig terms."""

    def __init__(self, b, x, params: TruckParams, art_cs, trig):
        body = params.tractor if b == TRACTOR else params.trailer
        r, a = x[SL_RATES][3 * b:3 * b + 3], x[SL_ANGLES][3 * b:3 * b + 3]
        self.droll, self.dpitch, self.dyaw = r[0], r[1], r[2]
        self.roll, self.yaw = a[0], a[2]
        self.m, self.x_G, self.hz = body.m, body.x_G, body.h - params.h_H
        self.cf, self.sf, self.ct, self.st = trig
        self.fr = fr = kin.UnitFrames(self.cf, self.sf, self.ct, self.st, *r)
        if b == TRACTOR:  # hitch partial velocities: the tractor's own axes
            c_vx, c_vy = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
        else:  # the tractor's axes seen from the trailer, rotated by the articulation
            c, s = art_cs
            c_vx, c_vy = (c, s, 0.0), (-s, c, 0.0)
        vx, vy = x[I_VX], x[I_VY]
        self.vH = kin.vadd(kin.scale(vx, c_vx), kin.scale(vy, c_vy))
        rG = kin.matvec(fr.R, (self.x_G, 0.0, self.hz))
        self.cols = (c_vx, c_vy) + tuple(kin.cross(e, rG) for e in fr.axes)
        inertia = ((body.Ixx, 0.0, -body.Ixz), (0.0, body.Iyy, 0.0), (-body.Ixz, 0.0, body.Izz))
        IE = kin.matmul(kin.matmul(fr.R, inertia), kin.transpose(fr.R))
        IE_axes = [kin.matvec(IE, e) for e in fr.axes]
        self.M = {}
        for k in range(5):
            for l in range(k, 5):
                self.M[k, l] = kin.mul(self.m, kin.dot(self.cols[k], self.cols[l]))
                if k >= 2:
                    self.M[k, l] = kin.add(self.M[k, l], kin.dot(fr.axes[k - 2], IE_axes[l - 2]))
        w = fr.omega
        dyaw_t = x[SL_RATES][2]  # the tractor's yaw rate turns the hitch velocity for both
        self.a0 = kin.vadd(kin.scale(dyaw_t, (kin.neg(self.vH[1]), self.vH[0], 0.0)),
                           kin.cross(fr.omega_dot0, rG), kin.cross(w, kin.cross(w, rG)))
        self.tau0 = kin.vadd(kin.matvec(IE, fr.omega_dot0), kin.cross(w, kin.matvec(IE, w)))
        # aerodynamic drag (docs/model.md §5.6), its moment about H
        r_a = kin.matvec(fr.R, (body.x_a, 0.0, body.h_a - params.h_H))
        Fa = forces.aero_drag(params.rho, body.cdA, self.vH[0] + kin.cross(w, r_a)[0])
        self.Fa, self.M_a = Fa, kin.cross(r_a, (Fa, 0.0, 0.0))


def _station(model, x, u, params: TruckParams, bodies, g: int, j: int, F0, steer) -> dict:
    """Station j (0 left, 1 right) of axle group g: its suspension (docs/model.md §5.2), wheel
    velocity and slip inputs (§5.5), as a dict of per-sample values; `steer` is the cosine
    and sine of the steering angle."""
    ax = params.axles
    i, side = 2 * g + j, (1.0, -1.0)[j]
    bd = bodies[int(np.asarray(ax.unit)[g])]
    dz, l_roll, l_pitch = forces.suspension_deflection(ax.x[g], side, ax.w[g], bd.cf, bd.sf,
                                                       bd.ct, bd.st)
    Fs = forces.suspension_force(F0[i], ax.k[g], ax.c[g], dz,
                                 l_roll * bd.droll + l_pitch * bd.dpitch)
    cd, sd = steer if np.asarray(ax.steered)[g] else (1.0, 0.0)
    kappa = u[1 + j] if np.asarray(ax.driven)[g] else 0.0
    vQx = bd.vH[0] - bd.dyaw * side * ax.b[g] / 2
    vQy = bd.vH[1] + bd.dyaw * ax.x[g]
    vx_n, vy_n = wheel_velocity(vQx, vQy, cd, sd)
    return dict(g=g, side=side, Fs=Fs, l_roll=l_roll, l_pitch=l_pitch, cd=cd, sd=sd,
                kappa=kappa, vx_n=vx_n, vy_n=vy_n, alpha=x[SL_ALPHA][i],
                tyre=_station_tyre(model.tyre, i),
                stations=TyreStations(ax.C_alpha[g], ax.C_kappa[g], params.mu, F0[i],
                                      jnp.asarray(ax.n_tyres[g], F0.dtype)))


def _normal_loads(params: TruckParams, st, bodies, F0, fy_axle) -> list:
    """Per station (F_z, lift-off deficit d) from each axle group's lateral force `fy_axle`
    (docs/model.md §5.7, as `forces.normal_loads`)."""
    ax = params.axles
    unit = np.asarray(ax.unit)
    out = []
    for g in range(ax.n):
        dF = [st[2 * g + j]["Fs"] - F0[2 * g + j] for j in (0, 1)]
        sym, anti = 0.5 * (dF[0] + dF[1]), 0.5 * (dF[0] - dF[1])
        arb = ax.k_arb[g] * bodies[unit[g]].roll
        raw = [F0[2 * g + j] + sym + side * (ax.w[g] / ax.b[g]) * anti
               - side * (arb + params.h_H * fy_axle[g]) / ax.b[g]
               for j, side in enumerate((1.0, -1.0))]
        d = [jnp.maximum(-r, 0.0) for r in raw]
        out += [(jnp.maximum(raw[0] + d[0] - d[1], 0.0), d[0]),
                (jnp.maximum(raw[1] + d[1] - d[0], 0.0), d[1])]
    return out


def _stations(model, x, u, params: TruckParams, bodies):
    """Every tyre station (left before right per axle group): the slip rates and, per body,
    the sums the generalised forces need: (F_x, F_y, M_z, roll moment, pitch moment)."""
    ax = params.axles
    F0 = params.static_preloads()
    steer = (jnp.cos(u[0]), jnp.sin(u[0]))
    st = [_station(model, x, u, params, bodies, g, j, F0, steer)
          for g in range(ax.n) for j in (0, 1)]
    alpha_dot = [s["tyre"].slip_rate(s["alpha"], s["vx_n"], s["vy_n"], ax.sigma[s["g"]],
                                     model.v_min) for s in st]
    # the load transfer from the linear C_alpha alpha (no algebraic loop), refined once from
    # the tyres' own lateral forces for the saturating models (as `_evaluate`)
    pair = lambda v: [v[2 * g] + v[2 * g + 1] for g in range(ax.n)]  # noqa: E731
    fz_d = _normal_loads(params, st, bodies, F0, pair(
        [ax.C_alpha[s["g"]] * s["alpha"] * s["cd"] for s in st]))
    if model.tyre.refine_load_transfer:
        fy = [s["tyre"].station_lateral_forces(s["alpha"], s["kappa"], fz, s["stations"])
              for s, (fz, _) in zip(st, fz_d)]
        fz_d = _normal_loads(params, st, bodies, F0, pair([s["cd"] * f for s, f in zip(st, fy)]))
    unit = np.asarray(ax.unit)
    sums = [[0.0] * 5 for _ in bodies]  # per body: F_x, F_y, M_z, roll, pitch moments
    for s, (fz, d) in zip(st, fz_d):
        fx, fy = s["tyre"].station_forces(s["alpha"], s["kappa"], fz, s["stations"])
        fx = fx + forces.rolling_resistance(params.c1, params.c2, s["vx_n"], fz, model.v_sign)
        FxU, FyU = s["cd"] * fx - s["sd"] * fy, s["sd"] * fx + s["cd"] * fy
        g, side = s["g"], s["side"]
        terms = (FxU, FyU, ax.x[g] * FyU - side * ax.b[g] / 2 * FxU,
                 s["Fs"] * s["l_roll"] + forces.lift_moment(side, ax.b[g], d),
                 s["Fs"] * s["l_pitch"])
        acc = sums[unit[g]]
        for k, v in enumerate(terms):
            acc[k] = kin.add(acc[k], v)
    return alpha_dot, sums


def _forcing(model, x, u, params, bodies, sums):
    """Each body's forcing f = Q - h in its five speeds (docs/model.md §6.1)."""
    ax = params.axles
    unit = np.asarray(ax.unit)
    fw = params.fifth_wheel
    T5 = (fw.k5 * (bodies[0].roll - bodies[1].roll)
          + fw.c5 * (bodies[0].droll - bodies[1].droll))
    out = []
    for b, bd in enumerate(bodies):
        Fx, Fy, Mz, m_roll, m_pitch = sums[b]
        q_roll, q_pitch = forces.gravity(bd.m, params.g, bd.x_G, bd.hz, bd.cf, bd.sf, bd.ct,
                                         bd.st)
        k_arb = kin.add(*(ax.k_arb[g] for g in range(ax.n) if unit[g] == b))
        q_roll = (q_roll + m_roll + forces.anti_roll(k_arb, bd.roll)
                  + (-T5 if b == TRACTOR else T5))
        q_direct = (q_roll, q_pitch + m_pitch, Mz)
        F_lin = (kin.add(Fx, bd.Fa), Fy, 0.0)
        f = [kin.dot(bd.cols[k], F_lin) - kin.mul(bd.m, kin.dot(bd.cols[k], bd.a0))
             for k in (0, 1)]
        f += [kin.dot(e, bd.M_a) + q - kin.dot(e, bd.tau0) - kin.mul(bd.m, kin.dot(c, bd.a0))
              for e, q, c in zip(bd.fr.axes, q_direct, bd.cols[2:])]
        out.append(f)
    if model.learned is not None:  # learned generalised forces (`TractorSemitrailer.learned`)
        q = model.learned(x, u)
        out[TRACTOR][0] = out[TRACTOR][0] + q[0]
        out[TRACTOR][1] = out[TRACTOR][1] + q[1]
        for i in range(3):
            out[TRACTOR][2 + i] = out[TRACTOR][2 + i] + q[2 + i]
            out[TRAILER][2 + i] = out[TRAILER][2 + i] + q[5 + i]
    return out


def _solve(bodies, f):
    """u' by block elimination, body by body (as `TractorSemitrailer._solve`): each body's 3 x 3
    rotational block given the hitch acceleration, then the 2 x 2 Schur complement."""
    S = {(0, 0): 0.0, (0, 1): 0.0, (1, 1): 0.0}
    g = [0.0, 0.0]
    parts = []
    for bd, fb in zip(bodies, f):
        M = bd.M
        B, DinvB, Dinvf = kin.eliminate_rotations(M, fb)
        for j, l in S:
            S[j, l] = kin.add(S[j, l], kin.sub(M[j, l], kin.add(
                *(kin.mul(B[i][j], DinvB[i][l]) for i in range(3)))))
        for j in (0, 1):
            g[j] = kin.add(g[j], kin.sub(fb[j], kin.add(
                *(kin.mul(B[i][j], Dinvf[i]) for i in range(3)))))
        parts.append((DinvB, Dinvf))
    det = S[0, 0] * S[1, 1] - S[0, 1] * S[0, 1]
    a = ((S[1, 1] * g[0] - S[0, 1] * g[1]) / det, (S[0, 0] * g[1] - S[0, 1] * g[0]) / det)
    r = [[Dinvf[i] - DinvB[i][0] * a[0] - DinvB[i][1] * a[1] for i in range(3)]
         for DinvB, Dinvf in parts]
    return a, r  # hitch accelerations; per body, its (roll, pitch, yaw) accelerations


def vector_field(model, x, u, params: TruckParams):
    """x' = f(x, u) of `model` (a `TractorSemitrailer`) in the state layout of
    `jaxtruck.state`, computed in scalar form (the module docstring)."""
    yaw_t, yaw_s = x[SL_ANGLES][2], x[SL_ANGLES][5]
    art = yaw_t - yaw_s
    # every angle's cosine and sine, computed once (`kin.store`): the only stored stage
    a6 = x[SL_ANGLES]
    ang = (a6[0], a6[1], a6[3], a6[4], art)  # roll, pitch of each body; articulation
    trig = kin.store(*(jnp.cos(v) for v in ang), *(jnp.sin(v) for v in ang))
    cos, sin = trig[:5], trig[5:]
    bodies = [_Body(b, x, params, (cos[4], sin[4]),
                    (cos[2 * b], sin[2 * b], cos[2 * b + 1], sin[2 * b + 1]))
              for b in (TRACTOR, TRAILER)]
    alpha_dot, sums = _stations(model, x, u, params, bodies)
    a, r = _solve(bodies, _forcing(model, x, u, params, bodies, sums))
    # CoG ground velocities (docs/model.md §4.4): the hitch's from the tractor's heading
    vx, vy = x[I_VX], x[I_VY]
    cs = [(jnp.cos(yaw), jnp.sin(yaw)) for yaw in (yaw_t, yaw_s)]
    vhx, vhy = vx * cs[0][0] - vy * cs[0][1], vx * cs[0][1] + vy * cs[0][0]
    pos_dot = []
    for bd, (c, s) in zip(bodies, cs):
        pos_dot += [vhx - bd.dyaw * bd.x_G * s, vhy + bd.dyaw * bd.x_G * c]
    rates = x[SL_RATES]
    return jnp.stack([a[0], a[1], *pos_dot, *r[0], *r[1], *(rates[i] for i in range(6)),
                      *alpha_dot])
