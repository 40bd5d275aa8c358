"""`SolveConfig`: how a run is integrated, as one typed object that every study passes on
(ensembles, predictions, the speed adaptation, parameter estimation).

It holds what Diffrax's `diffeqsolve` needs besides the equations: the solver, the step-size
control (`rtol`, `atol` of the default PID controller, or a controller of one's own), the
first step `dt0`, the step limit, the adjoint (how a solve is differentiated) and, for
ensembles, `fixed_steps` (the classical RK4 in a `lax.scan`). It is a pytree like any other
argument of a jitted function: Python numbers in it are compile-time constants (a new
tolerance compiles anew), arrays are traced.
"""

import math
import numbers

import diffrax as dfx
import equinox as eqx
import numpy as np

from .._core import is_concrete
from .._errors import InputError
from .._types import RealScalar
from ._solvers import RK4


class SolveConfig(eqx.Module):
    """How a run is integrated.

    - `solver`: a Diffrax solver (default `diffrax.Tsit5()`, explicit and adaptive).
    - `rtol`, `atol`: the tolerances of the default step-size controller,
      `diffrax.PIDController(rtol, atol)` [-, state units].
    - `stepsize_controller`: replaces that controller (e.g. `diffrax.ConstantStepSize()` with
      `dt0`, for fixed steps); `rtol` and `atol` are then unused.
    - `dt0` [s]: the first step (None: Diffrax chooses).
    - `max_steps`: the solver's step limit (a run that needs more fails: `Trajectory.success`).
    - `adjoint`: how a solve is differentiated; default
      `diffrax.RecursiveCheckpointAdjoint(checkpoints=max_steps)` (reverse mode, one
      checkpoint per step); `diffrax.ForwardMode()` for `jax.jacfwd`.
    - `fixed_steps`: with `solver=RK4()` and `dt0`, exactly this many RK4 steps of `dt0` in a
      `lax.scan` (`rk4_scan`) instead of Diffrax's loop; save times must lie on that grid.
    - `scan_stages`: with `fixed_steps`, the four RK4 stages as a loop over one call of the
      vector field: XLA compiles the field, and its derivative, once per step instead of
      four times. Compilation is about 1.8-2.8 times faster and a run up to 16 % slower
      (`benchmarks/bench_stages.py`), so it pays where compiling dominates (gradients,
      short runs; the learning environment's default). Default False: the four calls
      written out.
    - `unroll`: with `fixed_steps`, RK4 steps per iteration of the step loop (`lax.scan`'s
      `unroll`, default 1). The states are the same; what it buys is measured by
      `benchmarks/bench_stages.py --unroll` (the performance page).

    `SolveConfig(rtol=1e-8, atol=1e-10)`; `config.replace(solver=RK4(), dt0=0.05)` for a
    variant.
    """

    solver: dfx.AbstractSolver = eqx.field(default_factory=dfx.Tsit5)
    rtol: RealScalar = 1e-6
    atol: RealScalar = 1e-8
    stepsize_controller: dfx.AbstractStepSizeController | None = None
    dt0: RealScalar | None = None
    max_steps: int = eqx.field(static=True, default=16_384)
    adjoint: dfx.AbstractAdjoint | None = None
    fixed_steps: int | None = eqx.field(static=True, default=None)
    scan_stages: bool = eqx.field(static=True, default=False)
    unroll: int = eqx.field(static=True, default=1)

    def __check_init__(self):
        for name, unit in (("rtol", "-"), ("atol", "state units"), ("dt0", "s")):
            v = getattr(self, name)
            if v is None or not is_concrete(v):
                continue
            if not (np.ndim(v) == 0 and math.isfinite(float(v)) and float(v) > 0):
                raise InputError(f"SolveConfig: {name} = {v!r} [{unit}] must be a number > 0")
        if not (isinstance(self.max_steps, numbers.Integral) and self.max_steps >= 1):
            raise InputError(f"SolveConfig: max_steps = {self.max_steps!r} must be an integer "
                             f">= 1")
        if (isinstance(self.unroll, bool) or not isinstance(self.unroll, numbers.Integral)
                or self.unroll < 1):
            raise InputError(f"SolveConfig: unroll = {self.unroll!r} [steps] must be an "
                             f"integer >= 1")
        if self.fixed_steps is not None:
            if (not isinstance(self.solver, RK4) or self.dt0 is None
                    or not isinstance(self.fixed_steps, numbers.Integral)
                    or self.fixed_steps < 1):
                raise InputError(
                    "SolveConfig: fixed_steps needs solver=RK4(), a step dt0 [s] and fixed_steps "
                    f">= 1 (got solver={self.solver!r}, dt0={self.dt0!r}, "
                    f"fixed_steps={self.fixed_steps!r})")

    @property
    def controller(self) -> dfx.AbstractStepSizeController:
        """The step-size controller: `stepsize_controller`, or `PIDController(rtol, atol)`."""
        if self.stepsize_controller is not None:
            return self.stepsize_controller
        return dfx.PIDController(rtol=self.rtol, atol=self.atol)

    @property
    def resolved_adjoint(self) -> dfx.AbstractAdjoint:
        """The adjoint: `adjoint`, or one checkpoint per possible step."""
        if self.adjoint is not None:
            return self.adjoint
        # One checkpoint per possible step. With the default (about sqrt(2 max_steps))
        # checkpoints, diffrax 0.7.2 (equinox 0.13.8, jax 0.10.2) returned reverse-mode
        # gradients 1-2 % wrong for solves longer than the checkpoints with SaveAt(ts)
        # (measured on a damped oscillator against forward mode, DirectAdjoint and finite
        # differences; tests/test_closed_loop.py checks it on a 1200-step closed loop).
        return dfx.RecursiveCheckpointAdjoint(checkpoints=self.max_steps)

    def replace(self, **changes) -> "SolveConfig":
        """A copy with the fields `changes` replaced (checked again)."""
        unknown = sorted(set(changes) - set(FIELDS))
        if unknown:
            raise InputError(f"SolveConfig has no field {', '.join(unknown)}; fields: "
                             f"{', '.join(FIELDS)}")
        return SolveConfig(**{**{k: getattr(self, k) for k in FIELDS}, **changes})


