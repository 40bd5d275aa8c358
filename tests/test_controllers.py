import jax
import jax.numpy as jnp
import numpy as np

import jaxtruck as jt


def test_signals():
    r = jt.Ramp(value=2.0, duration=4.0, t_start=1.0)
    np.testing.assert_allclose([r(0.0), r(1.0), r(3.0), r(5.0), r(9.0)], [0, 0, 1, 2, 2])
    s = jt.Sine(amplitude=0.5, frequency=0.25, t_start=1.0)
    np.testing.assert_allclose([s(0.5), s(1.0), s(2.0)], [0.0, 0.0, 0.5], atol=1e-15)
    assert float(jt.Constant(3.0)(7.0)) == 3.0
    np.testing.assert_allclose(jax.vmap(r)(jnp.array([2.0, 4.0])), [0.5, 1.5])


def test_pi_saturates_and_stops_integrating():
    pi = jt.PISlip()
    kappa, dI = pi(10.0, 0.0)  # 10 m/s below target: 0.1 * 10 = 1.0, saturated at 0.15
    assert float(kappa) == float(pi.kappa_max)
    assert float(dI) == 0.0  # conditional integration: no wind-up while saturated
    kappa, dI = pi(0.5, 0.2)  # not saturated: integrates
    np.testing.assert_allclose([kappa, dI], [0.1 * 0.5 + 0.1 * 0.2, 0.5])
    _, dI = pi(0.5, float(pi.integral_max))
    assert float(dI) == 0.0  # clamped
    _, dI = pi(-0.5, float(pi.integral_max))
    assert float(dI) == -0.5  # and it unwinds at once when the error changes sign


def test_closed_loop_speed_step_settles_without_windup():
    p = jt.TruckParams.nominal()
    v0, v1 = 50 / 3.6, 55 / 3.6
    ctrl = jt.SteerWithSpeedControl(jt.Constant(0.0), jt.Constant(v1))
    sc = jt.Scenario(name="step", duration=12.0, speed=v0, controller=ctrl, dt_save=0.1)
    tr = jt.simulate(jt.TractorSemitrailer(), sc, p)
    v = np.asarray(tr.state("vx"))
    overshoot = (v.max() - v1) / (v1 - v0)
    # the linear loop (3 s + 3) / (s^2 + 3 s + 3) overshoots a step by 16 % (its zero at -1)
    assert 0.10 < overshoot < 0.20
    assert abs(v[-1] - v1) < 0.02 * (v1 - v0)
    assert np.abs(np.asarray(tr.z[:, 0])).max() <= 1.5 + 1e-9  # integral within its clamp
    # in steady state the integral carries the slip that balances the resistances
    np.testing.assert_allclose(float(tr.u[-1, 1]), 0.1 * float(tr.z[-1, 0]), rtol=0.05)


def test_open_loop_inputs_reach_the_model():
    p = jt.TruckParams.nominal()
    ctrl = jt.OpenLoop(steer=jt.Constant(0.0), kappa_left=jt.Constant(0.01),
                       kappa_right=jt.Constant(0.0))
    sc = jt.Scenario(name="yaw from one-sided drive", duration=2.0, speed=15.0,
                     controller=ctrl, dt_save=0.5)
    tr = jt.simulate(jt.TractorSemitrailer(), sc, p)
    assert float(tr.state("yaw_rate_t")[-1]) < 0  # pushing the left wheel turns right
    np.testing.assert_allclose(np.asarray(tr.u[:, 1]), 0.01)
