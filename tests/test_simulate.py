import logging
import os
import subprocess
import sys

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from helpers import central_diff
from jaxtruck import TractorSemitrailer, TruckParams
from jaxtruck.model._fields import resolve as _resolve


MODEL = TractorSemitrailer()


@pytest.fixture(scope="module")
def ramp():
    p = TruckParams.nominal()
    return p, jt.simulate(MODEL, jt.ramp_steer(), p)


def test_ramp_steer_holds_speed_and_approaches_lift_off(ramp):
    p, tr = ramp
    assert bool(tr.success)
    v = np.asarray(tr.state("vx")) * 3.6
    assert np.abs(v - 50.0).max() <= 1.0  # the PI slip controller holds 50 km/h within 1 km/h
    np.testing.assert_allclose(np.degrees(tr.u[-1, 0]), 8.0, rtol=1e-12)
    np.testing.assert_allclose(np.degrees(tr.u[250, 0]), 4.0, rtol=1e-12)
    ltr = np.abs(np.asarray(tr.outputs.LTR)).max()
    assert 0.85 < ltr <= 1.0  # the paper's scenario ends near wheel lift-off
    assert np.all(np.diff(np.asarray(tr.state("yaw_t"))) > -1e-12)  # turning left
    assert tr.x.shape == (501, 24) and tr.outputs.Fz.shape == (501, 6)


def test_outputs_are_consistent_with_states(ramp):
    p, tr = ramp
    out = tr.outputs
    np.testing.assert_allclose(out.articulation, tr.state("yaw_t") - tr.state("yaw_s"))
    # hitch = tractor CoG minus its rotated offset = trailer CoG minus its rotated offset
    np.testing.assert_allclose(out.hitch_x, tr.state("x_s") - float(p.trailer.x_G) * np.cos(
        tr.state("yaw_s")), atol=1e-6)
    # lateral acceleration: twice-differentiated CoG ground track projected on each unit's y
    # axis (the roll motion of the CoG adds little here: roll accelerations are small)
    t = np.asarray(tr.t)
    for b, (xn, yn, psi) in enumerate((("x_t", "y_t", "yaw_t"), ("x_s", "y_s", "yaw_s"))):
        ax_ = np.gradient(np.gradient(np.asarray(tr.state(xn)), t), t)
        ay_ = np.gradient(np.gradient(np.asarray(tr.state(yn)), t), t)
        s, c = np.sin(tr.state(psi)), np.cos(tr.state(psi))
        ay_fd = -s * ax_ + c * ay_
        np.testing.assert_allclose(np.asarray(out.ay)[50:-50, b], ay_fd[50:-50], atol=0.05)


def _final_state(scenario):
    """The final state as a function of the parameters, with fixed steps (dt = 5 ms), so that
    jacfwd and finite differences differentiate the same discrete map."""
    def final(q, adjoint=None):
        return jt.simulate(MODEL, scenario, q, adjoint=adjoint, dt0=0.005,
                           stepsize_controller=dfx.ConstantStepSize()).x[-1]
    return final


@pytest.mark.extended
def test_jacfwd_matches_central_differences():
    p = TruckParams.nominal()
    final = _final_state(jt.ramp_steer(duration=2.0, dt_save=0.5))
    J = jax.jacfwd(lambda q: final(q, dfx.ForwardMode()))(p)
    for name, leaf in (("trailer.m", J.trailer.m), ("axles.trailer.C_alpha",
                                                   J.axles.C_alpha[:, 2])):
        fd = central_diff(final, p, name, rel_step=1e-5)
        scale = np.abs(fd).max()
        assert scale > 0
        np.testing.assert_allclose(np.asarray(leaf) / scale, fd / scale, atol=1e-6)


@pytest.mark.extended  # (67 s; the vector field's jit, vmap and grad stay in the default run)
def test_jit_vmap_grad_on_simulate():
    p = TruckParams.nominal()
    sc = jt.ramp_steer(duration=1.0, dt_save=0.1)
    masses = jnp.array([30e3, 32e3, 34e3])
    ps = jax.vmap(lambda m: p.set("trailer.m", m))(masses)
    batch = eqx.filter_vmap(lambda q: jt.simulate(MODEL, sc, q).x)(ps)
    for i, m in enumerate(masses):
        single = jt.simulate(MODEL, sc, p.set("trailer.m", m)).x
        np.testing.assert_allclose(batch[i], single, rtol=1e-8, atol=1e-10)
    roll = lambda q: jt.simulate(MODEL, sc, q).x[-1, 15]
    g = eqx.filter_grad(roll)(p)
    fd = central_diff(roll, p, "trailer.h", rel_step=1e-5)
    np.testing.assert_allclose(float(g.trailer.h), fd, rtol=1e-3)
    jitted = eqx.filter_jit(roll)
    np.testing.assert_allclose(jitted(p), roll(p), rtol=1e-12)