FIELDS = ("solver", "rtol", "atol", "stepsize_controller", "dt0", "max_steps", "adjoint",
          "fixed_steps", "scan_stages", "unroll")
"""The fields of `SolveConfig`, in order."""


def solve_config(solve: "SolveConfig | None", where: str, legacy: dict,
                 default: "SolveConfig | None" = None) -> SolveConfig:
    """The `SolveConfig` of a call that takes `solve=` and, for one minor version, the solver
    keywords it took before (`rtol=...`, `solver=...`; a `DeprecationWarning`): `legacy`
    replaces the fields of `solve` (default `default`, else `SolveConfig()`)."""
    import warnings

    if isinstance(solve, dict):  # the form of 0.9: a dict of simulate keywords
        legacy, solve = {**solve, **legacy}, None
    base = solve if solve is not None else (SolveConfig() if default is None else default)
    if not isinstance(base, SolveConfig):
        raise InputError(f"{where}: solve must be a SolveConfig, got {type(base).__name__}")
    if not legacy:
        return base
    unknown = sorted(set(legacy) - set(FIELDS))
    if unknown:
        raise InputError(f"{where}: unknown solver keyword {', '.join(unknown)}; "
                         f"SolveConfig fields: {', '.join(FIELDS)}")
    warnings.warn(f"{where}: solver keywords ({', '.join(sorted(legacy))}) are deprecated; "
                  f"pass solve=SolveConfig(...) instead", DeprecationWarning, stacklevel=3)
    return base.replace(**legacy)
