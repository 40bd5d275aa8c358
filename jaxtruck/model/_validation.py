"""The rules a parameter set must satisfy: on the host with one-line errors (`validate`), and
as a traceable flag per sample (`is_valid`), the same value rules in both."""

import jax
import jax.numpy as jnp
import numpy as np

from ._fields import TRACTOR, TRAILER, UNIT_NAMES, ParameterError, numeric_fields


def _modules(params):
    """(prefix, module) of every parameter module of the set, the set itself first."""
    return (("", params), ("tractor.", params.tractor), ("trailer.", params.trailer),
            ("fifth_wheel.", params.fifth_wheel), ("axles.", params.axles))


def check_value(name: str, v, unit: str, check: str) -> None:
    """Raise `ParameterError` unless the value `v` of `name` [unit] is finite and obeys
    `check` (`finite`, `nonneg`, `positive`)."""
    if not np.isfinite(v):
        raise ParameterError(f"{name} = {v} [{unit}] is not finite")
    if check == "positive" and not v > 0:
        raise ParameterError(f"{name} = {v} [{unit}] must be > 0")
    if check == "nonneg" and not v >= 0:
        raise ParameterError(f"{name} = {v} [{unit}] must be >= 0")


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
    if not x[(unit == TRACTOR) & steered].mean() > x[(unit == TRACTOR) & ~steered].mean():
        raise ParameterError("axles.x [m]: the tractor's steered groups must lie ahead of its "
                             "rear groups")
    loads, F_K = params.axle_loads(np)
    if not F_K > 0:
        raise ParameterError(
            f"axle layout cannot carry the trailer: kingpin load {F_K:.0f} N <= 0 (trailer.x_G"
            f" = {float(params.trailer.x_G)} m must lie between the hitch and the trailer axles)")
    for nm, L in zip(a.names, loads):
        if not L > 0:
            raise ParameterError(
                f"axle layout cannot carry the load: static load of axle group {nm!r} is "
                f"{L:.0f} N <= 0 (check axles.{nm}.x [m] and tractor.x_G [m]; axles behind "
                f"the hitch have negative x)")


def is_valid(params) -> jax.Array:
    """The value rules of `validate` as a traceable boolean scalar (see
    `TruckParams.is_valid`)."""
    ok = jnp.array(True)
    for _, module in _modules(params):
        for f in numeric_fields(module):
            v = jnp.asarray(getattr(module, f.name))
            rule = {"positive": v > 0, "nonneg": v >= 0}.get(f.metadata["check"], True)
            ok = ok & jnp.all(jnp.isfinite(v) & rule)
    for uname in UNIT_NAMES:
        u = getattr(params, uname)
        ok = ok & (u.Ixx * u.Izz > u.Ixz ** 2) & (u.x_front > u.x_rear)
    a = params.axles
    unit, steered = np.asarray(a.unit), np.asarray(a.steered)
    front, rear = (unit == TRACTOR) & steered, (unit == TRACTOR) & ~steered
    ok = ok & (jnp.mean(a.x[front]) > jnp.mean(a.x[rear]))
    loads, F_K = params.axle_loads(jnp)
    return ok & jnp.all(loads > 0) & (F_K > 0)
