"""The SciPy baseline: `scipy.integrate.solve_ivp` on the Python-float right-hand side of
`equations.rhs`, one rollout per call, ensembles and finite-difference sensitivities as a Python
loop of rollouts (what a NumPy user of the model would write)."""

import numpy as np
from scipy.integrate import solve_ivp

from .equations import constant_terms, rhs


def ramp_inputs(delta_final: float, ramp_time: float, kappa: float):
    """u(t) of the open-loop ramp steer: delta_f = delta_final min(t / ramp_time, 1) [rad],
    both drive slips `kappa` [-]."""
    def u(t):
        return (delta_final * min(t / ramp_time, 1.0), kappa, kappa)
    return u


def rollout(p: dict, x0, inputs, ts, *, rtol=1e-6, atol=1e-8, method="RK45"):
    """States `(len(ts), n)` at the times `ts` and the number of right-hand-side calls."""
    c = constant_terms(p)
    sol = solve_ivp(lambda t, x: rhs(x, inputs(t), p, constants=c), (ts[0], ts[-1]),
                    np.asarray(x0, float), method=method, t_eval=ts, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return sol.y.T, sol.nfev


def ensemble(p: dict, names, values, x0, inputs, ts, **kw) -> np.ndarray:
    """`(N, len(ts), n)`: one rollout per row of `values` (parameters `names`), in a loop."""
    out = []
    for row in np.asarray(values):
        q = dict(p)
        q.update(zip(names, map(float, row)))
        out.append(rollout(q, x0, inputs, ts, **kw)[0])
    return np.stack(out)


def sensitivities_fd(p: dict, names, x0, inputs, ts, *, rel_step=1e-6, **kw) -> np.ndarray:
    """`(len(ts), n, k)` d x / d p by forward differences (k + 1 rollouts)."""
    base = rollout(p, x0, inputs, ts, **kw)[0]
    cols = []
    for name in names:
        h = rel_step * abs(p[name])
        q = dict(p)
        q[name] = p[name] + h
        cols.append((rollout(q, x0, inputs, ts, **kw)[0] - base) / h)
    return np.stack(cols, -1)
