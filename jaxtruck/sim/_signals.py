"""Signals of time for open-loop inputs and speed targets: constant, ramp, sine, and sampled
values with cubic Hermite interpolation (also the interpolation of `InputReplay`)."""

import abc

import diffrax as dfx
import equinox as eqx
import jax.numpy as jnp

from .._core import as_float as _f
from .._types import AnyArray, Float, RealScalar


# ---------------------------------------------------------------- signals of time
class AbstractSignal(eqx.Module):
    """A scalar function of time, for open-loop inputs and speed targets."""

    @abc.abstractmethod
    def __call__(self, t: RealScalar) -> Float[AnyArray, "*batch"]: ...


class Constant(AbstractSignal):
    """A constant signal."""

    value: Float[AnyArray, "*batch"] = eqx.field(converter=_f)

    def __call__(self, t):
        return self.value + 0.0 * t


class Ramp(AbstractSignal):
    """`value * clip((t - t_start) / duration, 0, 1)`: 0 before `t_start`, rising linearly to
    `value` over `duration` [s], then held."""

    value: Float[AnyArray, "*batch"] = eqx.field(converter=_f)
    duration: Float[AnyArray, "*batch"] = eqx.field(converter=_f)
    t_start: Float[AnyArray, "*batch"] = eqx.field(converter=_f, default=0.0)

    def __call__(self, t):
        return self.value * jnp.clip((t - self.t_start) / self.duration, 0.0, 1.0)


class Sine(AbstractSignal):
    """`amplitude * sin(2 pi frequency (t - t_start))` after `t_start`, 0 before."""

    amplitude: Float[AnyArray, "*batch"] = eqx.field(converter=_f)
    frequency: Float[AnyArray, "*batch"] = eqx.field(converter=_f)  # [Hz]
    t_start: Float[AnyArray, "*batch"] = eqx.field(converter=_f, default=0.0)

    def __call__(self, t):
        phase = 2 * jnp.pi * self.frequency * (t - self.t_start)
        return jnp.where(t >= self.t_start, self.amplitude * jnp.sin(phase), 0.0)


def hermite(t, u, u_rate=None) -> dfx.CubicInterpolation:
    """Cubic Hermite interpolation of samples `u` `(n, ...)` at times `t` `(n,)`, with the
    derivatives `u_rate` at the samples or, without them, backward differences."""
    t = jnp.asarray(t)
    u = jnp.asarray(u, t.dtype)
    if u_rate is None:
        return dfx.CubicInterpolation(t, dfx.backward_hermite_coefficients(t, u))
    m = jnp.asarray(u_rate, t.dtype)
    h = jnp.diff(t).reshape((-1,) + (1,) * (u.ndim - 1))
    dy = jnp.diff(u, axis=0)
    m0, m1 = m[:-1], m[1:]
    c = (3 * dy / h - 2 * m0 - m1) / h
    d = (m0 + m1 - 2 * dy / h) / h**2
    return dfx.CubicInterpolation(t, (d, c, m0, u[:-1]))  # a + b s + c s^2 + d s^3


class Sampled(AbstractSignal):
    """A signal given by samples `v` at times `t` [s] (cubic Hermite between them, with the
    sample derivatives `rate` when given, else backward differences); held at the end values
    outside the samples' span."""

    interpolation: dfx.CubicInterpolation

    def __init__(self, t, v, rate=None):
        self.interpolation = hermite(t, v, rate)

    def __call__(self, t):
        ts = self.interpolation.ts
        return self.interpolation.evaluate(jnp.clip(t, ts[0], ts[-1]))
