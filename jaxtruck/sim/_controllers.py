"""Driver inputs: open-loop signals, the paper's PI slip speed controller and pure-pursuit
steering along a path, and input replay.

A controller maps `(t, x, z, params)` to the input vector `(delta_f [rad], kappa_left [-],
kappa_right [-])` and the time derivative of its own state `z` (for example a PI integral), which
`simulate` integrates alongside the vehicle state. Controllers never import the model.
"""

import abc

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core import as_float as _f
from .._types import AnyArray, Float, Inputs, RealScalar, State
from ..model import I_VX, SL_ANGLES, SL_POS
from ._paths import Path, SpeedProfile
from ._signals import AbstractSignal, Constant, hermite as _hermite


Gain = Float[AnyArray, "*batch"]  # a controller setting (a leading axis in a batch)


class AbstractController(eqx.Module):
    """Produces the inputs from time, vehicle state and the controller's own state."""

    @abc.abstractmethod
    def init(self, x0: State, params) -> Float[AnyArray, " controller"]:
        """Initial controller state (shape `(n_z,)`, possibly `(0,)`)."""

    @abc.abstractmethod
    def __call__(self, t: RealScalar, x: State, z: Float[AnyArray, " controller"], params
                 ) -> tuple[Inputs, Float[AnyArray, " controller"]]:
        """(inputs `(3,)`, dz/dt `(n_z,)`)."""


class PISlip(eqx.Module):
    """The paper's PI slip speed controller with anti-windup (its section IV-B):

        kappa = sat(K_p e + K_i I),  dI/dt = e,  e = v_target - vx.

    Anti-windup (the paper: "limits the size of the integral term"): the integrator stops while
    the output is saturated and the error would drive it further (conditional integration), and
    the integral is clamped to `[-integral_max, integral_max]`. kappa is saturated at
    `+-kappa_max` and goes to both drive tyres.

    Defaults (chosen here): K_p = 0.1 s/m, K_i = 0.1 1/m. With the nominal drive slip stiffness
    (2 x 6e5 N) and 40 t the speed loop is (3 s + 3) / (s^2 + 3 s + 3): natural frequency
    1.7 rad/s, damping 0.87, 16 % overshoot on a step (from the zero at -K_i / K_p), and the
    overtake's speed ramp (0.8 m/s^2) is followed within about 0.25 m/s.
    kappa_max = 0.15, integral_max = 1.5 m (K_i integral_max = kappa_max).
    """

    kp: Gain = eqx.field(converter=_f, default=0.1)  # [1/(m/s)]
    ki: Gain = eqx.field(converter=_f, default=0.1)  # [1/m]
    kappa_max: Gain = eqx.field(converter=_f, default=0.15)  # [-]
    integral_max: Gain = eqx.field(converter=_f, default=1.5)  # [m]

    def __call__(self, error, integral):
        """(kappa [-], dI/dt [m/s]) for the speed `error` [m/s] and the `integral` [m]."""
        raw = self.kp * error + self.ki * integral
        kappa = jnp.clip(raw, -self.kappa_max, self.kappa_max)
        up, down = error > 0, error < 0
        hold = (((raw >= self.kappa_max) | (integral >= self.integral_max)) & up) | (
            ((raw <= -self.kappa_max) | (integral <= -self.integral_max)) & down)
        return kappa, jnp.where(hold, 0.0, error)


