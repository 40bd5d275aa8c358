"""The rules a parameter set must satisfy: on the host with one-line errors (`validate`), and
as a traceable flag per sample (`is_valid`), the same value rules in both.

Every value has a physical range (`RANGES`: outside it the number cannot describe a truck, most
often a unit slip such as a CoG height in cm or a mass in tonnes; an error) and a typical range
of road tractors and semitrailers (outside it `validate` warns with `ParameterWarning`, and
the run goes on).
"""

import math
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._fields import TRACTOR, TRAILER, UNIT_NAMES, ParameterError, numeric_fields


class ParameterWarning(UserWarning):
    """A parameter value outside the typical range of road tractor-semitrailers (`RANGES`):
    allowed, but worth a second look (a unit slip, a typo)."""


class Range(NamedTuple):
    """The physical range (`low`, `high`: an error outside) and the typical range
    (`typical_low`, `typical_high`: a warning outside) of a parameter, in its SI unit."""

    low: float
    high: float
    typical_low: float
    typical_high: float


_INF = math.inf
RANGES: dict[str, Range] = {
    "g": Range(0.0, 100.0, 9.7, 9.9),
    "rho": Range(0.0, 5.0, 0.9, 1.5),
    "h_H": Range(0.0, 3.0, 0.8, 1.6),
    "c1": Range(0.0, 0.5, 0.0, 0.02),
    "c2": Range(0.0, 1e-3, 0.0, 2e-5),
    "mu": Range(0.0, 3.0, 0.05, 1.3),
    "tractor.m": Range(0.0, 1e5, 2e3, 2e4),
    "trailer.m": Range(0.0, 2e5, 1e3, 5e4),
    "tractor.x_G": Range(-20.0, 20.0, -1.0, 5.0),
    "trailer.x_G": Range(-30.0, 30.0, -13.0, -1.0),
    "h": Range(0.0, 5.0, 0.5, 2.5),
    "Ixx": Range(0.0, 1e7, 1e3, 2e5),
    "Iyy": Range(0.0, 1e8, 5e3, 2e6),
    "Izz": Range(0.0, 1e8, 5e3, 2e6),
    "Ixz": Range(-1e7, 1e7, -5e4, 5e4),
    "cdA": Range(0.0, 50.0, 0.0, 12.0),
    "x_a": Range(-30.0, 30.0, -15.0, 8.0),
    "h_a": Range(0.0, 6.0, 0.5, 4.5),
    "x_front": Range(-30.0, 30.0, -5.0, 8.0),
    "x_rear": Range(-30.0, 30.0, -17.0, 1.0),
    "width": Range(0.0, 5.0, 1.8, 2.6),
    "fifth_wheel.k5": Range(0.0, 1e9, 0.0, 2e7),
    "fifth_wheel.c5": Range(0.0, 1e8, 0.0, 3e5),
    "axles.x": Range(-30.0, 30.0, -16.0, 6.0),
    "axles.b": Range(0.0, 4.0, 1.5, 2.6),
    "axles.w": Range(0.0, 4.0, 0.4, 2.4),
    "axles.k": Range(0.0, 1e9, 5e4, 5e6),
    "axles.c": Range(0.0, 1e8, 1e3, 3e5),
    "axles.k_arb": Range(0.0, 1e9, 0.0, 5e6),
    "axles.C_alpha": Range(0.0, 1e8, 5e4, 2e6),
    "axles.C_kappa": Range(0.0, 1e9, 5e4, 5e6),
    "axles.sigma": Range(0.0, 10.0, 0.1, 2.0),
}
"""Physical and typical range [SI unit] by dotted name; a unit field's entry without the unit
(`h`) serves both units, an `axles.` entry every axle group. The typical ranges span road
tractors (2 to 20 t, CoG 0.5 to 2.5 m high) and semitrailers (1 to 50 t); the physical ones
are loose bounds (a CoG higher than 5 m, a mass above 200 t, a track wider than 4 m)."""


def range_of(name: str) -> Range | None:
    """The `Range` of a dotted parameter name (`trailer.h`, `axles.trailer.C_alpha`)."""
    if name in RANGES:
        return RANGES[name]
    head, _, field = name.rpartition(".")
    if head.startswith("axles"):
        return RANGES.get(f"axles.{field}")
    return RANGES.get(field)


def _field_range(prefix: str, field: str) -> Range | None:
    key = prefix + field
    if prefix == "axles.":
        return RANGES.get(key)
    return RANGES.get(key, RANGES.get(field))


def _modules(params):
    """(prefix, module) of every parameter module of the set, the set itself first."""
    return (("", params), ("tractor.", params.tractor), ("trailer.", params.trailer),
            ("fifth_wheel.", params.fifth_wheel), ("axles.", params.axles))


def check_value(name: str, v, unit: str, check: str) -> None:
    """Raise `ParameterError` unless the value `v` of `name` [unit] is finite, obeys `check`
    (`finite`, `nonneg`, `positive`) and lies in its physical range; warn
    (`ParameterWarning`) outside its typical range."""
    if not np.isfinite(v):
        raise ParameterError(f"{name} = {v} [{unit}] is not finite")
    if check == "positive" and not v > 0:
        raise ParameterError(f"{name} = {v} [{unit}] must be > 0")
    if check == "nonneg" and not v >= 0:
        raise ParameterError(f"{name} = {v} [{unit}] must be >= 0")
    r = range_of(name)
    if r is None:
        return
    if not r.low <= v <= r.high:
        raise ParameterError(f"{name} = {float(v):g} [{unit}] is outside the physical range "
                             f"{r.low:g} to {r.high:g} [{unit}]; is it in another unit? (SI "
                             f"units throughout)")
    if not r.typical_low <= v <= r.typical_high:
        warnings.warn(ParameterWarning(
            f"{name} = {float(v):g} [{unit}] is outside the typical range {r.typical_low:g} "
            f"to {r.typical_high:g} [{unit}] of road tractor-semitrailers; check the value and "
            f"its unit"), stacklevel=4)


