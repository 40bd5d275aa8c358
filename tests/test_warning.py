"""Indicators, ensemble risk and warning levels on hand-built trajectories and ratios."""

import math

import diffrax as dfx
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck.safety import (
    INDICATORS,
    Level,
    Limits,
    ensemble_risk,
    exceedance_events,
    first_exceedance,
    level,
    oscillations,
    severity,
)
from jaxtruck.sim import PathOutputs


P = jt.TruckParams.nominal()
LIMITS = Limits()  # 4 deg, 0.8
LANE = 3.5


def _traj(roll_t=0.0, roll_s=0.0, ltr=(0.0, 0.0), margin=(0.4, 0.4), n=5):
    """A trajectory of `n` samples whose last sample carries the given values (the others
    zero roll, zero LTR, centred in the lane)."""
    names = jt.state_names(P.axles)
    x = np.zeros((n, len(names)))
    x[-1, names.index("roll_t")] = roll_t
    x[-1, names.index("roll_s")] = roll_s
    LTR = np.zeros((n, 2))
    LTR[-1] = ltr
    m0 = (LANE - np.array([float(P.tractor.width), float(P.trailer.width)])) / 2
    lm = np.tile(m0, (n, 1))
    lm[-1] = margin
    z = np.zeros((n, 3))
    outs = jt.Outputs(Fz=z, Fy=z, LTR=jnp.asarray(LTR), ay=z[:, :2], articulation=z[:, 0],
                      hitch_x=z[:, 0], hitch_y=z[:, 0], lift_off=z, low_speed=z[:, 0])
    path = PathOutputs(s=jnp.arange(n, dtype=float), lateral=jnp.zeros((n, 2)),
                       lane_margin=jnp.asarray(lm))
    return jt.Trajectory(t=jnp.arange(n) * 0.1, x=jnp.asarray(x), z=jnp.zeros((n, 2)),
                         u=jnp.zeros((n, 3)), u_rate=jnp.zeros((n, 3)), outputs=outs, path=path,
                         result=dfx.RESULTS.successful, num_steps=jnp.asarray(1),
                         num_accepted_steps=jnp.asarray(1), num_rejected_steps=jnp.asarray(0),
                         state_names=names)


def _last(traj, column):
    return float(severity(traj, P, LIMITS, LANE)[-1, INDICATORS.index(column)])


LIM = math.radians(4.0)
EPS = 1e-9


