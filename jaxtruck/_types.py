"""The dtype and shape annotations of jaxtruck's signatures (jaxtyping), checked at test time
by jaxtyping's import hook with beartype. A dimension name means the same size everywhere in
one signature: `states` the flat state (24 for the nominal layout), `stations` the tyre
stations, `time` saved points, `samples` ensemble members, `windows` prediction windows,
`params` the parameters a study is taken with respect to."""

from typing import TYPE_CHECKING

import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int, Real


if TYPE_CHECKING:  # (as Diffrax's RealScalarLike, for the type checker)
    RealScalar = int | float | Array | np.ndarray
else:
    RealScalar = Real[ArrayLike, ""]
"""A real number: a Python or NumPy scalar, or a 0-d array (traced ones included)."""

AnyArray = Array | np.ndarray
"""A JAX or a NumPy array: what a result container holds and what users may build one from."""

FloatArray = Float[AnyArray, "..."]
"""A float array of any shape, JAX or NumPy."""

FloatLike = Float[ArrayLike, "..."]
"""A float array of any shape or a scalar, JAX, NumPy or Python."""

State = Float[AnyArray, " states"]
"""One flat state (`jaxtruck.STATE_NAMES`, or `state_names(params.axles)`)."""

Inputs = Float[AnyArray, " 3"]
"""The inputs (delta_f [rad], kappa_left [-], kappa_right [-])."""

StateLike = State
"""One flat state, JAX or NumPy."""

InputsLike = Inputs
"""The inputs, JAX or NumPy."""

Key = Array  # a `jax.random.key`

__all__ = ["AnyArray", "Array", "ArrayLike", "Bool", "Float", "FloatArray", "FloatLike", "Inputs",
           "InputsLike", "Int", "Key", "RealScalar", "State", "StateLike"]
