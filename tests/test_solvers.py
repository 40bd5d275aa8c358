"""The fixed-step RK4 solver (`jaxtruck.solvers`): its stability polynomial exactly, its order
on the truck against a Dopri8 reference, and its use in a batch."""

import diffrax as dfx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck.uncertainty import parameter_sets, rollout


FIXED = dict(solver=jt.RK4(), stepsize_controller=dfx.ConstantStepSize())


def test_one_step_is_the_fourth_order_taylor_polynomial():
    """On y' = lambda y one RK4 step multiplies by 1 + z + z^2/2 + z^3/6 + z^4/24, z = h lambda
    (the classical method's stability polynomial; an independent fact)."""
    lam, h = -1.7, 0.3
    sol = dfx.diffeqsolve(dfx.ODETerm(lambda t, y, a: lam * y), jt.RK4(), t0=0.0, t1=h, dt0=h,
                          y0=jnp.array(1.0), stepsize_controller=dfx.ConstantStepSize())
    z = h * lam
    assert abs(float(sol.ys[-1]) - (1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)) < 1e-15


def _ramp(duration):
    v, delta, kappa = 50 / 3.6, np.radians(8.0), 0.002
    ctrl = jt.OpenLoop(steer=jt.Ramp(delta, 5.0), kappa_left=jt.Constant(kappa),
                       kappa_right=jt.Constant(kappa))
    return jt.Scenario(name="ramp", duration=duration, speed=v, controller=ctrl)