class PurePursuit(eqx.Module):
    """Pure-pursuit steering (the paper's section IV-A) with a steering actuator.

    Reference point: the tractor's drive axle (the mean position of its driven groups). The goal
    is the path point a look-ahead `L = L_min + k_v v` ahead along the path of the reference
    point's nearest path point (large speed, far goal, small steering, as the paper says). The
    command is the pure-pursuit steering `atan(l_wb * 2 y_G / d^2)`, with y_G the goal's
    lateral position in the tractor frame, d its distance and l_wb the tractor wheelbase
    (steered to driven groups), plus an understeer feedforward `K_us v^2 kappa_path` with the
    path curvature `preview` seconds ahead, clipped to `+-delta_max`. (Pure pursuit alone
    assumes a kinematic vehicle; this truck understeers, and on the increasing curve the
    tractor then drifted 1.2 m outward of the path. With the feedforward the RMS deviation is
    about 3 cm.) The road-wheel angle follows the command as a first-order actuator with time
    constant `tau` and rate limit `rate_max`, so delta is a state: continuous, and replayable.

    Defaults (tuned on the increasing-curve and overtake scenarios with the nominal truck):
    L_min = 6 m, k_v = 0.6 s, K_us = 0.011 rad/(m/s^2), preview 0.5 s, delta_max = 0.6 rad
    (34 deg), rate_max = 0.5 rad/s, tau = 0.1 s.
    """

    L_min: Gain = eqx.field(converter=_f, default=6.0)  # [m]
    k_v: Gain = eqx.field(converter=_f, default=0.6)  # [s]
    understeer: Gain = eqx.field(converter=_f, default=0.011)  # [rad/(m/s^2)]
    preview: Gain = eqx.field(converter=_f, default=0.5)  # [s]
    delta_max: Gain = eqx.field(converter=_f, default=0.6)  # [rad]
    rate_max: Gain = eqx.field(converter=_f, default=0.5)  # [rad/s]
    tau: Gain = eqx.field(converter=_f, default=0.1)  # [s]

    def command(self, path, px, py, yaw, speed, wheelbase, offset: RealScalar = 0.0):
        """(delta_cmd [rad], arc length of the reference point [m], its lateral offset [m]).
        With `offset` [m] (> 0 left) the goal lies that far beside the path, along its normal
        at the goal: the reference point then follows the path shifted sideways."""
        s, lateral = path.project(px, py)
        gx, gy, heading, _ = path.frame(s + self.L_min + self.k_v * speed)
        gx, gy = gx - offset * jnp.sin(heading), gy + offset * jnp.cos(heading)
        dx, dy = gx - px, gy - py
        y_local = -dx * jnp.sin(yaw) + dy * jnp.cos(yaw)
        kappa = 2.0 * y_local / (dx**2 + dy**2)
        kappa_ff = path.curvature_at(s + self.preview * speed)
        delta = jnp.arctan(wheelbase * kappa) + self.understeer * speed**2 * kappa_ff
        return jnp.clip(delta, -self.delta_max, self.delta_max), s, lateral

    def actuator(self, delta, delta_cmd):
        """d delta / dt [rad/s]."""
        return jnp.clip((delta_cmd - delta) / self.tau, -self.rate_max, self.rate_max)


class OpenLoop(AbstractController):
    """Inputs as signals of time: steering and the two drive slip ratios."""

    steer: AbstractSignal
    # default factories, so that default arrays take the precision in force when the
    # controller is built, not when this module was imported
    kappa_left: AbstractSignal = eqx.field(default_factory=lambda: Constant(0.0))
    kappa_right: AbstractSignal = eqx.field(default_factory=lambda: Constant(0.0))

    def init(self, x0, params):
        return jnp.zeros(0, x0.dtype)

    def __call__(self, t, x, z, params):
        u = jnp.stack([self.steer(t), self.kappa_left(t), self.kappa_right(t)]).astype(x.dtype)
        return u, jnp.zeros(0, x.dtype)


class SteerWithSpeedControl(AbstractController):
    """Open-loop steering signal with the PI slip speed controller tracking a target speed
    signal of time (the sensitivity scenario's driver). Controller state: the PI integral [m]."""

    steer: AbstractSignal
    target: AbstractSignal  # [m/s]
    pi: PISlip = eqx.field(default_factory=PISlip)

    def init(self, x0, params):
        return jnp.zeros(1, x0.dtype)

    def __call__(self, t, x, z, params):
        kappa, dI = self.pi(self.target(t) - x[I_VX], z[0])
        u = jnp.stack([self.steer(t) + 0.0 * kappa, kappa, kappa]).astype(x.dtype)
        return u, jnp.reshape(dI, (1,)).astype(x.dtype)


