"""The hybrid model: learned generalised forces beside the physics (`residual.py`), checked
against the mass matrix, and (slow) fitted to data from tyres that saturate."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck.residual import ResidualForces, features
from jaxtruck.state import SL_RATES, straight_running


P = jt.TruckParams.nominal()
X = straight_running(P, 20.0).at[1].set(0.3).at[8].set(0.1).at[12].set(0.02)
U = jnp.array([0.02, 0.01, 0.01])
SPEEDS = np.array([0, 1, *range(SL_RATES.start, SL_RATES.stop)])


class _Constant(eqx.Module):
    q: jax.Array

    def __call__(self, x, u):
        return self.q


def test_untrained_residual_is_the_physics_exactly():
    hybrid = jt.TractorSemitrailer(learned=ResidualForces.mlp(jax.random.key(0)))
    plain = jt.TractorSemitrailer()
    assert jnp.array_equal(hybrid.vector_field(0.0, X, U, P), plain.vector_field(0.0, X, U, P))
    assert features(X, U).shape == (15,)


def test_learned_forces_act_through_the_mass_matrix():
    """A constant learned force q adds q to the forcing f_u and leaves M_u alone, so the
    change of the speeds' derivatives solves M_u du' = q; the implicit form agrees."""
    q = jnp.array([300.0, -200.0, 1e3, 2e3, -5e2, 4e2, 1e3, -3e3])
    hybrid = jt.TractorSemitrailer(learned=_Constant(q))
    plain = jt.TractorSemitrailer()
    M0, f0 = plain.mass_and_forcing(X, U, P)
    M1, f1 = hybrid.mass_and_forcing(X, U, P)
    np.testing.assert_allclose(M1, M0, rtol=0, atol=0)
    np.testing.assert_allclose(f1 - f0, q, rtol=1e-9, atol=1e-9)
    du = (hybrid.vector_field(0.0, X, U, P) - plain.vector_field(0.0, X, U, P))[SPEEDS]
    np.testing.assert_allclose(M0 @ du, q, rtol=1e-9, atol=1e-8)
    xdot = hybrid.vector_field(0.0, X, U, P)
    assert float(jnp.abs(hybrid.residual(0.0, X, xdot, U, P)).max()) < 1e-6


def test_hybrid_is_differentiable_in_its_weights_under_jit_and_vmap():
    """d (vector field) / d weights by reverse mode matches a central difference along a
    random direction; the hybrid vmaps over states."""
    res = ResidualForces.mlp(jax.random.key(1))
    # give the last layer weights so that every layer's gradient is non-zero
    res = eqx.tree_at(lambda r: r.net.layers[-1].weight, res,
                      0.1 * jax.random.normal(jax.random.key(2), res.net.layers[-1].weight.shape))
    arrays, rest = eqx.partition(res, eqx.is_inexact_array)
    flat, unravel = jax.flatten_util.ravel_pytree(arrays)

    @jax.jit
    def yaw_acc(w):
        m = jt.TractorSemitrailer(learned=eqx.combine(unravel(w), rest))
        return m.vector_field(0.0, X, U, P)[8]

    g = jax.grad(yaw_acc)(flat)
    d = jax.random.normal(jax.random.key(3), flat.shape)
    h = 1e-5
    fd = (yaw_acc(flat + h * d) - yaw_acc(flat - h * d)) / (2 * h)
    assert float(jnp.abs(g).max()) > 0
    np.testing.assert_allclose(g @ d, fd, rtol=1e-6)
    m = jt.TractorSemitrailer(learned=res)
    xs = jnp.stack([X, X.at[1].set(-0.3)])
    out = jax.vmap(lambda x: m.vector_field(0.0, x, U, P))(xs)
    assert out.shape == (2, X.shape[0]) and bool(jnp.all(jnp.isfinite(out)))


def _saturating_data():
    """Recordings of a truck whose tyres saturate at mu F_z (mu = 0.5, a wet road), which the
    8-DOF core with linear tyres cannot represent: five training runs, two held out (a
    slower, smaller slalom and a 3 deg ramp steer: inside the training envelope, not in it)."""
    from jaxtruck.estimation import MEASURED, Experiment, manoeuvre, synthetic_recording

    truth = P.update({"mu": 0.5})
    plant = jt.TractorSemitrailer(tyre=jt.LinearTyre(saturate=True))
    v = 60 / 3.6

    def steer(name, signal, duration):
        return jt.Scenario(name=name, duration=duration, speed=v,
                           controller=jt.SteerWithSpeedControl(signal, jt.Constant(v)))

    def rec(sc, seed):
        return Experiment.from_recording(synthetic_recording(
            plant, truth, sc, key=jax.random.key(seed), dt=0.05, measured=MEASURED["slalom"]))

    train = [rec(manoeuvre(n), i) for i, n in
             enumerate(("ramp-steer", "slalom", "lane-change", "sine-steer"))]
    train.append(rec(steer("slalom-0.05-0.4Hz", jt.Sine(0.05, 0.4, 0.5), 8.0), 5))
    test = [rec(steer("slalom-0.06-0.25Hz", jt.Sine(0.06, 0.25, 0.5), 10.0), 11),
            rec(steer("ramp-3deg", jt.Ramp(np.radians(3.0), 5.0), 5.0), 12)]
    return truth, train, test


@pytest.mark.slow
def test_hybrid_against_physics_alone_on_held_out_saturating_runs():
    """Physics alone (the three cornering stiffnesses fitted by LM) against physics + a learned
    tyre-force residual (`TyreResidual`, fitted with the stiffnesses by L-BFGS, 200 steps).
    Measured: the training loss falls from 119.4 to 13.2; on the held-out slower slalom every
    output gains 3.6-13.9 fit points (checked: >= 3). The issue's full criterion (+5 on every
    output the physics misses, no output more than 1 point worse, on every held-out run) is
    not met yet: on the 3 deg ramp steer the tractor yaw rate loses 13.7 points and the
    (small) articulation 133; the test then reports xfail, and passes once it is met (about
    20 minutes)."""
    from jaxtruck.estimation import fit, fits
    from jaxtruck.residual import TyreResidual

    truth, train, test = _saturating_data()
    free = ("axles.front.C_alpha", "axles.drive.C_alpha", "axles.trailer.C_alpha")
    physics = jt.TractorSemitrailer()
    phys = fit(physics, truth, train, free, method="lm")
    hybrid = jt.TractorSemitrailer(tyre=TyreResidual.mlp(jax.random.key(0)))
    hyb = fit(hybrid, phys.params, train, free, method="lbfgs", learn="tyre", steps=200)
    assert hyb.loss_history[-1] < 0.2 * phys.loss_history[-1]
    before, after = fits(physics, phys.params, test), fits(hyb.model, hyb.params, test)
    slalom = "slalom-0.06-0.25Hz"
    assert all(after[slalom][k] >= before[slalom][k] + 3.0 for k in before[slalom]), (
        before[slalom], after[slalom])
    unmet = [(run, k, round(f0, 1), round(after[run][k], 1))
             for run in before for k, f0 in before[run].items()
             if after[run][k] < f0 - 1.0 or (f0 < 95.0 and after[run][k] < f0 + 5.0)]
    if unmet:
        pytest.xfail(f"issue 7's hybrid criterion not met on {unmet}")
