"""Rotations, frames, and point and angular velocities of the two units (docs/model.md §4).

Two views of the same kinematics:

* **Unit-frame form** (production). Every vector of unit i is expressed in its own unsprung frame
  U_i (yawed with psi_i, horizontal). Dot products are frame-invariant, so each body's share of the
  mass matrix and of the generalised forces can be computed in its own frame, for both bodies at
  once (arrays over the two bodies, tractor and trailer), with no structural zeros: a body sees
  only its five generalised speeds `(vx, vy, droll_i, dpitch_i, dyaw_i)`.
* **World form** (the test oracle). Velocities of points in the inertial frame E as plain functions
  of `(q, u)`, so that partial velocities are `jax.jacfwd` and bias accelerations a JVP
  (docs/model.md §6.3).

Rotation order z-y-x (yaw, then pitch about the unsprung y axis, then roll about the body x axis):
R_S = R_z(psi) R_y(theta) R_x(phi) (docs/model.md §4.1; modelling choice 1 of §7.1).
"""

import jax
import jax.numpy as jnp
import numpy as np


# ---------------------------------------------------------------- elementary rotations
def rot_x(a):
    """R_x(a), shape `a.shape + (3, 3)`."""
    c, s, o, z = jnp.cos(a), jnp.sin(a), jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([o, z, z], -1), jnp.stack([z, c, -s], -1),
                      jnp.stack([z, s, c], -1)], -2)


def rot_y(a):
    """R_y(a), shape `a.shape + (3, 3)`."""
    c, s, o, z = jnp.cos(a), jnp.sin(a), jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([c, z, s], -1), jnp.stack([z, o, z], -1),
                      jnp.stack([-s, z, c], -1)], -2)


def rot_z(a):
    """R_z(a), shape `a.shape + (3, 3)`."""
    c, s, o, z = jnp.cos(a), jnp.sin(a), jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1),
                      jnp.stack([z, z, o], -1)], -2)


# ---------------------------------------------------------------- unit-frame form
# 3-vectors are tuples of arrays (one array per component, over the two bodies or the tyre
# stations), matrices tuples of rows. A Python float 0.0 or 1.0 entry is a structural constant
# that these helpers fold away while tracing, so XLA never sees an operation on a structural
# zero, and every operation is elementwise over bodies / stations (and over a `vmap` batch),
# which XLA fuses into a few loops. This is how the production model avoids the dense products
# with structural zeros of a naive AD formulation (the Kane-by-AD statement in `_kane_ad.py`).
def _const(x, c):
    return isinstance(x, float) and x == c


def mul(a, b):
    """a * b with structural zeros and ones folded."""
    if _const(a, 0.0) or _const(b, 0.0):
        return 0.0
    if _const(a, 1.0):
        return b
    if _const(b, 1.0):
        return a
    return a * b


def add(*terms):
    """Sum of the terms, structural zeros dropped."""
    terms = [t for t in terms if not _const(t, 0.0)]
    if not terms:
        return 0.0
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out


def vadd(*vectors):
    """Sum of 3-vectors."""
    return tuple(add(*c) for c in zip(*vectors))


def neg(a):
    return 0.0 if _const(a, 0.0) else -a


def sub(a, b):
    return add(a, neg(b))


def dot(a, b):
    """a . b of two 3-vectors."""
    return add(*(mul(x, y) for x, y in zip(a, b)))


def cross(a, b):
    """a x b of two 3-vectors."""
    return (sub(mul(a[1], b[2]), mul(a[2], b[1])), sub(mul(a[2], b[0]), mul(a[0], b[2])),
            sub(mul(a[0], b[1]), mul(a[1], b[0])))


def scale(c, a):
    """c * a for a scalar c and a 3-vector a."""
    return tuple(mul(c, x) for x in a)


def matvec(M, v):
    """M v for a 3x3 matrix given as rows."""
    return tuple(dot(row, v) for row in M)


def transpose(M):
    return tuple(zip(*M))


