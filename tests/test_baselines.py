"""The benchmark baselines (`benchmarks/baselines/`) integrate jaxtruck's equations: the
scalar-arithmetic model equals `jaxtruck.rhs` at random states, as Python floats (the SciPy
baseline) and as a CasADi SX graph (CVODES and the generated-C RK4), and the compiled C RK4
rollout equals jaxtruck's own RK4 rollout. CasADi and a C compiler are benchmark extras: their
tests skip cleanly without them."""

import shutil
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt


sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
from baselines.equations import jaxtruck_parameters, rhs, static_preloads  # noqa: E402


LAYOUTS = {"nominal": jt.TruckParams.nominal(), "five-axle": jt.TruckParams.nominal_five_axles()}


def random_states(params, n, seed):
    """States around straight running at 10-30 m/s with large angles, rates and slips, and
    inputs with steering up to 0.15 rad and slips up to 0.05."""
    rng = np.random.default_rng(seed)
    x0 = np.asarray(jt.straight_running(params, 20.0))
    k = params.axles.n_stations
    spread = np.r_[5.0, 1.0, [20.0] * 4, [0.3] * 6, [0.1] * 6, [0.1] * k]
    xs = x0 + rng.uniform(-1, 1, (n, x0.size)) * spread
    us = rng.uniform(-1, 1, (n, 3)) * np.array([0.15, 0.05, 0.05])
    return xs, us


def rel_err(a, b):
    return float(np.max(np.abs(np.asarray(a, float) - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_static_preloads_equal_jaxtruck(layout):
    p = LAYOUTS[layout]
    np.testing.assert_allclose(static_preloads(jaxtruck_parameters(p)),
                               np.asarray(p.static_preloads()), rtol=1e-13)


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_scalar_model_equals_rhs(layout):
    p = LAYOUTS[layout]
    d = jaxtruck_parameters(p)
    f = jt.rhs  # plain jnp call: x64 is on in the tests
    for x, u in zip(*random_states(p, 20, seed=0)):
        b = np.asarray(f(jnp.asarray(x), jnp.asarray(u), p))
        a = rhs(list(x), list(u), d)
        assert rel_err(a, b) < 1e-10, (x, u)


def test_scipy_rollout_matches_simulate():
    """The SciPy baseline's ramp steer (tight tolerances) against jaxtruck's open-loop run."""
    from baselines import scipy_baseline as sb

    p = jt.TruckParams.nominal()
    v, delta, kappa = 50 / 3.6, np.radians(8.0), 0.002
    ts = np.linspace(0.0, 5.0, 51)
    x0 = np.asarray(jt.straight_running(p, v))
    xs, _ = sb.rollout(jaxtruck_parameters(p), x0, sb.ramp_inputs(delta, 5.0, kappa), ts,
                       rtol=1e-11, atol=1e-11, method="DOP853")
    ctrl = jt.OpenLoop(steer=jt.Ramp(delta, 5.0), kappa_left=jt.Constant(kappa),
                       kappa_right=jt.Constant(kappa))
    sc = jt.Scenario(name="ramp", duration=5.0, speed=v, controller=ctrl)
    ref = np.asarray(jt.simulate(jt.TractorSemitrailer(), sc, p, ts=ts, rtol=1e-11,
                                 atol=1e-11, outputs=False).x)
    scale = np.maximum(np.abs(ref).max(0), 1e-9)
    assert float(np.max(np.abs(xs - ref) / scale)) < 1e-7


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_casadi_graph_equals_rhs(layout):
    pytest.importorskip("casadi", reason="CasADi is a benchmark extra")
    from baselines import casadi_baseline as cb

    p = LAYOUTS[layout]
    d = jaxtruck_parameters(p)
    delta, ramp, kappa = 0.1, 5.0, 0.01
    free = ("trailer.m", f"axles.{p.axles.names[-1]}.C_alpha")  # symbols: F_0 follows m
    f = cb.rhs_function(d, free, delta_final=delta, ramp_time=ramp, kappa=kappa)
    rng = np.random.default_rng(1)
    for x, _ in zip(*random_states(p, 10, seed=2)):
        t = float(rng.uniform(0.0, 6.0))
        theta = np.array([d[n] for n in free]) * rng.uniform(0.8, 1.2, 2)
        q = p.update(dict(zip(free, theta)))
        u = jnp.array([delta * min(t / ramp, 1.0), kappa, kappa])
        b = np.asarray(jt.rhs(jnp.asarray(x), u, q))
        a = np.asarray(f(x, t, theta)).ravel()
        assert rel_err(a, b) < 1e-10


def test_compiled_c_rk4_equals_jaxtruck_rk4(tmp_path):
    pytest.importorskip("casadi", reason="CasADi is a benchmark extra")
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler")
    import diffrax as dfx
    from baselines import casadi_baseline as cb

    from jaxtruck.sim import RK4

    p = jt.TruckParams.nominal()
    d = jaxtruck_parameters(p)
    v, delta, kappa, dt, n = 50 / 3.6, np.radians(8.0), 0.002, 0.05, 40
    free = ("trailer.Izz",)
    f = cb.rk4_c(d, free, dt, n, str(tmp_path), delta_final=delta, ramp_time=5.0, kappa=kappa)
    x0 = np.asarray(jt.straight_running(p, v))
    xc = np.asarray(f(x0, [d["trailer.Izz"]])).T  # (n, 24): after each step
    ctrl = jt.OpenLoop(steer=jt.Ramp(delta, 5.0), kappa_left=jt.Constant(kappa),
                       kappa_right=jt.Constant(kappa))
    sc = jt.Scenario(name="ramp", duration=n * dt, speed=v, controller=ctrl)
    ts = dt * np.arange(1, n + 1)
    xj = np.asarray(jt.simulate(jt.TractorSemitrailer(), sc, p, ts=np.r_[0.0, ts],
                                solver=RK4(), stepsize_controller=dfx.ConstantStepSize(),
                                dt0=dt, outputs=False).x[1:])
    assert rel_err(xc, xj) < 1e-10
