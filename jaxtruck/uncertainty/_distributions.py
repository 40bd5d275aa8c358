"""Probability distributions over named parameters of a `TruckParams`.

A distribution draws a vector theta of the values of the parameters `names` (dotted names,
SI units); every other parameter keeps its value in `params`. `sample(key, n)` gives a
parameter pytree with a leading sample axis on every leaf, ready for `jax.vmap`; the same key
gives the same samples, bit for bit.

- `Uniform(params, names, low, high)`, and `Uniform.relative(params, names, eps)`: the paper's
  U(mu - eps |mu|, mu + eps |mu|) per parameter (its section V-B), independent;
- `Normal(params, names, mean, std)` and `Normal.relative(params, names, rel_std)`, independent;
- `LogNormal(params, names, log_mean, log_std)` (log theta is normal) and
  `LogNormal.relative(params, names, cv)`: mean at the nominal value, coefficient of
  variation `cv`; always positive, so suited to masses, inertias and stiffnesses;
- `MultivariateNormal(params, names, mean, cov)`: what parameter estimation produces.

Each reports its `mean()` and `covariance()` (for linearised and sigma-point propagation) and the
marginal `kurtosis` (3 for the normal family, 1.8 for the uniform), which sets the sigma-point
spread.
"""

import abc
import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core import is_concrete as _concrete
from .._errors import InputError
from .._types import AnyArray, Float, Key
from ..model import ParameterError, TruckParams


def _names(params: TruckParams, names) -> tuple[str, ...]:
    return params.checked_names(names, "a distribution")


def _vector(value, names, what, params, dtype) -> Float[AnyArray, " params"]:
    v = jnp.asarray(value, dtype)
    v = jnp.broadcast_to(v, (len(names),)) if v.ndim == 0 else v
    if v.shape != (len(names),):
        raise ParameterError(f"{what} must have one entry per parameter {names}, got shape "
                             f"{v.shape}")
    if _concrete(v) and not np.all(np.isfinite(np.asarray(v))):
        bad = [f"{n} [{params.unit_of(n)}]" for n, x in zip(names, np.asarray(v))
               if not np.isfinite(x)]
        raise ParameterError(f"{what} is not finite for {', '.join(bad)}")
    return v


def _centre_and_spread(params: TruckParams, names, centre, spread, what: str,
                       labels: tuple[str, str]):
    """`(names, centre, spread)` of a two-parameter family, checked: one finite entry per
    parameter each, the spread > 0 (a parameter known exactly is left out of `names`)."""
    names = _names(params, names)
    dtype = params.values(names).dtype
    c = _vector(centre, names, f"{what}: {labels[0]}", params, dtype)
    s = _vector(spread, names, f"{what}: {labels[1]}", params, dtype)
    if _concrete(s) and not np.all(np.asarray(s) > 0):
        bad = [f"{n} = {v} [{params.unit_of(n) if labels[1] == 'std' else '-'}]"
               for n, v in zip(names, np.asarray(s)) if not v > 0]
        raise ParameterError(f"{what}: {labels[1]} must be > 0 (leave a parameter known exactly "
                             f"out of names): {', '.join(bad)}")
    return names, c, s


class AbstractDistribution(eqx.Module):
    """A distribution of the values of the parameters `names` around the set `params`."""

    params: eqx.AbstractVar[TruckParams]
    names: eqx.AbstractVar[tuple[str, ...]]

    @abc.abstractmethod
    def sample_values(self, key: Key, n: int) -> Float[AnyArray, "n params"]:
        """`(n, P)` draws of the parameter values (SI units, columns in `names` order)."""

    @abc.abstractmethod
    def mean(self) -> Float[AnyArray, " params"]:
        """`(P,)` the mean of the values."""

    @abc.abstractmethod
    def covariance(self) -> Float[AnyArray, "params params"]:
        """`(P, P)` the covariance of the values."""

    @property
    @abc.abstractmethod
    def kurtosis(self) -> float:
        """The marginal kurtosis E[(x - mu)^4] / var^2 (3 normal, 1.8 uniform)."""

    def params_of(self, values: Float[AnyArray, " params"]) -> TruckParams:
        """`params` with `names` set to `values` `(P,)` (traceable)."""
        return self.params.with_values(self.names, values)

    def sample(self, key: Key, n: int) -> TruckParams:
        """`n` parameter sets: a `TruckParams` whose every leaf has a leading axis of size n."""
        values = self.sample_values(key, n)
        return jax.vmap(self.params_of)(values)

    @property
    def nominal(self) -> Float[AnyArray, " params"]:
        """`(P,)` the values of `names` in `params`."""
        return self.params.values(self.names)