def matmul(A, B):
    Bt = transpose(B)
    return tuple(tuple(dot(row, col) for col in Bt) for row in A)


def store(*arrays) -> tuple[jax.Array, ...]:
    """The arrays, each computed once. XLA fuses a value into every consumer fusion and
    recomputes it there; for the values that feed many fusions (the trig of the angles, the CoG
    offsets, rotated inertias, bias accelerations, spring forces, wheel speeds, normal loads)
    that doubled the flops of a batched call. A product with the identity is a `dot`, which XLA
    does not fuse, so consumers read the stored values instead. (`lax.optimization_barrier`
    does not survive XLA's CPU pipeline here.) XLA's count per call
    (`python benchmarks/bench_model.py`): 6.7 k flops and 452 transcendentals before, 3.9 k
    and 28 after. Same shapes in, tuple out."""
    if len(arrays) == 1:  # (a dot with a 1x1 identity would be simplified to a multiply)
        v = arrays[0]
        return (v @ jnp.eye(v.shape[-1], dtype=v.dtype),)
    v = jnp.stack(arrays, -1)
    v = v @ jnp.eye(len(arrays), dtype=v.dtype)
    return tuple(v[..., i] for i in range(len(arrays)))


def inv3_sym(a, b, c, d, e, f):
    """Entries (00, 01, 02, 11, 12, 22) of the inverse of the symmetric matrix
    [[a, b, c], [b, d, e], [c, e, f]], by the adjugate (elementwise)."""
    A, B, C = d * f - e * e, c * e - b * f, b * e - c * d
    E, F, I = a * f - c * c, b * c - a * e, a * d - b * b
    inv_det = 1.0 / (a * A + b * B + c * C)
    return A * inv_det, B * inv_det, C * inv_det, E * inv_det, F * inv_det, I * inv_det


def eliminate_rotations(M, f):
    """The rotational block of a body's 5 x 5 mass matrix eliminated: `M` {(k, l): entry} its
    upper triangle in the speeds (vx, vy, droll, dpitch, dyaw), `f` its five forcings. Returns
    (B, D^-1 B, D^-1 f_rot) with D the 3 x 3 rotational block and B[i][j] its coupling of
    rotation i to speed j; elementwise, so for one body or both at once."""
    B = [[M[j, 2 + i] for j in (0, 1)] for i in range(3)]  # rotation row i, speed j
    Di = inv3_sym(M[2, 2], M[2, 3], M[2, 4], M[3, 3], M[3, 4], M[4, 4])
    Dinv = ((Di[0], Di[1], Di[2]), (Di[1], Di[3], Di[4]), (Di[2], Di[4], Di[5]))
    DinvB = [[add(*(mul(Dinv[i][k], B[k][j]) for k in range(3))) for j in (0, 1)]
             for i in range(3)]
    Dinvf = [add(*(mul(Dinv[i][k], f[2 + k]) for k in range(3))) for i in range(3)]
    return B, DinvB, Dinvf


