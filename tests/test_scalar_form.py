"""The vector field's scalar form (`TractorSemitrailer(form="scalar")`, written out per body
and per tyre station) against the array form, whose equality with the Kane-by-AD statement
`test_model.py` checks: the same x' to round-off for every tyre model and layout, with
learned forces, past a wheel's lift-off, in a batch of different trucks, through a solve,
and in its derivatives."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from helpers import perturbed_state
from jaxtruck.model import FialaTyre, LinearTyre, MagicFormula
from jaxtruck.uncertainty import PAPER_PARAMETERS, Uniform


P = jt.TruckParams.nominal()
P5 = jt.TruckParams.nominal_five_axles()
TYRES = {"linear": LinearTyre(), "saturating linear": LinearTyre(saturate=True),
         "fiala": FialaTyre(), "magic formula": MagicFormula.matched()}


def _both(x, u, p, **kw):
    a, s = (jt.TractorSemitrailer(form=f, **kw).vector_field(0.0, x, u, p)
            for f in ("arrays", "scalar"))
    return np.asarray(a), np.asarray(s)


def _assert_roundoff(a, s):
    scale = np.abs(a).max()
    np.testing.assert_allclose(s, a, rtol=1e-11, atol=1e-12 * scale)


@pytest.mark.parametrize("p", [P, P5], ids=["3 groups", "5 axles"])
@pytest.mark.parametrize("tyre", TYRES, ids=list(TYRES))
def test_the_scalar_form_equals_the_array_form(tyre, p):
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = perturbed_state(p, rng, scale=0.1)
        u = jnp.asarray(rng.normal(size=3) * [0.1, 0.05, 0.05])
        _assert_roundoff(*_both(x, u, p, tyre=TYRES[tyre]))


def test_a_tyre_model_per_group_and_learned_forces():
    p = dataclasses.replace(P, axles=dataclasses.replace(
        P.axles, tyre_models=("mf", "linear", "fiala")))
    tyre = jt.model.group_tyres(p.axles, LinearTyre())
    assert isinstance(tyre, jt.model.GroupTyres)
    learned = lambda x, u: 1e3 * jnp.tanh(x[:8] + u[0]) * jnp.arange(1.0, 9.0)  # noqa: E731
    x = perturbed_state(p, np.random.default_rng(0), scale=0.1)
    u = jnp.array([0.08, 0.02, -0.01])
    a, s = _both(x, u, p, tyre=tyre, learned=learned)
    _assert_roundoff(a, s)
    a0, _ = _both(x, u, p, tyre=tyre)
    assert np.abs(a - a0).max() > 1e-3  # the learned forces act


def test_past_a_wheels_lift_off():
    x = np.asarray(jt.straight_running(P, 20.0)).copy()
    x[12], x[15] = 0.12, 0.14  # both bodies rolled far to the left
    x = jnp.asarray(x)
    u = jnp.array([0.1, 0.0, 0.0])
    lifted, _ = jt.TractorSemitrailer().regime_flags(x, u, P)
    assert np.any(lifted)
    _assert_roundoff(*_both(x, u, P))


def test_a_batch_of_trucks_and_the_parameter_sensitivities():
    batch = Uniform.relative(P, PAPER_PARAMETERS, 0.15).sample(jax.random.key(1), 8)
    x = perturbed_state(P, np.random.default_rng(2), scale=0.1)
    u = jnp.array([0.05, 0.01, 0.01])
    names = list(PAPER_PARAMETERS)
    out = {}
    for f in ("arrays", "scalar"):
        m = jt.TractorSemitrailer(form=f)
        field = jax.jit(jax.vmap(lambda q, m=m: m.vector_field(0.0, x, u, q)))
        jac = jax.jit(jax.jacfwd(
            lambda th, m=m: m.vector_field(0.0, x, u, P.with_values(names, th))))
        theta = jnp.asarray(P.values(names))
        out[f] = [np.asarray(v) for v in (field(batch), jac(theta))]
    for a, s in zip(out["arrays"], out["scalar"]):
        np.testing.assert_allclose(s, a, rtol=1e-9, atol=1e-12 * np.abs(a).max())
    assert np.ptp(out["arrays"][0][:, 0]) > 0  # the trucks differ


def test_a_solve_gives_the_same_trajectory():
    sc = jt.ramp_steer(duration=1.0)
    ts = jnp.linspace(0.0, 1.0, 11)
    solve = jt.SolveConfig(solver=jt.RK4(), dt0=0.05, fixed_steps=20, scan_stages=True)
    a, s = (jt.simulate(jt.TractorSemitrailer(form=f), sc, P, ts=ts, solve=solve,
                        outputs=False).x for f in ("arrays", "scalar"))
    np.testing.assert_allclose(s, a, rtol=1e-9, atol=1e-11)
    assert abs(float(a[-1, 1])) > 1e-3  # it did steer: a lateral speed vy [m/s]


def test_float32():
    p32 = jax.tree.map(lambda v: jnp.asarray(v, jnp.float32), P)
    x = perturbed_state(P, np.random.default_rng(4), scale=0.1)
    u = jnp.array([0.05, 0.01, 0.01])
    ref = jt.TractorSemitrailer(form="scalar").vector_field(0.0, x, u, P)
    got = jt.TractorSemitrailer(form="scalar").vector_field(
        0.0, x.astype(jnp.float32), u.astype(jnp.float32), p32)
    assert got.dtype == jnp.float32
    np.testing.assert_allclose(got, ref, rtol=1e-3, atol=1e-4 * np.abs(ref).max())


def test_an_unknown_form_is_refused():
    with pytest.raises(jt.InputError, match="form must be one of arrays, scalar"):
        jt.TractorSemitrailer(form="fused")
