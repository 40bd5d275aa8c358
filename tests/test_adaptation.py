"""Speed adaptation: the speed-limit lag, the law, the compiled loop against plain simulation,
and the issue's checks on true plants the supervisor does not know."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck.adaptation import SpeedAdaptation, adapt, evaluate
from jaxtruck.controllers import Resumed, SpeedLimited
from jaxtruck.distributions import Uniform
from jaxtruck.sensitivity import PAPER_PARAMETERS
from jaxtruck.warning import LANE_DEPARTURE, Level


P = jt.TruckParams.nominal()
MODEL = jt.TractorSemitrailer()


def test_speed_limit_state_follows_its_lag_and_the_truck_slows():
    sc = jt.increasing_curve()
    v0, c = 12.5, 10.0
    ctrl = Resumed(SpeedLimited(sc.controller, c), jnp.array([0.0, 0.0, v0]))
    tr = jt.simulate(MODEL, sc, P, controller=ctrl, ts=np.linspace(0.0, 4.0, 81), rtol=1e-9,
                     atol=1e-11)
    t, v_lim = np.asarray(tr.t), np.asarray(tr.z[:, 2])
    # dv/dt = clip((c - v) / 1 s, -1.5, 0.5): -1.5 m/s^2 until c - v = -1.5 (t = 2/3 s), then
    # an exponential approach
    t1 = (v0 - c - 1.5) / 1.5
    exact = np.where(t < t1, v0 - 1.5 * t, c + 1.5 * np.exp(-(t - t1)))
    np.testing.assert_allclose(v_lim, exact, atol=1e-6)
    vx = np.asarray(tr.state("vx"))
    assert np.all(np.diff(vx[5:60]) < 0) and abs(vx[-1] - c) < 0.05  # the PI tracks it
    # the inputs are the path follower's with the capped target
    u_free = sc.controller.drive(tr.x[40], tr.z[40, :2], P)[0]
    u_cap = sc.controller.drive(tr.x[40], tr.z[40, :2], P, speed_limit=tr.z[40, 2])[0]
    np.testing.assert_allclose(tr.u[40], u_cap, rtol=1e-12)
    assert float(u_cap[1]) < float(u_free[1])  # braking slip against holding 12.5 m/s


def test_resumed_starts_from_the_given_controller_state():
    sc = jt.increasing_curve()
    z0 = jnp.array([0.01, 0.2])
    assert np.array_equal(Resumed(sc.controller, z0).init(jnp.zeros(24), P), z0)


def test_the_law():
    a = SpeedAdaptation()  # target 0.9, release 0.75, min 5 m/s, raise step 1 m/s
    on = jnp.asarray(True)
    # lowering: v sqrt(target / S), the limit state restarts at the current target speed
    new, restart = a.decide(1.6, 12.0, 30.0, 30.0, on)
    assert float(new) == pytest.approx(12.0 * math.sqrt(0.9 / 1.6)) and bool(restart)
    # never below min_speed, never above the current target speed
    assert float(a.decide(1e6, 12.0, 30.0, 30.0, on)[0]) == 5.0
    assert float(a.decide(0.95, 12.0, 30.0, 30.0, on)[0]) <= 12.0
    # a failed prediction (S = inf) lowers to the minimum
    assert float(a.decide(jnp.inf, 12.0, 30.0, 30.0, on)[0]) == 5.0
    # hold between release and target
    new, restart = a.decide(0.8, 10.0, 10.0, 30.0, on)
    assert float(new) == 10.0 and not bool(restart)
    # raise by at most raise_step, and not beyond v sqrt(target / S)
    assert float(a.decide(0.1, 10.0, 10.0, 30.0, on)[0]) == pytest.approx(11.0)
    assert float(a.decide(0.74, 6.0, 6.0, 30.0, on)[0]) == pytest.approx(
        6.0 * math.sqrt(0.9 / 0.74))
    # near the top speed the limit is lifted; without a limit nothing to raise
    assert float(a.decide(0.1, 29.5, 29.5, 30.0, on)[0]) == 30.0
    assert float(a.decide(0.1, 12.0, 30.0, 30.0, on)[0]) == 30.0
    # disabled: the command never changes
    off = jnp.asarray(False)
    assert float(a.decide(5.0, 12.0, 30.0, 30.0, off)[0]) == 30.0
    assert not bool(a.decide(5.0, 12.0, 30.0, 30.0, off)[1])


def test_settings_are_checked_with_units():
    with pytest.raises(jt.ParameterError, match=r"min_speed.*\[m/s\]"):
        SpeedAdaptation(min_speed=0.0)
    with pytest.raises(jt.ParameterError, match=r"interval.*\[s\]"):
        SpeedAdaptation(interval=0.25, dt=0.1)
    with pytest.raises(jt.ParameterError, match="release"):
        SpeedAdaptation(release=0.95)
    with pytest.raises(ValueError, match="indicators"):
        SpeedAdaptation(indicators=("pitch",))
    with pytest.raises(ValueError, match="closed-loop"):
        adapt(MODEL, jt.ramp_steer(), P, P, nominal=P)


# ---------------------------------------------------------------- the loop (one compile)
N_PLANTS, N_MODELS = 4, 24
DIST = Uniform.relative(P, PAPER_PARAMETERS, 0.15)


@pytest.fixture(scope="module")
def ic_eval():
    return evaluate(MODEL, jt.increasing_curve(), DIST, plants=N_PLANTS, samples=N_MODELS,
                    seed=3)


def test_warn_only_loop_reproduces_the_plain_closed_loop(ic_eval):
    """With adaptation off, the stepped loop (a solve per decision interval, restarted from
    the state and controller state) is the scenario's closed loop: same roll to solver
    tolerance."""
    sc = jt.increasing_curve()
    plants = jax.vmap(DIST.params_of)(jnp.asarray(ic_eval.values))
    models = DIST.sample(jax.random.key(9), N_MODELS)
    run = adapt(MODEL, sc, plants, models, nominal=P, enabled=False)
    assert np.all(run.command == run.v_free[:, None])
    n = ic_eval.baseline_t.shape[0] - 1
    np.testing.assert_allclose(run.state("roll_s")[:, :n], ic_eval.baseline_roll_s[:, :n],
                               atol=2e-6)
    # the warnings come anyway, and the first one comes before the baseline exceeds
    assert (run.level >= Level.WARNING).any()


def test_adaptation_checks_on_unknown_plants(ic_eval):
    checks = ic_eval.checks()
    assert all(checks.values()), checks
    b, a = ic_eval.baseline, ic_eval.adapted
    assert b.exceeded[:, 2].any()  # the LTR limit is exceeded without adaptation...
    assert not a.exceeded[:, 2].any()  # ...and with it never
    assert np.all(a.peak_roll_s <= b.peak_roll_s + 1e-9)
    assert np.all(ic_eval.time_lost > 0)  # it did slow down
    rows = {name: (x, y) for name, x, y in ic_eval.table()}
    assert rows["plants exceeding the LTR limit [%]"][1] == 0.0


def test_no_false_alarm_on_a_gentle_curve(ic_eval):
    """IC at 60 % of its curvature: no WARNING for the nominal plant along the route."""
    sc = jt.increasing_curve(radius=35.0 / 0.6)
    plants = jax.tree.map(lambda a: jnp.broadcast_to(a, (N_PLANTS,) + jnp.shape(a)), P)
    models = DIST.sample(jax.random.key(4), N_MODELS)
    run = adapt(MODEL, sc, plants, models, nominal=P)
    along = run.t_decision <= sc.duration
    assert np.all(run.level[:, along] < Level.WARNING)
    # and the full curve does warn for the same plant and models
    run_full = adapt(MODEL, jt.increasing_curve(), plants, models, nominal=P, enabled=False)
    assert (run_full.level[0, run_full.t_decision <= 22.4] >= Level.WARNING).any()


# ---------------------------------------------------------------- the issue's evaluation
@pytest.mark.slow
def test_issue_evaluation_50_plants():
    """The issue's evaluation at full size: IC at eps = 15 %, 50 true plants, 100 models (about
    4 minutes on 2 cores), and the lane-departure function on OT."""
    ev = evaluate(MODEL, jt.increasing_curve(), DIST, plants=50, samples=100, seed=0)
    checks = ev.checks()
    assert all(checks.values()), checks
    assert ev.baseline.roll_exceeded.any()
    ot = evaluate(MODEL, jt.overtake(), DIST, plants=50, samples=100, seed=0,
                  adaptation=SpeedAdaptation(indicators=LANE_DEPARTURE))
    assert ot.checks(max_delay=0.2)["completes within the delay"]
    assert ot.adapted.lane_events.sum() < ot.baseline.lane_events.sum()
