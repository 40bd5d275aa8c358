"""Small helpers every layer uses: the default float dtype and whether a value is concrete."""

import jax
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer


def as_float(x) -> jax.Array:
    """`x` as an array of the default float dtype (float64 with x64 enabled, else float32)."""
    return jnp.asarray(x, dtype=jnp.result_type(float))


def is_concrete(x) -> bool:
    """Whether `x` holds values that can be read on the host (not a tracer inside `jit`,
    `vmap` or `grad`)."""
    return not isinstance(x, Tracer)


def to_float(x) -> float:
    """A scalar array or number as a Python float."""
    return float(np.asarray(x))