def test_no_recompilation_on_second_call(caplog):
    p = TruckParams.nominal()
    sc = jt.ramp_steer(duration=0.5, dt_save=0.1)
    jt.simulate(MODEL, sc, p)
    jax.config.update("jax_log_compiles", True)
    try:
        with caplog.at_level(logging.WARNING):
            jt.simulate(MODEL, sc, p.set("trailer.m", 30e3))  # same shapes, new values
            jt.simulate(MODEL, jt.ramp_steer(duration=0.5, dt_save=0.1), p)
    finally:
        jax.config.update("jax_log_compiles", False)
    compiles = [r for r in caplog.records if "ompil" in r.getMessage() and "_solve" in
                r.getMessage()]
    assert not compiles, [r.getMessage() for r in compiles]


def test_failed_sample_never_poisons_the_ensemble():
    p = TruckParams.nominal()
    sc = jt.ramp_steer(duration=1.0, dt_save=0.1)
    ps = jax.vmap(lambda s: p.set("axles.trailer.sigma", s))(jnp.array([0.3, jnp.nan, 0.4]))
    tr = eqx.filter_vmap(lambda q: jt.simulate(MODEL, sc, q, throw=False))(ps)
    assert list(np.asarray(tr.success)) == [True, False, True]
    for i, s in ((0, 0.3), (2, 0.4)):
        single = jt.simulate(MODEL, sc, p.set("axles.trailer.sigma", s)).x
        np.testing.assert_allclose(tr.x[i], single, rtol=1e-8, atol=1e-10)


def test_bad_parameters_are_rejected_before_solving():
    with pytest.raises(jt.ParameterError, match=r"trailer.m = -1.0 \[kg\]"):
        jt.simulate(MODEL, jt.ramp_steer(), TruckParams.nominal().set("trailer.m", -1.0))


def test_five_axle_layout_simulates():
    p = TruckParams.nominal_five_axles()
    tr = jt.simulate(MODEL, jt.ramp_steer(duration=3.0), p)
    assert bool(tr.success) and tr.x.shape[-1] == 28
    assert tr.state_names[-1] == "alpha_trailer3_R"
    # multi-axle scrub: the three trailer axles see different slip angles
    a = np.asarray(tr.x[-1, 22:28:2])
    assert a[0] < a[1] < a[2]


_F32 = """
import json, sys
import numpy as np
import jaxtruck as jt
tr = jt.simulate(jt.TractorSemitrailer(), jt.ramp_steer(), jt.TruckParams.nominal())
assert tr.x.dtype == np.float32, tr.x.dtype
np.save(sys.argv[1], np.asarray(tr.x))
"""


def test_float32_ramp_steer_matches_float64(ramp, tmp_path):
    env = dict(os.environ, JAX_ENABLE_X64="0")
    out = tmp_path / "x32.npy"
    subprocess.run([sys.executable, "-c", _F32, str(out)], check=True, env=env, timeout=600)
    x32 = np.load(out).astype(np.float64)
    x64 = np.asarray(ramp[1].x)
    span = x64.max(0) - x64.min(0)
    err = np.abs(x32 - x64).max(0) / span
    assert err.max() <= 1e-3, dict(zip(jt.STATE_NAMES, err.round(6)))


def test_default_tolerances_against_a_tight_reference(ramp):
    p, tr = ramp
    ref = jt.simulate(MODEL, jt.ramp_steer(), p, solver=dfx.Dopri8(), rtol=1e-12, atol=1e-12)
    err = np.abs(np.asarray(tr.x) - np.asarray(ref.x)).max(0)
    span = np.asarray(ref.x).max(0) - np.asarray(ref.x).min(0)
    assert err[2:6].max() < 1e-4  # positions [m]
    # (the largest error, 1.2e-4 of the span of the tractor's roll rate, is at the instant the
    # drive axle's inner wheel lifts, 4.86 s, where the rate of the roll acceleration jumps)
    assert (err / span).max() < 2e-4
    assert int(ref.num_steps) > int(tr.num_steps)


@pytest.mark.slow
def test_jacfwd_five_axles_all_parameters_against_central_differences():
    p = TruckParams.nominal_five_axles()
    final = _final_state(jt.ramp_steer(duration=1.5, dt_save=0.5))
    J = jax.jacfwd(lambda q: final(q, dfx.ForwardMode()))(p)
    x_nom = np.asarray(final(p))
    for name in p.leaf_names():
        if float(p.get(name)) == 0:  # a relative step needs a non-zero value
            continue
        getter, idx, _ = _resolve(p, name)
        leaf = np.asarray(getter(J))
        leaf = leaf if idx is None else leaf[..., idx]
        # rounding in the difference of two solves is about 1e-16 |x|: the finite difference is
        # only that good, to |x| 1e-14 / h with a margin (several parameters move states little)
        h = 1e-3 * abs(float(p.get(name)))
        fd = central_diff(final, p, name, rel_step=1e-3)
        noise = 1e-14 * float(np.abs(x_nom).max()) / h
        np.testing.assert_allclose(leaf, fd, rtol=0, atol=1e-5 * np.abs(fd).max() + noise,
                                   err_msg=name)