class Uniform(AbstractDistribution):
    """Independent U(low_i, high_i) for each parameter `names[i]` (SI units); the paper's
    disturbance models. `bounds()` is the box the worst-case search explores."""

    params: TruckParams
    names: tuple[str, ...] = eqx.field(static=True)
    low: Float[AnyArray, " params"]
    high: Float[AnyArray, " params"]

    def __init__(self, params: TruckParams, names: Sequence[str], low, high):
        self.params = params
        self.names = _names(params, names)
        dtype = params.values(self.names).dtype
        self.low = _vector(low, self.names, "Uniform: low", params, dtype)
        self.high = _vector(high, self.names, "Uniform: high", params, dtype)
        if _concrete(self.low) and _concrete(self.high):
            for n, lo, hi in zip(self.names, np.asarray(self.low), np.asarray(self.high)):
                if not lo < hi:
                    raise ParameterError(f"Uniform: {n} needs low < high, got [{lo}, {hi}] "
                                         f"[{params.unit_of(n)}]")

    @classmethod
    def relative(cls, params: TruckParams, names: Sequence[str], eps) -> "Uniform":
        """The paper's U(mu - eps |mu|, mu + eps |mu|), mu the value in `params`; `eps` a
        fraction (0.05 = 5 %), one for all or one per parameter."""
        names = _names(params, names)
        mu = params.values(names)
        eps = jnp.asarray(eps, mu.dtype)
        if eps.ndim and eps.shape != (len(names),):
            raise ParameterError(f"Uniform.relative: eps [-] must be one number or one per "
                                 f"parameter {names}, got shape {eps.shape}")
        if _concrete(eps) and not np.all((np.asarray(eps) > 0) & (np.asarray(eps) < 1)):
            raise ParameterError(f"Uniform.relative: eps [-] (a fraction of each value) must lie "
                                 f"in (0, 1), got {np.asarray(eps)}")
        if _concrete(mu) and np.any(np.asarray(mu) == 0):
            zero = [n for n, m in zip(names, np.asarray(mu)) if m == 0]
            raise ParameterError(f"Uniform.relative: {', '.join(zero)} is zero, so a relative "
                                 f"perturbation is empty; give absolute bounds instead")
        return cls(params, names, mu - eps * jnp.abs(mu), mu + eps * jnp.abs(mu))

    def sample_values(self, key, n):
        return jax.random.uniform(key, (n, len(self.names)), self.low.dtype, self.low, self.high)

    def mean(self):
        return (self.low + self.high) / 2

    def covariance(self):
        return jnp.diag((self.high - self.low) ** 2 / 12)

    @property
    def kurtosis(self) -> float:
        return 1.8

    def bounds(self) -> tuple[Float[AnyArray, " params"], Float[AnyArray, " params"]]:
        """`(low, high)`, each `(P,)`."""
        return self.low, self.high


class Normal(AbstractDistribution):
    """Independent N(mean_i, std_i^2) for each parameter `names[i]` (SI units)."""

    params: TruckParams
    names: tuple[str, ...] = eqx.field(static=True)
    loc: Float[AnyArray, " params"]
    scale: Float[AnyArray, " params"]

    def __init__(self, params: TruckParams, names: Sequence[str], mean, std):
        self.params = params
        self.names, self.loc, self.scale = _centre_and_spread(params, names, mean, std, "Normal",
                                                              ("mean", "std"))

    @classmethod
    def relative(cls, params: TruckParams, names: Sequence[str], rel_std) -> "Normal":
        """N(mu, (rel_std |mu|)^2), mu the value in `params`."""
        names = _names(params, names)
        mu = params.values(names)
        return cls(params, names, mu, jnp.asarray(rel_std, mu.dtype) * jnp.abs(mu))

    def sample_values(self, key, n):
        z = jax.random.normal(key, (n, len(self.names)), self.loc.dtype)
        return self.loc + self.scale * z

    def mean(self):
        return self.loc

    def covariance(self):
        return jnp.diag(self.scale ** 2)

    @property
    def kurtosis(self) -> float:
        return 3.0


