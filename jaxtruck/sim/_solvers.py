"""Fixed-step solvers for ensembles: the classical fourth-order Runge-Kutta method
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

`simulate(..., solver=RK4(), dt0=dt, fixed_steps=n)` integrates with `rk4_scan` instead: the
same steps in a `lax.scan`, faster in a batch, saving at ts on the step grid.
"""

from typing import ClassVar

import diffrax as dfx
import jax
import jax.numpy as jnp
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


# the classical tableau is subdiagonal: stage i reads only stage i - 1, so a loop over the
# stages carries one slope (checked here, where the coefficients are read)
assert all(np.all(a[:-1] == 0.0) for a in _rk4_tableau.a_lower)
_SUB = np.array([0.0] + [float(a[-1]) for a in _rk4_tableau.a_lower])
_C = np.concatenate([[0.0], _rk4_tableau.c])
_B = np.asarray(_rk4_tableau.b_sol)


def rk4_scan(field, y0, t0, dt, n_steps: int, args, *, scan_stages: bool = False,
             unroll: int = 1, observe=None):
    """`(n_steps + 1, len(y0))`: y at t0, t0 + dt, ..., t0 + n_steps dt by the same RK4 as
    `RK4`, stepped by `lax.scan` instead of Diffrax's loop (no step-size logic, error estimate
    or dense output to carry): 1.05-1.2x faster in a batch on the 2-core machine
    (`benchmarks/README.md`). `field(t, y, args)`; `n_steps` is static.

    `scan_stages`: the four stages as a loop over one traced call of `field` (as Diffrax's
    Runge-Kutta solvers do), not four calls written out. XLA then compiles the vector field,
    and its derivative, once instead of four times, and a run is slower (the stages no
    longer fuse with each other); the states agree to round-off
    (`benchmarks/bench_stages.py` measures both).

    `unroll`: steps per iteration of the step loop (`lax.scan`'s `unroll`); the states are the
    same, compile time grows with it (`benchmarks/bench_stages.py --unroll` measures it).

    `observe(t, y)`: a pytree evaluated at every step point, returned stacked as
    `(ys, observed)` (leading axis n_steps + 1). It is evaluated inside the step, beside the
    step's first stage `field(t, y, args)`, so what it shares with the vector field (the
    model's forces, say) XLA computes once for both (not with `scan_stages`, where the stage
    is a loop of its own)."""
    tab = _rk4_tableau  # the same coefficients as the Diffrax solver, by construction

    seen = (lambda t, y: None) if observe is None else observe

    def unrolled(y, t):
        ks = [field(t, y, args)]
        here = seen(t, y)
        for c, a in zip(tab.c, tab.a_lower):
            dy = sum(float(ai) * k for ai, k in zip(a, ks) if ai != 0.0)
            ks.append(field(t + float(c) * dt, y + dt * dy, args))
        y = y + dt * sum(float(b) * k for b, k in zip(tab.b_sol, ks))
        return y, (y, here)

    def looped(y, t):
        def stage(carry, coef):
            k_prev, acc = carry
            a, c, b = coef[0], coef[1], coef[2]
            k = field(t + c * dt, y + dt * (a * k_prev), args)
            return (k, acc + b * k), None

        zero = jnp.zeros_like(y)
        here = seen(t, y)
        (_, acc), _ = jax.lax.scan(stage, (zero, zero), coefs)
        y = y + dt * acc
        return y, (y, here)

    coefs = jnp.asarray(np.stack([_SUB, _C, _B], -1), y0.dtype)  # per stage: a, c, b
    times = t0 + dt * jnp.arange(n_steps, dtype=y0.dtype)
    y_end, (ys, observed) = jax.lax.scan(looped if scan_stages else unrolled, y0, times,
                                         unroll=unroll)
    ys = jnp.concatenate([y0[None], ys])
    if observe is None:
        return ys
    last = observe(t0 + dt * n_steps, y_end)
    return ys, jax.tree.map(lambda a, b: jnp.concatenate([a, b[None]]), observed, last)
