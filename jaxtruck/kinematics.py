"""Rotations, frames, and point and angular velocities of the two units (`model.md` 2.1-2.4, 2.8).

Two views of the same kinematics:

* **Unit-frame form** (production). Every vector of unit i is expressed in its own unsprung frame
  U_i (yawed with psi_i, horizontal). Dot products are frame-invariant, so each body's share of the
  mass matrix and of the generalised forces can be computed in its own frame, for both bodies at
  once (a leading axis of length 2: tractor, trailer), with no structural zeros: a body sees only its
  five generalised speeds `(vx, vy, droll_i, dpitch_i, dyaw_i)`.
* **World form** (the test oracle). Velocities of points in the inertial frame E as plain functions
  of `(q, u)`, so that partial velocities are `jax.jacfwd` and bias accelerations a JVP
  (`model.md` 2.13).

Rotation order z-y-x (yaw, then pitch about the unsprung y axis, then roll about the body x axis):
R_S = R_z(psi) R_y(theta) R_x(phi) (`model.md` 2.1, open choice 1; default kept).
"""

import jax.numpy as jnp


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


def cross(a, b):
    """a x b over the last axis, written out (cheaper for XLA than a generic cross)."""
    return jnp.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                      a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                      a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], -1)


# ---------------------------------------------------------------- unit-frame form
class UnitFrames:
    """Frame quantities of both sprung bodies in their own unsprung frames (leading axis 2).

    `R` is R_y(theta) R_x(phi) (the sprung frame seen from the unsprung one), `e_roll` the roll
    axis (the body x axis), `rot_axes` the partial angular velocities `(e_roll, e_y, e_Z)` as
    the columns of a 3x3 matrix, `omega` the angular velocity and `omega_dot0` its
    velocity-dependent part (`model.md` 2.3), all in U_i components.
    """

    def __init__(self, roll, pitch, rates):
        # rates: (2, 3) = (droll, dpitch, dyaw) per body
        cf, sf, ct, st = jnp.cos(roll), jnp.sin(roll), jnp.cos(pitch), jnp.sin(pitch)
        self.cos_roll, self.sin_roll, self.cos_pitch, self.sin_pitch = cf, sf, ct, st
        z, o = jnp.zeros_like(cf), jnp.ones_like(cf)
        self.R = jnp.stack([jnp.stack([ct, st * sf, st * cf], -1),
                            jnp.stack([z, cf, -sf], -1),
                            jnp.stack([-st, ct * sf, ct * cf], -1)], -2)
        self.e_roll = jnp.stack([ct, z, -st], -1)
        e_y = jnp.stack([z, o, z], -1)
        e_z = jnp.stack([z, z, o], -1)
        self.rot_axes = jnp.stack([self.e_roll, e_y, e_z], -1)  # (2, 3, 3), columns
        dphi, dth, dpsi = rates[..., 0], rates[..., 1], rates[..., 2]
        self.omega = jnp.stack([dphi * ct, dth, dpsi - dphi * st], -1)
        # omega_dot0 = dpsi dtheta (e_Z x e_y) + dphi (dpsi e_Z + dtheta e_y) x e_roll
        w = jnp.stack([z, dth, dpsi], -1)
        self.omega_dot0 = jnp.stack([-dpsi * dth, z, z], -1) + dphi[..., None] * cross(
            w, self.e_roll)


def hitch_velocity_partials(articulation):
    """Partial velocities of the hitch with respect to (vx, vy) in each unit's frame, shape
    (2, 3, 2). The trailer sees the tractor-frame components rotated by R_z(Gamma)
    (`model.md` 2.3)."""
    cg, sg = jnp.cos(articulation), jnp.sin(articulation)
    o, z = jnp.ones_like(cg), jnp.zeros_like(cg)
    tractor = jnp.stack([jnp.stack([o, z], -1), jnp.stack([z, o], -1), jnp.stack([z, z], -1)], -2)
    trailer = jnp.stack([jnp.stack([cg, -sg], -1), jnp.stack([sg, cg], -1),
                         jnp.stack([z, z], -1)], -2)
    return jnp.stack([tractor, trailer], 0)


def cog_ground_velocity(vx, vy, yaw, yaw_rate, x_G):
    """d/dt of the CoG ground positions (x_t, y_t, x_s, y_s), `model.md` 2.8."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)  # (2,)
    vhx = vx * c[0] - vy * s[0]
    vhy = vx * s[0] + vy * c[0]
    return jnp.stack([vhx - yaw_rate[0] * x_G[0] * s[0], vhy + yaw_rate[0] * x_G[0] * c[0],
                      vhx - yaw_rate[1] * x_G[1] * s[1], vhy + yaw_rate[1] * x_G[1] * c[1]])


def hitch_position(pos, yaw, x_G):
    """Hitch ground position (X_H, Y_H) from the tractor CoG position (static CoG location)."""
    return jnp.stack([pos[0] - x_G[0] * jnp.cos(yaw[0]), pos[1] - x_G[0] * jnp.sin(yaw[0])])


# ---------------------------------------------------------------- world form (oracle)
E_Z = jnp.array([0.0, 0.0, 1.0])


def sprung_rotation_world(roll, pitch, yaw):
    """R_S = R_z(psi) R_y(theta) R_x(phi) of a sprung body in the inertial frame."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def hitch_velocity_world(yaw_t, vx, vy):
    """v_H = vx x_t + vy y_t in E components."""
    return rot_z(yaw_t) @ jnp.stack([vx, vy, 0.0 * vx])


def sprung_angular_velocity_world(roll, pitch, yaw, droll, dpitch, dyaw):
    """omega_b = dpsi e_Z + dtheta e_theta + dphi e_roll in E components (`model.md` 2.3)."""
    e_theta = rot_z(yaw) @ jnp.array([0.0, 1.0, 0.0])
    e_roll = rot_z(yaw) @ rot_y(pitch) @ jnp.array([1.0, 0.0, 0.0])
    return dyaw * E_Z + dpitch * e_theta + droll * e_roll


def sprung_point_velocity_world(v_H, omega, R_S, rho):
    """Velocity of a point with body coordinates `rho` (relative to H) of a sprung body."""
    return v_H + jnp.cross(omega, R_S @ rho)


def unsprung_point_velocity_world(v_H, yaw, dyaw, rho):
    """Velocity of a point with coordinates `rho` in the unsprung (yaw-only) frame."""
    return v_H + jnp.cross(dyaw * E_Z, rot_z(yaw) @ rho)


def body_rates(roll, pitch, droll, dpitch, dyaw):
    """Body angular rates (p, q, r) in sprung axes from Euler rates (`model.md` 2.3)."""
    p = droll - dyaw * jnp.sin(pitch)
    q = dpitch * jnp.cos(roll) + dyaw * jnp.sin(roll) * jnp.cos(pitch)
    r = -dpitch * jnp.sin(roll) + dyaw * jnp.cos(roll) * jnp.cos(pitch)
    return p, q, r