def test_order_four_on_the_truck():
    """Error at the end of a 2 s ramp steer against Dopri8 (rtol = atol = 1e-12) for dt = 0.04,
    0.02, 0.01 s: the fitted slope of log error against log dt is 4 +- 0.5."""
    p, sc = jt.TruckParams.nominal(), _ramp(2.0)
    ts = np.array([0.0, 2.0])
    ref = jt.simulate(jt.TractorSemitrailer(), sc, p, ts=ts, solver=dfx.Dopri8(), rtol=1e-12,
                      atol=1e-12, outputs=False).x[-1]
    dts = np.array([0.04, 0.02, 0.01])
    errs = [float(jnp.max(jnp.abs(jt.simulate(jt.TractorSemitrailer(), sc, p, ts=ts, dt0=dt,
                                              outputs=False, **FIXED).x[-1] - ref)))
            for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert abs(slope - 4.0) < 0.5, (errs, slope)


def test_batch_equals_single_rollouts():
    """`rollout` with RK4 over 3 parameter sets equals each sample's own `simulate`."""
    p, sc = jt.TruckParams.nominal(), _ramp(1.0)
    vals = jnp.array([[3.0e4], [3.3e4], [2.7e4]])
    ps = parameter_sets(p, ("trailer.m",), vals)
    ens = rollout(jt.TractorSemitrailer(), sc, ps, solve=jt.SolveConfig(dt0=0.05, **FIXED))
    for i, m in enumerate(np.asarray(vals)[:, 0]):
        one = jt.simulate(jt.TractorSemitrailer(), sc, p.update({"trailer.m": float(m)}),
                          dt0=0.05, outputs=False, **FIXED)
        np.testing.assert_allclose(ens.trajectory.x[i], one.x, rtol=1e-12, atol=1e-12)
    assert (ens.status == 0).all()


@pytest.mark.slow  # (over a minute on 2 cores; `pytest -m slow`)
def test_scan_path_takes_the_same_steps_as_diffrax():
    """`fixed_steps` (lax.scan) against Diffrax's loop with the same RK4: the same states on
    the step grid, in a batch too, and the same forward-mode derivative."""
    p, sc = jt.TruckParams.nominal(), _ramp(2.0)
    ts = np.linspace(0.0, 2.0, 21)  # every second step of dt = 0.05
    m = jt.TractorSemitrailer()
    loop = jt.simulate(m, sc, p, ts=ts, dt0=0.05, outputs=False, **FIXED)
    scan = jt.simulate(m, sc, p, ts=ts, dt0=0.05, outputs=False, solver=jt.RK4(),
                       fixed_steps=40)
    np.testing.assert_allclose(scan.x, loop.x, rtol=1e-12, atol=1e-12)
    assert int(scan.num_steps) == 40 and bool(scan.success)
    ps = parameter_sets(p, ("trailer.m",), jnp.array([[3.0e4], [3.3e4]]))
    ens = rollout(m, sc, ps, ts=ts,
                  solve=jt.SolveConfig(dt0=0.05, solver=jt.RK4(), fixed_steps=40))
    one = jt.simulate(m, sc, p.update({"trailer.m": 3.3e4}), ts=ts, dt0=0.05, outputs=False,
                      **FIXED)
    np.testing.assert_allclose(ens.trajectory.x[1], one.x, rtol=1e-12, atol=1e-12)

    def final(izz, **kw):
        return jt.simulate(m, sc, p.set("trailer.Izz", izz), ts=ts, dt0=0.05, outputs=False,
                           validate=False, **kw).x[-1]

    izz = jnp.asarray(float(p.trailer.Izz))
    d_scan = jax.jacfwd(lambda v: final(v, solver=jt.RK4(), fixed_steps=40))(izz)
    d_loop = jax.jacfwd(lambda v: final(v, adjoint=dfx.ForwardMode(), **FIXED))(izz)
    np.testing.assert_allclose(d_scan, d_loop, rtol=1e-9, atol=1e-12 * float(
        jnp.abs(d_loop).max()))


def test_scan_path_needs_rk4_and_a_step():
    p, sc = jt.TruckParams.nominal(), _ramp(1.0)

    with pytest.raises(ValueError, match="fixed_steps needs solver=RK4"):
        jt.simulate(jt.TractorSemitrailer(), sc, p, dt0=0.05, fixed_steps=20)
    with pytest.raises(ValueError, match="dt0"):
        jt.simulate(jt.TractorSemitrailer(), sc, p, solver=jt.RK4(), fixed_steps=20)


def test_scan_path_rejects_save_times_off_its_grid():
    """ts between steps, or beyond the last, are an error naming the grid (simulate and
    rollout), not states read at the nearest step."""
    p, sc = jt.TruckParams.nominal(), _ramp(1.0)
    m = jt.TractorSemitrailer()
    with pytest.raises(ValueError, match="step grid"):
        jt.simulate(m, sc, p, ts=np.linspace(0.0, 1.0, 31), solver=jt.RK4(), dt0=0.05,
                    fixed_steps=20)
    with pytest.raises(ValueError, match="step grid"):
        jt.simulate(m, sc, p, ts=np.linspace(0.0, 1.0, 21), solver=jt.RK4(), dt0=0.05,
                    fixed_steps=10)
    ps = parameter_sets(p, ("trailer.m",), jnp.array([[3.0e4]]))
    with pytest.raises(ValueError, match="step grid"):  # the scenario's 0.01 s save times
        rollout(m, sc, ps, solve=jt.SolveConfig(solver=jt.RK4(), dt0=0.05, fixed_steps=20))


def test_scan_grid_check_allows_float32_rounding_only():
    """Save times held in float32 are off the step grid by their rounding (several 1e-6
    steps at step 100): accepted; half a step off is still an error."""
    from jaxtruck.sim import check_fixed_steps

    ts = np.linspace(0.0, 5.0, 101)
    check_fixed_steps(ts.astype(np.float32), 0.05, 100)
    k = np.abs((ts.astype(np.float32).astype(float)) / 0.05 - np.arange(101)).max()
    assert k > 1e-6  # (the float64 tolerance would reject these)
    late = 100.0 + ts  # (a window late in a run: larger times round by more)
    check_fixed_steps(late.astype(np.float32), 0.05, 100)
    off = ts.copy()
    off[60] += 0.025  # half a step
    with pytest.raises(ValueError, match="step grid"):
        check_fixed_steps(off.astype(np.float32), 0.05, 100)


@pytest.mark.parametrize("scan_stages,unroll", [(False, 1), (True, 1), (False, 2), (True, 4)])
def test_rk4_scan_step_is_the_taylor_polynomial_with_either_stage_form(scan_stages, unroll):
    """`rk4_scan` on y' = lambda y, stages written out or as a loop, one or several steps per
    iteration (3 steps: unroll 2 leaves a remainder, 4 exceeds them): each step multiplies by
    the stability polynomial 1 + z + z^2/2 + z^3/6 + z^4/24 (z = h lambda)."""
    from jaxtruck.sim._solvers import rk4_scan

    lam, h = jnp.array([-1.7, 0.4]), 0.3
    ys = rk4_scan(lambda t, y, a: a * y, jnp.ones(2), 0.0, h, 3, lam, scan_stages=scan_stages,
                  unroll=unroll)
    z = np.asarray(h * lam)
    r = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    np.testing.assert_allclose(ys, r[None] ** np.arange(4)[:, None], rtol=1e-14)


def test_stage_loop_equals_diffrax_rk4_on_the_truck():
    """`SolveConfig(scan_stages=True)`: the truck's states equal Diffrax's RK4 loop on the
    step grid (the environment's gradients through it are checked against central
    differences in `test_env.py`)."""
    p, sc = jt.TruckParams.nominal(), _ramp(0.5)
    ts = np.linspace(0.0, 0.5, 11)
    m = jt.TractorSemitrailer()
    loop = jt.simulate(m, sc, p, ts=ts, dt0=0.05, outputs=False, **FIXED)
    staged = jt.simulate(m, sc, p, ts=ts, outputs=False, solve=jt.SolveConfig(
        solver=jt.RK4(), dt0=0.05, fixed_steps=10, scan_stages=True))
    np.testing.assert_allclose(staged.x, loop.x, rtol=1e-12, atol=1e-12)
    assert float(np.abs(staged.x[-1, 12])) > 1e-6  # (the truck has begun to roll)
    unrolled = jt.simulate(m, sc, p, ts=ts, outputs=False, solve=jt.SolveConfig(
        solver=jt.RK4(), dt0=0.05, fixed_steps=10, unroll=3))  # (10 steps: a remainder of 1)
    np.testing.assert_allclose(unrolled.x, loop.x, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("unroll", [0, -2, True])
def test_unroll_must_be_a_whole_number_of_steps(unroll):
    with pytest.raises(ValueError, match=r"unroll = .* \[steps\] must be an integer >= 1"):
        jt.SolveConfig(solver=jt.RK4(), dt0=0.05, fixed_steps=10, unroll=unroll)