class UnitFrames:
    """Frame quantities of both sprung bodies in their own unsprung frames (components are
    arrays over the two bodies).

    `R` is R_y(theta) R_x(phi) (the sprung frame seen from the unsprung one), `axes` the partial
    angular velocities `(e_roll, e_y, e_Z)` of the speeds (droll, dpitch, dyaw), `omega` the
    angular velocity and `omega_dot0` its velocity-dependent part (docs/model.md §4.2).
    """

    def __init__(self, cos_roll, sin_roll, cos_pitch, sin_pitch, droll, dpitch, dyaw):
        cf, sf, ct, st = cos_roll, sin_roll, cos_pitch, sin_pitch
        self.R = ((ct, st * sf, st * cf), (0.0, cf, -sf), (-st, ct * sf, ct * cf))
        e_roll = (ct, 0.0, -st)
        self.axes = (e_roll, (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        self.omega = (droll * ct, dpitch, dyaw - droll * st)
        # omega_dot0 = dpsi dtheta (e_Z x e_y) + dphi (dtheta e_y + dpsi e_Z) x e_roll
        self.omega_dot0 = tuple(add(p, q) for p, q in zip(
            (-dyaw * dpitch, 0.0, 0.0), scale(droll, cross((0.0, dpitch, dyaw), e_roll))))


def hitch_partials(cos_art, sin_art):
    """Partial velocities of the hitch with respect to (vx, vy), in each unit's frame, from the
    cosine and sine of the articulation angle: the trailer sees the tractor-frame components
    rotated by R_z(Gamma) (docs/model.md §4.3)."""
    c = jnp.stack([jnp.ones_like(cos_art), cos_art])
    s = jnp.stack([jnp.zeros_like(sin_art), sin_art])
    return (c, s, 0.0), (-s, c, 0.0)


def cog_ground_velocity(vx, vy, c, s, yaw_rate, x_G):
    """d/dt of the CoG ground positions (x_t, y_t, x_s, y_s), docs/model.md §4.4; `c`, `s` are
    the cosines and sines of the two yaw angles."""
    vhx = vx * c[0] - vy * s[0]
    vhy = vx * s[0] + vy * c[0]
    return jnp.stack([vhx - yaw_rate[0] * x_G[0] * s[0], vhy + yaw_rate[0] * x_G[0] * c[0],
                      vhx - yaw_rate[1] * x_G[1] * s[1], vhy + yaw_rate[1] * x_G[1] * c[1]])


def hitch_position(pos, yaw, x_G):
    """Hitch ground position (X_H, Y_H) from the tractor CoG position (static CoG location)."""
    return jnp.stack([pos[0] - x_G[0] * jnp.cos(yaw[0]), pos[1] - x_G[0] * jnp.sin(yaw[0])])


def outline_corners(hx, hy, yaw, x_front, x_rear, width):
    """World (x, y) [m] of a unit's four outline corners (front left, front right, rear right,
    rear left), from the hitch position, the unit's yaw and its outline (positions from H)."""
    bx = jnp.stack([x_front, x_front, x_rear, x_rear])
    by = jnp.stack([width, -width, -width, width]) / 2
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return hx + c * bx - s * by, hy + s * bx + c * by


# ---------------------------------------------------------------- world form (oracle)
# NumPy, not jnp: a module-level jnp array would start the backend at import, before a user
# (or the CLI) could still set XLA_FLAGS for host devices; float32 (exact for 0 and 1), so it
# never promotes a float32 computation
E_Z = np.array([0.0, 0.0, 1.0], np.float32)


def sprung_rotation_world(roll, pitch, yaw):
    """R_S = R_z(psi) R_y(theta) R_x(phi) of a sprung body in the inertial frame."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def hitch_velocity_world(yaw_t, vx, vy):
    """v_H = vx x_t + vy y_t in E components."""
    return rot_z(yaw_t) @ jnp.stack([vx, vy, 0.0 * vx])


def sprung_angular_velocity_world(roll, pitch, yaw, droll, dpitch, dyaw):
    """omega_b = dpsi e_Z + dtheta e_theta + dphi e_roll in E components (docs/model.md §4.2)."""
    e_theta = rot_z(yaw) @ jnp.array([0.0, 1.0, 0.0])
    e_roll = rot_z(yaw) @ rot_y(pitch) @ jnp.array([1.0, 0.0, 0.0])
    return dyaw * E_Z + dpitch * e_theta + droll * e_roll


def sprung_point_velocity_world(v_H, omega, R_S, rho):
    """Velocity of a point with body coordinates `rho` (relative to H) of a sprung body."""
    return v_H + jnp.cross(omega, R_S @ rho)


def unsprung_point_velocity_world(v_H, yaw, dyaw, rho):
    """Velocity of a point with coordinates `rho` in the unsprung (yaw-only) frame."""
    return v_H + jnp.cross(dyaw * E_Z, rot_z(yaw) @ rho)