def validate(params) -> None:
    """Check every value and the axle layout of a concrete parameter set; raise
    `ParameterError` naming the parameter and its unit."""
    host = jax.device_get(params)  # one transfer for the whole tree
    for prefix, module in _modules(host):
        is_axles = module is host.axles
        for f in numeric_fields(module):
            v = np.asarray(getattr(module, f.name))
            names = ([f"axles.{g}.{f.name}" for g in host.axles.names] if is_axles
                     else [prefix + f.name])
            if v.shape != (len(names),) * is_axles:
                raise ParameterError(f"{prefix}{f.name} [{f.metadata['unit']}] must have "
                                     f"shape {(len(names),) * is_axles}, got {v.shape}")
            for name, vi in zip(names, np.atleast_1d(v)):
                check_value(name, vi, f.metadata["unit"], f.metadata["check"])
    for uname in UNIT_NAMES:
        u = getattr(host, uname)
        if not float(u.Ixx) * float(u.Izz) > float(u.Ixz) ** 2:
            raise ParameterError(f"{uname}.Ixz = {float(u.Ixz)} [kg m^2]: the inertia tensor "
                                 f"is not positive definite (need Ixx Izz > Ixz^2)")
    validate_layout(host)


def validate_layout(params) -> None:
    """The structural rules of the axle layout and the outlines, and that every axle group and
    the kingpin carry a positive static load."""
    a = params.axles
    unit = np.asarray(a.unit)
    steered, driven = np.asarray(a.steered), np.asarray(a.driven)
    if steered[unit == TRAILER].any() or driven[unit == TRAILER].any():
        raise ParameterError("axles: only tractor axle groups can be steered or driven")
    if not steered[unit == TRACTOR].any():
        raise ParameterError("axles: the tractor needs a steered axle group")
    if steered[unit == TRACTOR].all():
        raise ParameterError("axles: the tractor needs an unsteered (rear) axle group")
    if not (unit == TRAILER).any():
        raise ParameterError("axles: the trailer needs at least one axle group")
    for uname in UNIT_NAMES:
        u = getattr(params, uname)
        if not float(u.x_front) > float(u.x_rear):
            raise ParameterError(f"{uname}.x_front [m] must lie ahead of {uname}.x_rear [m]")
    x = np.asarray(a.x)
    for nm, xi in zip(np.asarray(a.names)[unit == TRAILER], x[unit == TRAILER]):
        if not xi < 0:
            raise ParameterError(
                f"axles.{nm}.x = {float(xi):g} [m]: a trailer axle group must lie behind the "
                f"hitch (x < 0), and trailer.x_G [m] between the hitch and the trailer axles")
    if not x[(unit == TRACTOR) & steered].mean() > x[(unit == TRACTOR) & ~steered].mean():
        raise ParameterError("axles.x [m]: the tractor's steered groups must lie ahead of its "
                             "rear groups")
    loads, F_K = params.axle_loads(np)
    if not F_K > 0:
        raise ParameterError(
            f"axle layout cannot carry the trailer: kingpin load {F_K:.0f} N <= 0 (trailer.x_G"
            f" = {float(params.trailer.x_G)} m must lie between the hitch and the trailer axles)")
    for nm, L, u in zip(a.names, loads, unit):
        if not L > 0:
            body = UNIT_NAMES[u]
            raise ParameterError(
                f"axle layout cannot carry the load: static load of axle group {nm!r} is "
                f"{L:.0f} N <= 0 (check axles.{nm}.x [m] and {body}.x_G [m]; axles behind "
                f"the hitch have negative x)")


def is_valid(params) -> jax.Array:
    """The value rules of `validate` as a traceable boolean scalar (see
    `TruckParams.is_valid`)."""
    ok = jnp.array(True)
    for prefix, module in _modules(params):
        for f in numeric_fields(module):
            v = jnp.asarray(getattr(module, f.name))
            rule = {"positive": v > 0, "nonneg": v >= 0}.get(f.metadata["check"], True)
            r = _field_range(prefix, f.name)
            if r is not None:
                rule = rule & (v >= r.low) & (v <= r.high)
            ok = ok & jnp.all(jnp.isfinite(v) & rule)
    for uname in UNIT_NAMES:
        u = getattr(params, uname)
        ok = ok & (u.Ixx * u.Izz > u.Ixz ** 2) & (u.x_front > u.x_rear)
    a = params.axles
    unit, steered = np.asarray(a.unit), np.asarray(a.steered)
    front, rear = (unit == TRACTOR) & steered, (unit == TRACTOR) & ~steered
    ok = ok & (jnp.mean(a.x[front]) > jnp.mean(a.x[rear])) & jnp.all(a.x[unit == TRAILER] < 0)
    loads, F_K = params.axle_loads(jnp)
    return ok & jnp.all(loads > 0) & (F_K > 0)
