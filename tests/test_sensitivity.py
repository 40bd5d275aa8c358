"""Sensitivities: jacfwd through the solver against the paper's implicit-form sensitivity ODE
and central differences; closed loop; zero-valued parameters; unit invariance of the ranking."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck import (
    ParameterError,
    TractorSemitrailer,
    TruckParams,
    increasing_curve,
    ramp_steer,
    simulate,
)
from jaxtruck.uncertainty import (
    PAPER_PARAMETERS,
    RANKED_SIGNALS,
    importance,
    open_loop_driver,
    sensitivities,
    speed_steer_sweep,
)


# the paper's six and five tractor / axle / coupling parameters (one of them zero-valued)
WRT = PAPER_PARAMETERS + ("tractor.m", "axles.front.C_alpha", "axles.drive.C_alpha",
                          "fifth_wheel.k5", "tractor.Ixz")
TIGHT = jt.SolveConfig(solver=dfx.Dopri8(), rtol=1e-12, atol=1e-12)


def mismatch(a, b, upto=None, floor=1e-3):
    """max over time of |a - b| per (parameter, signal), relative to the peak of b for that
    pair, with an absolute floor of `floor` times the largest peak of the signal over the
    parameters (for components that cross zero or are negligibly small)."""
    a, b = np.asarray(a)[:, :upto], np.asarray(b)[:, :upto]
    peak = np.abs(b).max(axis=1)
    den = np.maximum(peak, floor * peak.max(axis=0, keepdims=True))
    return np.abs(a - b).max(axis=1) / np.where(den > 0, den, 1.0)


@pytest.fixture(scope="module")
def ramp():
    p = TruckParams.nominal()
    sc = ramp_steer()
    out = {m: sensitivities(sc, p, WRT, method=m, solve=TIGHT) for m in ("jacfwd", "ode")}
    out["central"] = sensitivities(sc, p, WRT, method="central", rel_step=1e-4, solve=TIGHT)
    # the paper's scenario ends with the inner drive wheel lifting off (its load is clipped at
    # zero: the vector field has a kink there); the agreement is checked up to that instant
    traj = simulate(TractorSemitrailer(), sc, p, rtol=1e-10, atol=1e-10)
    lift = np.asarray(traj.outputs.lift_off).any(axis=1)
    out["upto"] = int(np.argmax(lift)) - 1 if lift.any() else None
    return out


def test_jacfwd_matches_the_implicit_sensitivity_equations(ramp):
    assert ramp["upto"] is not None and ramp["upto"] > 400  # lift-off near the end, at 4.86 s
    err = mismatch(ramp["jacfwd"].normalised, ramp["ode"].normalised, ramp["upto"])
    assert err.max() < 1e-6, err.max()


def test_both_match_central_differences(ramp):
    for m in ("jacfwd", "ode"):
        err = mismatch(ramp[m].normalised, ramp["central"].normalised, ramp["upto"])
        assert err.max() < 1e-4, (m, err.max())


def test_sensitivities_are_not_trivial(ramp):
    # guards the checks above against comparing zeros: the paper's parameters move the states
    s = ramp["jacfwd"]
    assert abs(float(s.series("roll_s", "trailer.h")[-1])) > 0.05  # rad, for +100 % of h_s
    assert abs(float(s.series("y_s", "axles.trailer.C_alpha")[-1])) > 0.1  # m
    # the nominal signals of the two solves (plain and augmented) agree
    np.testing.assert_allclose(np.asarray(s.signals), np.asarray(ramp["ode"].signals),
                               rtol=1e-9, atol=1e-9)


def test_zero_valued_parameter_is_reported_as_zero(ramp):
    for m in ("jacfwd", "ode", "central"):
        s = ramp[m]
        i = s.wrt.index("tractor.Ixz")
        assert float(s.values[i]) == 0.0
        assert np.all(np.isfinite(np.asarray(s.raw[i])))
        assert np.all(np.asarray(s.normalised[i]) == 0.0)
        assert np.abs(np.asarray(s.raw[i])).max() > 0  # the raw sensitivity exists


def test_ranking_does_not_depend_on_parameter_units(ramp):
    s = ramp["jacfwd"]
    i = s.wrt.index("trailer.m")
    # the same study with the trailer mass in tonnes: values / 1000, d/dp * 1000
    tonnes = eqx.tree_at(lambda r: (r.values, r.raw), s,
                         (s.values.at[i].divide(1000.0), s.raw.at[i].multiply(1000.0)))
    a, b = importance(s), importance(tonnes)
    np.testing.assert_allclose(np.asarray(b.peak), np.asarray(a.peak), rtol=1e-12)
    assert a.order() == b.order()
    for sig in a.signals:
        assert [n for n, _ in a.ranking(sig)] == [n for n, _ in b.ranking(sig)]
    # and end to end: jacfwd through simulate in tonnes gives the same normalised sensitivity
    p, sc = TruckParams.nominal(), ramp_steer()

    def roll_s(q_tonnes):
        traj = simulate(TractorSemitrailer(), sc, p.set("trailer.m", 1000.0 * q_tonnes),
                        adjoint=dfx.ForwardMode(), outputs=False, validate=False, solve=TIGHT)
        return traj.state("roll_s")

    q = jnp.asarray(32.0)
    np.testing.assert_allclose(np.asarray(q * jax.jacfwd(roll_s)(q)),
                               np.asarray(s.series("roll_s", "trailer.m")), rtol=1e-6,
                               atol=1e-9)


def test_importance_ranks_outline_parameters_last():
    p = TruckParams.nominal()
    wrt = ("trailer.h", "tractor.width", "trailer.x_rear", "axles.front.C_alpha")
    imp = importance(sensitivities(ramp_steer(duration=2.0), p, wrt))
    # body outline dimensions enter only the lane margin, never the dynamics
    for name in ("tractor.width", "trailer.x_rear"):
        assert np.all(np.asarray(imp.peak[wrt.index(name)]) == 0.0)
    assert set(imp.order()[-2:]) == {"tractor.width", "trailer.x_rear"}
    assert imp.ranking("roll_s")[0][0] == "trailer.h"


@pytest.mark.slow  # (1-2 minutes; `pytest -m slow`)
def test_closed_loop_ic_matches_central_differences():
    p, sc = TruckParams.nominal(), increasing_curve()
    wrt = ("trailer.m", "axles.trailer.C_alpha", "axles.front.C_alpha")
    loose = dict(solve=jt.SolveConfig(rtol=1e-10, atol=1e-10))
    closed = sensitivities(sc, p, wrt, open_loop=False, **loose)
    fd = sensitivities(sc, p, wrt, open_loop=False, method="central", rel_step=1e-4, **loose)
    err = mismatch(closed.normalised, fd.normalised)
    ranked = [closed.names.index(s) for s in RANKED_SIGNALS]
    # positions, yaw, roll, LTR and path deviations to 1e-3; the body rates (suspension
    # oscillations, whose tangents the step-size control does not see) to 1e-2
    assert err[:, ranked].max() < 1e-3, err[:, ranked].max()
    assert err.max() < 1e-2, err.max()
    # the controllers react: the lateral deviation of the tractor moves far less in closed
    # loop than with the nominal inputs replayed
    opened = sensitivities(sc, p, wrt, open_loop=True, **loose)
    for par in ("trailer.m", "axles.front.C_alpha"):
        c = np.abs(np.asarray(closed.series("lateral_t", par))).max()
        o = np.abs(np.asarray(opened.series("lateral_t", par))).max()
        assert c < 0.1 * o, (par, c, o)


@pytest.mark.slow  # (over a minute on 2 cores; `pytest -m slow`)
def test_open_loop_driver_reproduces_the_closed_loop_run():
    p, sc = TruckParams.nominal(), increasing_curve(duration=8.0)
    model = TractorSemitrailer()
    ref = simulate(model, sc, p, rtol=1e-10, atol=1e-10, outputs=False)
    driver = open_loop_driver(sc, p, solve=jt.SolveConfig(rtol=1e-10, atol=1e-10))
    rep = simulate(model, sc, p, controller=driver, rtol=1e-10, atol=1e-10, outputs=False)
    np.testing.assert_allclose(np.asarray(rep.x), np.asarray(ref.x), atol=1e-5)


def test_bad_requests_name_the_problem():
    p, sc = TruckParams.nominal(), ramp_steer(duration=0.5)
    with pytest.raises(ParameterError, match="trailer.mass"):
        sensitivities(sc, p, ("trailer.mass",))
    with pytest.raises(ParameterError, match="twice"):
        sensitivities(sc, p, ("trailer.m", "trailer.m"))
    with pytest.raises(ValueError, match="method"):
        sensitivities(sc, p, ("trailer.m",), method="adjoint")
    with pytest.raises(ValueError, match="unknown signal"):
        importance(sensitivities(sc, p, ("trailer.m",)), ["lateral_t"])


@pytest.mark.slow  # (1-2 minutes; `pytest -m slow`)
def test_sweep_grid_points_match_single_studies():
    p = TruckParams.nominal()
    sw = speed_steer_sweep(p, [30.0, 60.0], [5.0])
    for i, v in enumerate((30.0, 60.0)):
        s = sensitivities(ramp_steer(speed_kmh=v, delta_final_deg=5.0), p,
                          ("axles.trailer.C_alpha",))
        for k, sig in enumerate(sw.signals):
            np.testing.assert_allclose(float(sw.peak[i, 0, k]),
                                       float(s.peak()[0, s.names.index(sig)]), rtol=1e-9)
    assert not bool(np.asarray(sw.lift_off).any())  # 5 degrees: no wheel lifts off