def _axle_mean(params, mask):
    m = np.asarray(mask, float)
    return jnp.sum(params.axles.x * m) / m.sum()


class PathFollower(AbstractController):
    """Pure-pursuit steering along `path` and PI slip control to the `speed` profile (a target
    speed of arc length), the paper's closed loop (its section IV).

    The controllers act continuously (they are part of the vector field), not at a sample rate
    with zero-order hold: one adaptive solve, no discontinuities for the step-size controller,
    and derivatives through the whole loop; the trajectory stores the applied inputs at 100 Hz
    for replay. Controller state: (road-wheel angle delta [rad], PI integral [m]).
    """

    path: Path
    speed: SpeedProfile
    pursuit: PurePursuit = eqx.field(default_factory=PurePursuit)
    pi: PISlip = eqx.field(default_factory=PISlip)

    def init(self, x0, params):
        return jnp.zeros(2, x0.dtype)

    def reference_point(self, x, params):
        """World position (x, y) [m] of the drive axle centre, and the tractor wheelbase [m]."""
        unit = np.asarray(params.axles.unit)
        x_r = _axle_mean(params, np.asarray(params.axles.driven) & (unit == 0))
        x_f = _axle_mean(params, np.asarray(params.axles.steered) & (unit == 0))
        yaw = x[SL_ANGLES][2]
        c, s = jnp.cos(yaw), jnp.sin(yaw)
        hx = x[SL_POS][0] - params.tractor.x_G * c  # hitch, from the tractor CoG position
        hy = x[SL_POS][1] - params.tractor.x_G * s
        return hx + x_r * c, hy + x_r * s, x_f - x_r

    def target_speed(self, x, params):
        """The target speed [m/s] at the reference point's arc length."""
        px, py, _ = self.reference_point(x, params)
        return self.speed(self.path.project(px, py)[0])

    def drive(self, x, z, params, speed_limit=None):
        """(inputs, d(delta, integral)/dt) from the controller state `z` = (delta, integral);
        the target speed is the profile's, or `min(profile, speed_limit [m/s])`."""
        delta, integral = z[0], z[1]
        px, py, wheelbase = self.reference_point(x, params)
        yaw = x[SL_ANGLES][2]
        delta_cmd, s, _ = self.pursuit.command(self.path, px, py, yaw, x[I_VX], wheelbase)
        target = self.speed(s)
        if speed_limit is not None:
            target = jnp.minimum(target, speed_limit)
        kappa, dI = self.pi(target - x[I_VX], integral)
        u = jnp.stack([delta, kappa, kappa]).astype(x.dtype)
        dz = jnp.stack([self.pursuit.actuator(delta, delta_cmd), dI]).astype(x.dtype)
        return u, dz

    def __call__(self, t, x, z, params):
        return self.drive(x, z, params)


class Planned(AbstractController):
    """A `PathFollower` driven by a plan of time: from `t0` [s] its target speed is
    min(profile(s), v(t - t0)) and its reference point follows the path shifted sideways by
    d(t - t0) [m] (> 0 left), with v [m/s] and d [m] linear between `knots` equally spaced
    `spacing` [s] apart and held beyond the last (what `safety.RobustPlanner` optimises).
    Controller state: that of the follower (delta [rad], PI integral [m])."""

    follower: PathFollower
    speed: Float[AnyArray, " knots"]  # [m/s]
    offset: Float[AnyArray, " knots"]  # [m]
    t0: Gain = eqx.field(converter=_f)  # [s]
    spacing: float = eqx.field(static=True, default=1.0)  # [s]

    def init(self, x0, params):
        return self.follower.init(x0, params)

    def at(self, t):
        """(target speed [m/s], lateral offset [m]) of the plan at time `t` [s]."""
        tau = jnp.clip((t - self.t0) / self.spacing, 0.0, self.speed.shape[0] - 1.0)
        i = jax.lax.stop_gradient(jnp.minimum(jnp.floor(tau), self.speed.shape[0] - 2.0))
        i = i.astype(int)
        w = tau - i
        return ((1 - w) * self.speed[i] + w * self.speed[i + 1],
                (1 - w) * self.offset[i] + w * self.offset[i + 1])

    def __call__(self, t, x, z, params):
        f = self.follower
        v_plan, offset = self.at(t)
        px, py, wheelbase = f.reference_point(x, params)
        delta_cmd, s, _ = f.pursuit.command(f.path, px, py, x[SL_ANGLES][2], x[I_VX],
                                            wheelbase, offset)
        kappa, dI = f.pi(jnp.minimum(f.speed(s), v_plan) - x[I_VX], z[1])
        u = jnp.stack([z[0], kappa, kappa]).astype(x.dtype)
        dz = jnp.stack([f.pursuit.actuator(z[0], delta_cmd), dI]).astype(x.dtype)
        return u, dz


