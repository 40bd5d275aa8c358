"""Driver inputs: open-loop signals of time and the paper's PI slip speed controller.

A controller maps `(t, x, z, params)` to the input vector `(delta_f [rad], kappa_left [-],
kappa_right [-])` and the time derivative of its own state `z` (for example a PI integral), which
`simulate` integrates alongside the vehicle state. Controllers never import the model.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp

from .state import I_VX


def _f(x):
    return jnp.asarray(x, dtype=jnp.result_type(float))


# ---------------------------------------------------------------- signals of time
class AbstractSignal(eqx.Module):
    """A scalar function of time, for open-loop inputs and speed targets."""

    @abc.abstractmethod
    def __call__(self, t) -> jax.Array: ...


class Constant(AbstractSignal):
    """A constant signal."""

    value: jax.Array = eqx.field(converter=_f)

    def __call__(self, t):
        return self.value + 0.0 * t


class Ramp(AbstractSignal):
    """`value * clip((t - t_start) / duration, 0, 1)`: 0 before `t_start`, rising linearly to
    `value` over `duration` [s], then held."""

    value: jax.Array = eqx.field(converter=_f)
    duration: jax.Array = eqx.field(converter=_f)
    t_start: jax.Array = eqx.field(converter=_f, default=0.0)

    def __call__(self, t):
        return self.value * jnp.clip((t - self.t_start) / self.duration, 0.0, 1.0)


class Sine(AbstractSignal):
    """`amplitude * sin(2 pi frequency (t - t_start))` after `t_start`, 0 before."""

    amplitude: jax.Array = eqx.field(converter=_f)
    frequency: jax.Array = eqx.field(converter=_f)  # [Hz]
    t_start: jax.Array = eqx.field(converter=_f, default=0.0)

    def __call__(self, t):
        phase = 2 * jnp.pi * self.frequency * (t - self.t_start)
        return jnp.where(t >= self.t_start, self.amplitude * jnp.sin(phase), 0.0)


# ---------------------------------------------------------------- controllers
class AbstractController(eqx.Module):
    """Produces the inputs from time, vehicle state and the controller's own state."""

    @abc.abstractmethod
    def init(self, x0: jax.Array, params) -> jax.Array:
        """Initial controller state (shape `(n_z,)`, possibly `(0,)`)."""

    @abc.abstractmethod
    def __call__(self, t, x, z, params) -> tuple[jax.Array, jax.Array]:
        """(inputs `(3,)`, dz/dt `(n_z,)`)."""


class PISlip(eqx.Module):
    """The paper's PI slip speed controller with anti-windup (its section IV-B):

        kappa = sat(K_p e + K_i I),  dI/dt = e,  e = v_target(t) - vx,

    with the integral I clamped to `[-integral_max, integral_max]` (the integrator stops when it
    is at the bound and the error would push it further: "limits the size of the integral term")
    and kappa saturated at `+-kappa_max`. The same kappa goes to both drive tyres.

    Defaults (chosen here, documented): K_p = 0.05 s/m and K_i = 0.05 1/m. With the nominal drive
    slip stiffness (2 x 6e5 N) and 40 t the speed loop is s^2 + 1.5 s + 1.5: natural frequency
    1.2 rad/s, damping 0.6. kappa_max = 0.15, integral_max = kappa_max / K_i = 3 m.
    """

    target: AbstractSignal
    kp: jax.Array = eqx.field(converter=_f, default=0.05)  # [1/(m/s)]
    ki: jax.Array = eqx.field(converter=_f, default=0.05)  # [1/m]
    kappa_max: jax.Array = eqx.field(converter=_f, default=0.15)  # [-]
    integral_max: jax.Array = eqx.field(converter=_f, default=3.0)  # [m]

    def __call__(self, t, vx, integral):
        e = self.target(t) - vx
        kappa = jnp.clip(self.kp * e + self.ki * integral, -self.kappa_max, self.kappa_max)
        hold = ((integral >= self.integral_max) & (e > 0)) | (
            (integral <= -self.integral_max) & (e < 0))
        return kappa, jnp.where(hold, 0.0, e)


class OpenLoop(AbstractController):
    """Inputs as signals of time: steering and the two drive slip ratios."""

    steer: AbstractSignal
    kappa_left: AbstractSignal = Constant(0.0)
    kappa_right: AbstractSignal = Constant(0.0)

    def init(self, x0, params):
        return jnp.zeros(0, x0.dtype)

    def __call__(self, t, x, z, params):
        u = jnp.stack([self.steer(t), self.kappa_left(t), self.kappa_right(t)]).astype(x.dtype)
        return u, jnp.zeros(0, x.dtype)


class SteerWithSpeedControl(AbstractController):
    """Open-loop steering signal with the PI slip speed controller (the sensitivity scenario's
    driver). Controller state: the PI integral [m]."""

    steer: AbstractSignal
    speed: PISlip

    def init(self, x0, params):
        return jnp.zeros(1, x0.dtype)

    def __call__(self, t, x, z, params):
        kappa, dI = self.speed(t, x[I_VX], z[0])
        u = jnp.stack([self.steer(t) + 0.0 * kappa, kappa, kappa]).astype(x.dtype)
        return u, jnp.reshape(dI, (1,)).astype(x.dtype)
