"""The CasADi baselines, on the SX graph of `equations.rhs` with the open-loop ramp-steer input
written into it and the varied parameters `free` as symbols:

- `cvodes`: `integrator('cvodes')` over an output grid (single rollouts), and its Jacobian
  with respect to the parameters (CVODES forward sensitivities: CasADi differentiates the
  integrator by forward sensitivity equations when the parameters are few);
- `rk4_c`: a fixed-step RK4 rollout (`mapaccum` of one SX step), generated as C, compiled with
  the system C compiler (`-O3 -march=native`), loaded back with `casadi.external`, and mapped
  over samples on threads (`Function.map(N, "thread", n_threads)`): the community's fast path
  for ensembles.

CasADi and a C compiler are benchmark extras (`pip install -e ".[bench]"`)."""

import os
import shutil
import subprocess

import casadi as ca
import numpy as np

from .equations import casadi_ops, rhs


def symbolic_model(p: dict, free, delta_final: float, ramp_time: float, kappa: float):
    """(x, t, theta, x') as SX: the model under the open-loop ramp steer of `ramp_inputs`."""
    n = 18 + 2 * len(p["groups"])
    x, t, theta = ca.SX.sym("x", n), ca.SX.sym("t"), ca.SX.sym("theta", len(free))
    q = dict(p)
    q.update({name: theta[i] for i, name in enumerate(free)})
    u = (delta_final * ca.fmin(t / ramp_time, 1.0), kappa, kappa)
    xd = ca.vertcat(*rhs([x[i] for i in range(n)], u, q, casadi_ops()))
    return x, t, theta, xd


def rhs_function(p: dict, free=(), **inputs) -> ca.Function:
    """f(x, t, theta) -> x' (for the equality test and the op count)."""
    x, t, theta, xd = symbolic_model(p, free, **inputs)
    return ca.Function("f", [x, t, theta], [xd])


def cvodes(p: dict, free, ts, *, rtol=1e-6, atol=1e-8, **inputs) -> ca.Function:
    """F(x0, theta) -> states `(n, len(ts) - 1)` at ts[1:] by CVODES. CasADi's default for
    `cvodes` is BDF with Newton iterations (for stiff problems); this model is not stiff, so
    the non-stiff choice, Adams with functional iteration, is used (BDF was not timed)."""
    x, t, theta, xd = symbolic_model(p, free, **inputs)
    dae = {"x": x, "t": t, "p": theta, "ode": xd}
    opts = {"abstol": atol, "reltol": rtol, "linear_multistep_method": "adams",
            "nonlinear_solver_iteration": "functional", "max_num_steps": 100_000}
    F = ca.integrator("F", "cvodes", dae, float(ts[0]), [float(v) for v in ts[1:]], opts)
    x0, th = ca.MX.sym("x0", x.numel()), ca.MX.sym("th", theta.numel())
    return ca.Function("rollout", [x0, th], [F(x0=x0, p=th)["xf"]])


def cvodes_sensitivities(rollout: ca.Function) -> ca.Function:
    """S(x0, theta) -> (states, d vec(states) / d theta) through the integrator (forward
    sensitivities)."""
    x0 = ca.MX.sym("x0", rollout.size1_in(0))
    th = ca.MX.sym("th", rollout.size1_in(1))
    xs = rollout(x0, th)
    return ca.Function("sens", [x0, th], [xs, ca.jacobian(ca.vec(xs), th)])


def rk4_c(p: dict, free, dt: float, n_steps: int, directory: str, **inputs) -> ca.Function:
    """The compiled fixed-step RK4 rollout R(x0, theta) -> states `(n, n_steps)` after each
    step. Generated into `directory` and compiled there; raises `RuntimeError` without a C
    compiler."""
    cc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if cc is None:
        raise RuntimeError("no C compiler (gcc or cc) on PATH")
    x, t, theta, xd = symbolic_model(p, free, **inputs)
    f = ca.Function("f", [x, t, theta], [xd])
    h = dt
    k1 = f(x, t, theta)
    k2 = f(x + h / 2 * k1, t + h / 2, theta)
    k3 = f(x + h / 2 * k2, t + h / 2, theta)
    k4 = f(x + h * k3, t + h, theta)
    step = ca.Function("step", [x, t, theta], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    acc = step.mapaccum("acc", n_steps)
    x0, th = ca.MX.sym("x0", x.numel()), ca.MX.sym("th", theta.numel())
    times = ca.DM(np.arange(n_steps) * dt).T
    rollout = ca.Function("rk4_rollout", [x0, th], [acc(x0, times, ca.repmat(th, 1, n_steps))])
    os.makedirs(directory, exist_ok=True)
    src = "rk4_rollout.c"
    cwd = os.getcwd()
    try:
        os.chdir(directory)
        rollout.generate(src)
        lib = os.path.abspath("rk4_rollout.so")
        subprocess.run([cc, "-O3", "-march=native", "-fPIC", "-shared", src, "-o", lib],
                       check=True, capture_output=True)
    finally:
        os.chdir(cwd)
    return ca.external("rk4_rollout", lib)


def mapped(rollout: ca.Function, n: int, threads: int = 2) -> ca.Function:
    """The rollout over n samples (columns of x0 and theta) on `threads` threads."""
    return rollout.map(n, "thread", threads)
