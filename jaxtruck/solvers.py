"""Fixed-step solvers for ensembles (issue 8): the classical fourth-order Runge-Kutta method
as a Diffrax explicit Runge-Kutta solver, pure data on `diffrax.AbstractERK` like Diffrax's
own solvers.

Use it with fixed steps, `simulate(..., solver=RK4(), stepsize_controller=
diffrax.ConstantStepSize(), dt0=0.05)` (and so in `ensemble.rollout`), where a batch of
rollouts matters more than an error estimate: four evaluations of the vector field per step
against Tsit5's six (five with FSAL) plus rejected steps, and every sample of a `vmap` batch
takes the same steps. Its error is not controlled: measure it against the adaptive solve
(`benchmarks/run.py`'s work-precision table) before trusting a step size. It has no error
estimate (`b_error` is zero), so an adaptive step-size controller would never reject a step:
do not pair it with `PIDController`. Dense output is Hermite cubic from the end-point slopes
of each step (exact at the step ends, third order between them).
"""

from typing import ClassVar

import diffrax as dfx
import numpy as np


_rk4_tableau = dfx.ButcherTableau(
    a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
    b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
    b_error=np.zeros(4),
    c=np.array([0.5, 0.5, 1.0]),
)


class RK4(dfx.AbstractERK):
    """The classical Runge-Kutta method: 4th order, 4 stages, fixed steps only."""

    tableau: ClassVar[dfx.ButcherTableau] = _rk4_tableau
    interpolation_cls: ClassVar = dfx.ThirdOrderHermitePolynomialInterpolation.from_k

    def order(self, terms):
        del terms
        return 4
