"""The Magic Formula tyre with a few coefficients free (`MagicFormula.tuned`): at its start it is
the tyre it came from, its forces are differentiable in the free coefficients, and (slow) it is
fitted with the cornering stiffnesses to data from tyres that saturate."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from helpers import saturating_data
from jaxtruck import InputError
from jaxtruck.model import TunedMagicFormula, TyreStations, straight_running


P = jt.TruckParams.nominal().update({"mu": 0.5})
X = (straight_running(P, 16.0).at[1].set(0.3).at[8].set(0.1).at[12].set(0.02)
     .at[18:].set(jnp.linspace(-0.08, 0.08, 6)))  # slip angles from linear into saturation
U = jnp.array([0.05, 0.01, 0.01])
ALPHA = jnp.array([0.01, -0.03, 0.06, 0.1, -0.15, 0.25])  # [rad]
KAPPA = jnp.array([0.0, 0.02, -0.01, 0.05, 0.0, -0.1])  # [-]
FZ = jnp.array([6e4, 5e4, 1e5, 9e4, 8e4, 2e4])  # [N] per station
STATIONS = TyreStations(C_alpha=jnp.full(6, 4e5), C_kappa=jnp.full(6, 1e6), mu=0.5,
                        n=jnp.array([2.0, 2.0, 4.0, 4.0, 6.0, 6.0]), fz0=FZ * 0.9)
TYRES = {"file": jt.MagicFormula.truck(), "matched": jt.MagicFormula.matched()}


def _with(tyre: TunedMagicFormula, free: dict) -> TunedMagicFormula:
    return eqx.tree_at(lambda m: m.free, tyre, free)


@pytest.mark.parametrize("kind", TYRES)
def test_tuned_tyre_at_its_start_is_the_magic_formula(kind):
    """Its only float arrays are the free coefficients (what `fit(learn="tyre")` learns), the
    others are static and hashable, and its forces and the truck's vector field equal the
    tyre's it came from, bit for bit."""
    mf = TYRES[kind]
    tuned = mf.tuned(("LMUY", "LKY"))
    leaves = jax.tree_util.tree_leaves(eqx.filter(tuned, eqx.is_inexact_array))
    assert len(leaves) == 2 and sorted(tuned.free) == ["LKY", "LMUY"]
    assert hash(tuned.fixed) and len(tuned.fixed) == len(mf.coefficients) - 2
    assert (tuned.mu_ref, tuned.match, tuned.refine_load_transfer) == (mf.mu_ref, mf.match, True)
    for f in ("station_forces", "station_lateral_forces"):
        a = getattr(mf, f)(ALPHA, KAPPA, FZ, STATIONS)
        b = getattr(tuned, f)(ALPHA, KAPPA, FZ, STATIONS)
        assert jnp.array_equal(jnp.stack(a) if f == "station_forces" else a,
                               jnp.stack(b) if f == "station_forces" else b)
    assert jnp.array_equal(jnp.stack(mf.forces(ALPHA, KAPPA, FZ, 0, 0, 0.5)),
                           jnp.stack(tuned.forces(ALPHA, KAPPA, FZ, 0, 0, 0.5)))
    assert jnp.array_equal(jnp.stack(mf.steady_state(3e4, 0.02, 0.1)),
                           jnp.stack(tuned.steady_state(3e4, 0.02, 0.1)))
    field = jax.jit(lambda tyre: jt.TractorSemitrailer(tyre=tyre).vector_field(0.0, X, U, P))
    assert jnp.array_equal(field(mf), field(tuned))
    assert tuned.formula().coefficients.keys() == mf.coefficients.keys()


def _check_gradient(tyre: TunedMagicFormula, fn):
    """jax.grad of fn(tyre with free coefficients c) against central differences, per
    coefficient; returns the gradient."""
    g = jax.grad(lambda c: fn(_with(tyre, c)))(tyre.free)
    scale = abs(float(fn(tyre)))
    for k, v in tyre.free.items():
        h = 1e-6 * float(v)
        fd = (fn(_with(tyre, tyre.free | {k: v + h})) - fn(_with(tyre, tyre.free | {k: v - h})))
        np.testing.assert_allclose(g[k], fd / (2 * h), rtol=1e-6, atol=1e-8 * scale)
    return g


def test_forces_are_differentiable_in_the_free_coefficients():
    """d (station lateral forces, the truck's yaw acceleration) / d LMUY, LKY by reverse mode
    matches a central difference and is non-zero. On a matched tyre LKY cancels: the
    matching divides it out, so only C_alpha sets the stiffness and d / d LKY is round-off."""
    tuned = TYRES["file"].tuned(("LMUY", "LKY"))
    fy = lambda t: jnp.sum(t.station_forces(ALPHA, KAPPA, FZ, STATIONS)[1])  # noqa: E731
    yaw = lambda t: jt.TractorSemitrailer(tyre=t).vector_field(0.0, X, U, P)[8]  # noqa: E731
    for fn in (fy, yaw):
        g = _check_gradient(tuned, fn)
        assert all(abs(float(v)) > 1e-3 * abs(float(fn(tuned))) for v in g.values()), g
    matched = TYRES["matched"].tuned(("LMUY", "LKY"))
    g = _check_gradient(matched, fy)
    assert abs(float(g["LMUY"])) > 1e-3 * abs(float(fy(matched)))
    assert abs(float(g["LKY"])) < 1e-9 * abs(float(fy(matched)))


@pytest.mark.parametrize("names", [(), ("LMUY", "LMUY"), ("LMUY", "NOPE")])
def test_tuned_needs_distinct_coefficients_of_the_tyre(names):
    with pytest.raises(InputError, match="names"):
        jt.MagicFormula.truck().tuned(names)