class SpeedLimited(AbstractController):
    """A `PathFollower` whose target speed is capped by a speed limit that a supervisor
    (`adaptation.adapt`) sets: target = min(profile(s), v_lim), with the limit v_lim a controller
    state that moves towards the commanded `limit` [m/s] as a first-order lag of time constant
    `tau` [s], its rate clipped to `-decel_max` .. `accel_max` [m/s^2]:

        dv_lim/dt = clip((limit - v_lim) / tau, -decel_max, accel_max).

    So a lowered limit becomes a smooth deceleration request (the PI slip controller then
    tracks it) rather than a step. Controller state: (delta [rad], PI integral [m], v_lim [m/s]),
    v_lim starting at `limit`. Defaults: tau = 1 s, decel_max = 1.5 m/s^2 (a firm service
    brake request for a loaded truck), accel_max = 0.5 m/s^2."""

    follower: PathFollower
    limit: Gain = eqx.field(converter=_f)  # [m/s]
    tau: Gain = eqx.field(converter=_f, default=1.0)  # [s]
    decel_max: Gain = eqx.field(converter=_f, default=1.5)  # [m/s^2]
    accel_max: Gain = eqx.field(converter=_f, default=0.5)  # [m/s^2]

    def init(self, x0, params):
        return jnp.concatenate([self.follower.init(x0, params),
                                jnp.reshape(self.limit, (1,)).astype(x0.dtype)])

    def __call__(self, t, x, z, params):
        u, dz = self.follower.drive(x, z[:2], params, speed_limit=z[2])
        dv = jnp.clip((self.limit - z[2]) / self.tau, -self.decel_max, self.accel_max)
        return u, jnp.concatenate([dz, jnp.reshape(dv, (1,)).astype(x.dtype)])


class Resumed(AbstractController):
    """`controller` started from the controller state `z0` instead of its `init` (to continue
    a run from a given instant, e.g. at each re-planning step of `adaptation.adapt`)."""

    controller: AbstractController
    z0: Float[AnyArray, " controller"]

    def init(self, x0, params):
        return jnp.asarray(self.z0, x0.dtype)

    def __call__(self, t, x, z, params):
        return self.controller(t, x, z, params)


class InputReplay(AbstractController):
    """Replays stored inputs `u` `(n, 3)` sampled at times `t` `(n,)` [s] open loop, by cubic
    Hermite interpolation (a Diffrax `CubicInterpolation`). With the inputs' time derivatives
    `u_rate` (`Trajectory.u_rate`) the interpolation is exact to fourth order between samples;
    without, derivatives are backward differences. With the 100 Hz samples of a closed-loop run
    and their rates, the replay reproduces that run to within solver tolerance."""

    interpolation: dfx.CubicInterpolation

    def __init__(self, t, u, u_rate=None):
        self.interpolation = _hermite(t, u, u_rate)

    def init(self, x0, params):
        return jnp.zeros(0, x0.dtype)

    def __call__(self, t, x, z, params):
        return self.interpolation.evaluate(t).astype(x.dtype), jnp.zeros(0, x.dtype)