class LogNormal(AbstractDistribution):
    """Independent log-normal values: log theta_i ~ N(log_mean_i, log_std_i^2)."""

    params: TruckParams
    names: tuple[str, ...] = eqx.field(static=True)
    log_mean: Float[AnyArray, " params"]
    log_std: Float[AnyArray, " params"]

    def __init__(self, params: TruckParams, names: Sequence[str], log_mean, log_std):
        self.params = params
        self.names, self.log_mean, self.log_std = _centre_and_spread(
            params, names, log_mean, log_std, "LogNormal", ("log_mean", "log_std"))

    @classmethod
    def relative(cls, params: TruckParams, names: Sequence[str], cv) -> "LogNormal":
        """Mean at the value mu in `params` (which must be > 0) and coefficient of variation
        `cv` = std / mean: log_std^2 = log(1 + cv^2), log_mean = log mu - log_std^2 / 2."""
        names = _names(params, names)
        mu = params.values(names)
        if _concrete(mu) and not np.all(np.asarray(mu) > 0):
            bad = [f"{n} = {m} [{params.unit_of(n)}]" for n, m in zip(names, np.asarray(mu))
                   if not m > 0]
            raise ParameterError(f"LogNormal.relative needs positive values: {', '.join(bad)}")
        s2 = jnp.log1p(jnp.asarray(cv, mu.dtype) ** 2)
        return cls(params, names, jnp.log(mu) - s2 / 2, jnp.sqrt(s2))

    def sample_values(self, key, n):
        z = jax.random.normal(key, (n, len(self.names)), self.log_mean.dtype)
        return jnp.exp(self.log_mean + self.log_std * z)

    def mean(self):
        return jnp.exp(self.log_mean + self.log_std ** 2 / 2)

    def covariance(self):
        s2 = self.log_std ** 2
        return jnp.diag(jnp.expm1(s2) * jnp.exp(2 * self.log_mean + s2))

    @property
    def kurtosis(self) -> float:
        # the sigma points are symmetric and cannot follow the log-normal's skew; they use the
        # normal value 3 (the log-normal's is 3.16 at cv = 0.1 and 4.6 at cv = 0.3, so they
        # suit a spread of up to about 10 %)
        return 3.0


class MultivariateNormal(AbstractDistribution):
    """N(mean, cov) over the parameters `names` (SI units): correlated uncertainty, such as the
    estimate and covariance of a parameter fit. `cov` must be symmetric positive definite."""

    params: TruckParams
    names: tuple[str, ...] = eqx.field(static=True)
    loc: Float[AnyArray, " params"]
    cov: Float[AnyArray, "params params"]

    def __init__(self, params: TruckParams, names: Sequence[str], mean, cov):
        self.params = params
        self.names = _names(params, names)
        dtype = params.values(self.names).dtype
        self.loc = _vector(mean, self.names, "MultivariateNormal: mean", params, dtype)
        P = len(self.names)
        self.cov = jnp.asarray(cov, dtype)
        if self.cov.shape != (P, P):
            raise ParameterError(f"MultivariateNormal: cov must have shape {(P, P)} for "
                                 f"{self.names}, got {self.cov.shape}")
        if _concrete(self.cov):
            c = np.asarray(self.cov)
            units = ", ".join(f"{n} [{params.unit_of(n)}]" for n in self.names)
            if not np.allclose(c, c.T, rtol=1e-10, atol=0):
                raise ParameterError(f"MultivariateNormal: cov (over {units}) must be symmetric")
            if not np.all(np.linalg.eigvalsh(c) > 0):
                raise ParameterError(f"MultivariateNormal: cov (over {units}) must be positive "
                                     f"definite (for a parameter known exactly, leave it out "
                                     f"of names)")

    def sample_values(self, key, n):
        z = jax.random.normal(key, (n, len(self.names)), self.loc.dtype)
        return self.loc + z @ jnp.linalg.cholesky(self.cov).T

    def mean(self):
        return self.loc

    def covariance(self):
        return self.cov

    @property
    def kurtosis(self) -> float:
        return 3.0


def sigma_points(dist: AbstractDistribution, kappa: float | None = None):
    """The 2P + 1 sigma points of `dist` and their weights (the unscented transform, Julier &
    Uhlmann 1997): the mean, and mean +- sqrt(P + kappa) times the columns of the lower
    Cholesky factor of the covariance; weights kappa / (P + kappa) and 1 / (2 (P + kappa)).

    `kappa` defaults to `dist.kurtosis - P`, which matches the fourth marginal moment along
    every axis (kappa = 3 - P, Julier and Uhlmann's choice, for the normal family; 1.8 - P for
    the uniform, whose points then lie inside the box, at +-0.775 of its half-width).

    **Returns:** `(points (2P+1, P), weights (2P+1,))`; the first point is the mean.
    """
    mu, cov = dist.mean(), dist.covariance()
    P = mu.shape[0]
    kappa = float(dist.kurtosis - P) if kappa is None else kappa
    if not P + kappa > 0:
        raise InputError(f"sigma_points: P + kappa must be > 0, got P = {P}, kappa = {kappa}")
    L = jnp.linalg.cholesky(cov) * math.sqrt(P + kappa)
    if _concrete(L) and not np.all(np.isfinite(np.asarray(L))):
        raise ValueError("sigma_points: the covariance is not positive definite")
    points = jnp.concatenate([mu[None], mu + L.T, mu - L.T])
    w = jnp.full(2 * P + 1, 1 / (2 * (P + kappa)), mu.dtype).at[0].set(kappa / (P + kappa))
    return points, w