@pytest.mark.parametrize("unit", ["roll_t", "roll_s"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_roll_at_below_and_above_the_limit(unit, sign):
    at, below, above = (_traj(**{unit: sign * v}) for v in (LIM, LIM - EPS, LIM + EPS))
    assert _last(at, unit) == pytest.approx(1.0, abs=1e-12)
    r_at = severity(at, P, LIMITS, LANE)[:, INDICATORS.index(unit)]
    assert np.isnan(float(first_exceedance(at.t, r_at)))  # at the limit: never exceeded
    assert _last(below, unit) < 1.0
    assert _last(above, unit) > 1.0
    r = severity(above, P, LIMITS, LANE)[:, INDICATORS.index(unit)]
    assert float(first_exceedance(above.t, r)) == pytest.approx(0.4)


@pytest.mark.parametrize("which", [0, 1])
def test_ltr_at_below_and_above_the_limit_of_either_unit(which):
    def ratio(v):
        ltr = [0.0, 0.0]
        ltr[which] = v
        return _last(_traj(ltr=tuple(ltr)), "ltr")

    assert ratio(0.8) == pytest.approx(1.0, abs=1e-12) and not ratio(0.8) > 1.0
    assert ratio(0.8 - EPS) < 1.0
    assert ratio(0.8 + EPS) > 1.0
    assert ratio(-0.8 - EPS) > 1.0  # either direction of the turn


def test_lane_edge_at_below_and_above():
    # the margin is the distance of the outermost corner to the lane edge: 0 on it
    assert _last(_traj(margin=(0.0, 0.3)), "lane") == pytest.approx(1.0, abs=1e-12)
    assert _last(_traj(margin=(0.3, 1e-9)), "lane") < 1.0
    assert _last(_traj(margin=(0.3, -1e-9)), "lane") > 1.0
    # centred and aligned: ratio 0 (for both units, whatever their widths)
    r0 = severity(_traj(), P, LIMITS, LANE)[0, INDICATORS.index("lane")]
    assert float(r0) == pytest.approx(0.0, abs=1e-12)
    # no path: NaN, never an exceedance
    tr = _traj()
    r = severity(tr, P, LIMITS, lane_width=None)[:, INDICATORS.index("lane")]
    assert np.all(np.isnan(np.asarray(r)))


def test_limits_check_their_units():
    with pytest.raises(jt.ParameterError, match=r"roll.*\[rad\]"):
        Limits(roll=-0.1)
    with pytest.raises(jt.ParameterError, match=r"ltr.*\[-\]"):
        Limits(ltr=1.5)
    with pytest.raises(jt.ParameterError, match=r"\[deg\]"):
        Limits.from_degrees(0.0)
    assert float(Limits.from_degrees(5.0).roll) == pytest.approx(math.radians(5.0))
    with pytest.raises(ValueError, match="outputs"):
        severity(jt.Trajectory(**{**_traj().__dict__, "outputs": None}), P, LIMITS, LANE)


def _ratios(peaks, n_t=11, peak_at=5):
    """(N, T, 4) ratios: each model's peak (one row of `peaks` (N, 4)) at sample `peak_at`."""
    peaks = np.asarray(peaks, float)
    r = np.zeros((len(peaks), n_t, 4))
    r[:, peak_at] = peaks
    return jnp.asarray(r)


def test_ensemble_risk_probability_earliest_worst():
    t = jnp.linspace(0.0, 1.0, 11)
    peaks = [[0.5, 0.9, 0.2, 0.0],   # nominal: safe
             [0.5, 1.2, 0.2, 0.0],   # trailer roll above
             [1.0, 0.5, 1.1, 3.0],   # roll_t exactly at (not above); LTR above; lane above
             [0.1, 0.1, 0.1, 0.0]]
    r = _ratios(peaks)
    r = r.at[1, 2, 1].set(1.05)  # model 1 exceeds earlier, at t = 0.2
    ok = jnp.ones(4, bool)
    risk = ensemble_risk(r, t, ok, indicators=("roll_t", "roll_s", "ltr"))
    np.testing.assert_allclose(risk.probability, [0.0, 0.25, 0.25, 0.25])
    assert float(risk.exceedance) == 0.5  # models 1 and 2 (lane not chosen: its 3.0 ignored)
    np.testing.assert_allclose(risk.earliest[1:3], [0.2, 0.5])
    assert np.isnan(float(risk.earliest[0]))
    np.testing.assert_allclose(risk.worst, [1.0, 1.2, 1.1, 3.0])
    assert float(risk.worst_selected) == pytest.approx(1.2)
    assert not bool(risk.nominal_exceeds)
    assert int(level(risk)) == Level.CRITICAL  # half the models exceed
    assert int(level(risk, critical=0.6)) == Level.WARNING
    # the lane-departure function sees only the lane
    lane = ensemble_risk(r, t, ok, indicators=("lane",))
    assert float(lane.exceedance) == 0.25 and float(lane.worst_selected) == 3.0


def test_a_failed_model_counts_as_exceeding_and_nan_does_not_poison():
    t = jnp.linspace(0.0, 1.0, 11)
    r = _ratios([[0.2, 0.2, 0.2, 0.0]] * 4)
    r = r.at[3].set(jnp.nan)  # a model whose solve failed: NaN states
    risk = ensemble_risk(r, t, jnp.array([True, True, True, False]))
    assert float(risk.exceedance) == 0.25
    assert float(risk.earliest[1]) == 0.0  # at once
    assert np.isinf(float(risk.worst_selected))
    assert int(level(risk)) == Level.WARNING
    # NaN lane columns of models that solved (no path) are no exceedance
    r2 = _ratios([[0.2, 0.2, 0.2, 0.0]] * 2).at[:, :, 3].set(jnp.nan)
    risk2 = ensemble_risk(r2, t, jnp.ones(2, bool), indicators=("roll_s", "lane"))
    assert float(risk2.exceedance) == 0.0 and float(risk2.worst_selected) == pytest.approx(0.2)


def test_levels_at_their_thresholds():
    t = jnp.linspace(0.0, 1.0, 11)
    ok = jnp.ones(4, bool)

    def lvl(peaks_s):
        return Level(int(level(ensemble_risk(_ratios([[0, s, 0, 0] for s in peaks_s]), t, ok),
                                caution=0.9, critical=0.5)))

    assert lvl([0.5, 0.5, 0.89, 0.5]) == Level.NONE
    assert lvl([0.5, 0.5, 0.9, 0.5]) == Level.CAUTION
    assert lvl([0.5, 0.5, 1.0, 0.5]) == Level.CAUTION  # at the limit: not exceeded
    assert lvl([0.5, 0.5, 1.0 + 1e-9, 0.5]) == Level.WARNING
    assert lvl([0.5, 1.01, 1.01, 0.5]) == Level.CRITICAL  # half the models
    assert lvl([1.01, 0.5, 0.5, 0.5]) == Level.CRITICAL  # the nominal model (member 0)
    assert all(isinstance(m.message, str) and m.message for m in Level)
    assert Level.WARNING > Level.CAUTION > Level.NONE


def test_oscillation_count():
    t = np.linspace(0.0, 10.0, 1001)
    rate = 0.1 * np.sin(2 * np.pi * 0.5 * t)  # 5 cycles: 10 half waves, 9 reversals
    assert int(oscillations(jnp.asarray(rate), 0.02)) == 9
    assert int(oscillations(jnp.asarray(rate), 0.2)) == 0  # never above the threshold
    # wiggles around zero below the threshold between two big samples of the same sign
    wiggle = np.array([0.05, 0.01, -0.01, 0.01, -0.01, 0.05, -0.05])
    assert int(oscillations(jnp.asarray(wiggle), 0.02)) == 1


def test_exceedance_events():
    r = jnp.array([0.5, 1.2, 1.3, 0.9, 1.0, 1.01, 0.2])
    assert int(exceedance_events(r)) == 2
    assert int(exceedance_events(jnp.array([1.5, 0.5, 2.0]))) == 2  # starting above counts
    assert int(exceedance_events(jnp.array([1.0, 1.0]))) == 0
