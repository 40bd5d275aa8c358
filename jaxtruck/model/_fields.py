"""What a parameter field carries (unit, meaning, validation rule), the paper's parameters, and
dotted names (`trailer.m`, `axles.trailer.C_alpha`, `axles.C_alpha[2]`) resolved to leaves.

Every numeric field of the parameter modules is made by `param(unit, doc, check)`: its
metadata feed the error messages, the TOML writer and the docstrings' field lists.
"""

import dataclasses
import difflib
import re

import equinox as eqx

from .._core import as_float
from .._errors import InputError


TRACTOR = 0
"""Index of the tractor in per-unit arrays (`Unit`, `AxleGroups.unit`)."""
TRAILER = 1
"""Index of the semitrailer in per-unit arrays."""
UNIT_NAMES = ("tractor", "trailer")

PAPER_PARAMETERS = ("trailer.m", "trailer.h", "trailer.Ixx", "trailer.Izz",
                    "axles.trailer.C_alpha", "axles.trailer.sigma")
"""The paper's six parameters (its Table II and section V-A): the trailer's mass, CoG height,
roll and yaw inertia, and the trailer axle group's cornering stiffness and relaxation length.
Their nominal values are the paper's; every other nominal value is chosen (`source_of`)."""


ROLL_LIMIT_DEG = 4.0
"""The paper's rollover threshold of the trailer's roll angle (its section V-B) [deg]."""


def source_of(name: str) -> str:
    """`S` (the paper) or `C` (chosen by jaxtruck; docs/model.md §8 gives the reason for each
    value) for a nominal parameter's dotted name."""
    return "S" if name in PAPER_PARAMETERS else "C"


class ParameterError(InputError):
    """A parameter value or layout that the model cannot use; the message names the parameter."""


def param(unit: str, doc: str, check: str = "finite"):
    """A numeric field: its unit, meaning and validation rule (`finite`, `nonneg`,
    `positive`)."""
    return eqx.field(converter=as_float, metadata=dict(unit=unit, doc=doc, check=check))


def numeric_fields(module) -> list:
    """The dataclass fields of `module` (a parameter module or class) made by `param`."""
    return [f for f in dataclasses.fields(module) if "unit" in f.metadata]


def document(cls):
    """Append a field list (name, unit, meaning) to the class docstring, from the metadata."""
    rows = [f"- `{f.name}` [{f.metadata['unit']}]: {f.metadata['doc']}"
            for f in numeric_fields(cls)]
    cls.__doc__ = (cls.__doc__ or "") + "\n\n    **Fields:**\n\n    " + "\n    ".join(rows) + "\n"
    return cls


def resolve(params, name: str):
    """(getter of the leaf array, index into it or None, dataclass field) for a dotted name of
    the parameter set `params`."""
    parts = name.split(".")

    def field_of(module, fname, full):
        for f in numeric_fields(module):
            if f.name == fname:
                return f
        raise ParameterError(unknown_name(params, full))

    if len(parts) == 1:
        f = field_of(params, parts[0], name)
        return (lambda p: getattr(p, parts[0])), None, f
    if parts[0] == "axles":
        return _resolve_axles(params, name, parts, field_of)
    if len(parts) == 2 and parts[0] in ("tractor", "trailer", "fifth_wheel"):
        f = field_of(getattr(params, parts[0]), parts[1], name)
        return (lambda p: getattr(getattr(p, parts[0]), parts[1])), None, f
    raise ParameterError(unknown_name(params, name))


def _resolve_axles(params, name, parts, field_of):
    a = params.axles
    if len(parts) == 3:  # axles.<group>.<field>
        if parts[1] not in a.names:
            raise ParameterError(f"unknown axle group {parts[1]!r} in {name!r}; groups: "
                                 f"{', '.join(a.names)}")
        f = field_of(a, parts[2], name)
        return (lambda p: getattr(p.axles, parts[2])), a.names.index(parts[1]), f
    m = re.fullmatch(r"(\w+)\[(\d+)\]", parts[1]) if len(parts) == 2 else None
    if m:  # axles.<field>[i]
        f = field_of(a, m.group(1), name)
        i = int(m.group(2))
        if i >= a.n:
            raise ParameterError(f"{name!r}: index {i} out of range for {a.n} axle groups")
        return (lambda p: getattr(p.axles, m.group(1))), i, f
    raise ParameterError(f"axle parameters are named axles.<group>.<field> or "
                         f"axles.<field>[i], got {name!r}")


def unknown_name(params, name: str) -> str:
    """The message for an unknown parameter name: the closest names, and where to see all."""
    names = params.leaf_names()
    close = difflib.get_close_matches(name, names, n=3, cutoff=0.6)
    hint = f"did you mean {' or '.join(close)}? " if close else ""
    return (f"unknown parameter {name!r}; {hint}the {len(names)} names (SI units) are "
            f"params.leaf_names(), or `jaxtruck params`")