def _saturating_data():
    """The recordings of the hybrid model's example (`helpers.saturating_data`)."""
    return saturating_data()


def _loss(model, params, experiments) -> float:
    """The fit's loss of `model` at `params`: 0.5 sum ((y - yhat) / sigma)^2, each signal
    weighted by its noise level, as `fit` weights it."""
    from jaxtruck.estimation import noise_levels, predictions

    return float(sum(
        0.5 * np.nansum(np.where(np.asarray(e.mask), (np.asarray(e.y) - yhat) / sigma, 0.0) ** 2)
        for e, yhat, sigma in zip(experiments, predictions(model, params, experiments),
                                  noise_levels(experiments))))


@pytest.mark.slow
def test_magic_formula_fitted_to_saturating_runs():
    """The matched Magic Formula tyre's LMUY and LKY fitted by LM with the three cornering
    stiffnesses, from the linear physics' estimate and the road's mu = 0.5, to the data of the
    hybrid model's example (docs/guide/hybrid.md). 8 LM steps per fit: the converged fits
    (37 and 41 steps) are within 0.01 % of their final loss after 5, and the run time is
    mostly compilation. Measured: the Magic Formula fit ends at 51 656, 20 times the noise
    floor (the true model's loss, 2 535) and 0.40 times the physics' 130 617. Its curve rises
    to a peak and falls (C_y = 1.3) and its friction and stiffness vary with the load, which
    the friction circle's do not, so it trades a lower peak (LMUY 0.76) against stiffnesses
    8-21 % high, 16-32 standard errors off; LKY does not move (the matching divides it out).
    Held out, it gains on every signal of the two slaloms (0.7-18.4 points) and loses 70
    points of articulation on the 3 deg ramp. About 10 minutes on 2 cores."""
    from jaxtruck.estimation import fit, fits

    plant, truth, train, test = _saturating_data()
    free = ("axles.front.C_alpha", "axles.drive.C_alpha", "axles.trailer.C_alpha")
    physics = jt.TractorSemitrailer()
    phys = fit(physics, truth, train, free, method="lm", steps=8)
    tyre = jt.MagicFormula.matched().tuned(("LMUY", "LKY"))
    mf = fit(jt.TractorSemitrailer(tyre=tyre), phys.params, train, free, method="lm",
             learn="tyre", steps=8)
    floor = _loss(plant, truth, train)
    assert 10.0 * floor < mf.loss_history[-1] < 0.5 * phys.loss_history[-1], (
        floor, mf.loss_history[-1], phys.loss_history[-1])
    coef = {k: float(v) for k, v in mf.model.tyre.free.items()}
    assert abs(coef["LKY"] - 1.0) < 1e-3 and 0.6 < coef["LMUY"] < 0.9, coef
    true = np.array([truth.get(n) for n in free])
    assert not mf.unidentifiable.any() and np.all(mf.values > 1.05 * true), (mf.values, true)
    assert np.all((mf.values - true) / mf.std > 10.0), (mf.values - true) / mf.std
    held = test[:3]  # the 3.5 deg hold, where the true truck rolls over, is left out: neither
    # model rolls over there (docs/guide/hybrid.md), and its Magic Formula run costs a minute
    before, after = fits(physics, phys.params, held), fits(mf.model, mf.params, held)
    for run in ("slalom-0.06-0.25Hz", "slalom-50kmh-0.07-0.3Hz"):
        assert all(after[run][k] > before[run][k] for k in before[run]), (before, after)
    assert after["ramp-3deg"]["articulation"] < before["ramp-3deg"]["articulation"] - 10.0


@pytest.mark.slow
def test_magic_formula_fit_reaches_the_floor_when_the_truth_is_magic_formula():
    """The control of the fit above: four of its five training manoeuvres, its noise and free
    parameters, but recorded from a truck on matched Magic Formula tyres with LMUY = 0.8 (so
    the truth is in the family being fitted). From LMUY = 1 and cornering stiffnesses 10 %
    off, LM reaches the truth's own loss (the noise floor) and recovers LMUY and the
    stiffnesses within a few standard errors. So the 20-times gap on the friction-circle data
    is the tyre family, not the estimator. About 8 minutes on 2 cores."""
    from jaxtruck.estimation import MEASURED, Experiment, fit, manoeuvre, synthetic_recording

    names = ("LMUY", "LKY")
    tuned = jt.MagicFormula.matched().tuned(names)
    plant = jt.TractorSemitrailer(tyre=_with(tuned, tuned.free | {"LMUY": jnp.asarray(0.8)}))
    truth = jt.TruckParams.nominal().update({"mu": 0.5})
    train = [Experiment.from_recording(synthetic_recording(
        plant, truth, manoeuvre(n), key=jax.random.key(i), dt=0.05,
        measured=MEASURED["slalom"]))
        for i, n in enumerate(("ramp-steer", "slalom", "lane-change", "sine-steer"))]
    free = ("axles.front.C_alpha", "axles.drive.C_alpha", "axles.trailer.C_alpha")
    true = np.array([truth.get(n) for n in free])
    start = truth.update(dict(zip(free, true * np.array([0.9, 1.1, 0.9]))))
    res = fit(jt.TractorSemitrailer(tyre=tuned), start, train, free, method="lm",
              learn="tyre", steps=20)
    floor = _loss(plant, truth, train)
    assert res.loss_history[-1] < 1.01 * floor, (res.loss_history[-1], floor)
    assert abs(float(res.model.tyre.free["LMUY"]) - 0.8) < 0.01, res.model.tyre.free
    assert not res.unidentifiable.any() and np.all(np.abs(res.values - true) < 4 * res.std), (
        (res.values - true) / res.std)
