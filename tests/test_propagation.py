"""Linearised and sigma-point propagation and the worst-case search, each against a
10 000-sample Monte Carlo of the same window (the paper's IC, the window with the largest
nominal peak trailer roll)."""

import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck.uncertainty import (
    PAPER_PARAMETERS,
    Normal,
    PeakLateral,
    PeakRoll,
    Uniform,
    linearised,
    monte_carlo,
    unscented,
    worst_case,
)


P = jt.TruckParams.nominal()
WINDOW = 17  # 17-22 s: the end of the curve, where the nominal trailer roll peaks


@pytest.fixture(scope="module")
def box():
    return Uniform.relative(P, PAPER_PARAMETERS, 0.05)


@pytest.fixture(scope="module")
def mc(ic_protocol, box):
    return monte_carlo(ic_protocol, box, PeakRoll(), n=10_000, seed=0, windows=[WINDOW])


def test_the_window_is_the_critical_one(ic_protocol):
    # the nominal predictions replay the nominal run (test_ensemble checks it to 1e-6 rad)
    pr = ic_protocol
    k = np.round(np.asarray(pr.ts) / pr.scenario.dt_save).astype(int)
    peak = np.abs(np.asarray(pr.run.x)[k][..., pr.state_names.index("roll_s")]).max(axis=1)
    # the run's peak (near 20 s) lies in windows 16 and 17 alike
    assert peak[WINDOW] == peak.max() and peak[WINDOW] > peak[:15].max()


@pytest.mark.parametrize("method", [linearised, unscented])
def test_propagation_matches_monte_carlo_at_5_percent(ic_protocol, box, mc, method):
    res = method(ic_protocol, box, PeakRoll(), windows=[WINDOW])
    assert np.isnan(mc.risk_samples).sum() == 0
    m, s = mc.risk_mean[0], mc.risk_std[0]
    assert abs(res.risk_mean[0] / m - 1) < 0.10, (res.risk_mean, m)  # the required bound
    assert abs(res.risk_mean[0] - m) < 0.1 * s, (res.risk_mean, m, s)  # and one that can fail
    assert abs(res.risk_std[0] / s - 1) < 0.10, (res.risk_std, s)
    # the states' standard deviation too, where the spread is well above round-off
    big = mc.std[0] > 1e-3 * np.abs(mc.std[0]).max(axis=0)
    rel = np.abs(res.std[0][big] / mc.std[0][big] - 1)
    assert np.median(rel) < 0.05 and np.percentile(rel, 90) < 0.2, np.percentile(rel, [50, 90])
    assert res.cov.shape == (1, 101, 24, 24)
    np.testing.assert_allclose(np.diagonal(res.cov[0], axis1=-2, axis2=-1), res.std[0] ** 2,
                               rtol=1e-10, atol=1e-30)


@pytest.mark.slow  # (over a minute on 2 cores; `pytest -m slow`)
def test_worst_case_is_at_least_the_worst_of_the_samples(ic_protocol, box, mc):
    wc = worst_case(ic_protocol, box, PeakRoll(), windows=[WINDOW], starts=3, steps=12,
                    seed=12345)  # starts independent of the Monte Carlo's key
    lo, hi = (np.asarray(b) for b in box.bounds())
    assert ((wc.values[0] >= lo) & (wc.values[0] <= hi)).all()
    assert wc.risk[0] >= np.max(mc.risk_samples[0, :100])
    assert wc.risk[0] >= np.max(mc.risk_samples[0]) - 1e-3 * mc.risk_std[0]  # all 10 000
    # the ascent improves on its start (the nominal) and ends in the box
    assert wc.history[0, -1, 0] > wc.history[0, 0, 0]
    # the reported risk is the risk of the reported values (an independent rollout)
    again = monte_carlo(ic_protocol, Uniform(P, PAPER_PARAMETERS, wc.values[0] * (1 - 1e-12),
                                             wc.values[0] * (1 + 1e-12)),
                        PeakRoll(), n=1, windows=[WINDOW], states=False)
    assert again.mean is None
    np.testing.assert_allclose(again.risk_mean[0], wc.risk[0], rtol=1e-6)


@pytest.mark.slow  # (1-2 minutes; `pytest -m slow`)
def test_a_kinked_risk_defeats_linearisation_but_not_sigma_points(ic_protocol):
    """Peak |lateral deviation| has a kink where the nominal deviation changes sign: a first-order
    method returns the nominal value as the mean, below the Monte Carlo mean (Jensen: E|X| >=
    |E X| for this convex function); the sigma points see the curvature."""
    d = Normal.relative(P, ("axles.trailer.C_alpha", "trailer.m"), 0.05)
    risk = PeakLateral(ic_protocol.scenario.path)
    mc = monte_carlo(ic_protocol, d, risk, n=1000, seed=7, windows=[WINDOW])
    lin = linearised(ic_protocol, d, risk, windows=[WINDOW])
    ut = unscented(ic_protocol, d, risk, windows=[WINDOW])
    assert mc.risk_mean[0] > 1.3 * lin.risk_mean[0]
    assert abs(ut.risk_mean[0] / mc.risk_mean[0] - 1) < 0.1, (ut.risk_mean, mc.risk_mean)


def test_worst_case_needs_a_box(ic_protocol):
    with pytest.raises(TypeError, match="Uniform"):
        worst_case(ic_protocol, Normal.relative(P, ("trailer.m",), 0.1), PeakRoll())


def test_methods_refuse_a_distribution_of_another_truck(ic_protocol):
    other = Uniform.relative(P.set("tractor.m", 9000.0), ("trailer.m",), 0.05)
    for method in (linearised, unscented, monte_carlo, worst_case):
        with pytest.raises(ValueError, match="other parameters"):
            method(ic_protocol, other, PeakRoll(), windows=[WINDOW])


def test_a_failing_sigma_point_is_reported(ic_protocol):
    """LogNormal sigma points are symmetric: at a large spread the lower ones go negative and
    are out of range; the transform says so instead of returning NaN statistics."""
    from jaxtruck.uncertainty import LogNormal

    with pytest.raises(RuntimeError, match="sigma points failed"):
        unscented(ic_protocol, LogNormal.relative(P, ("axles.trailer.sigma",), 1.5),
                  PeakRoll(), windows=[WINDOW])


@pytest.mark.slow
def test_worst_case_of_the_lateral_deviation(ic_protocol):
    box = Uniform.relative(P, PAPER_PARAMETERS, 0.15)
    risk = PeakLateral(ic_protocol.scenario.path)
    mc = monte_carlo(ic_protocol, box, risk, n=100, seed=0, windows=[WINDOW])
    wc = worst_case(ic_protocol, box, risk, windows=[WINDOW], starts=3, steps=12, seed=99)
    assert wc.risk[0] >= np.nanmax(mc.risk_samples[0])
