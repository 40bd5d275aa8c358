"""The robust planner: the planned path follower against the plain one and against the
geometry of an offset path, the risk measure, its gradients against central differences of
the same measure (extended), and (slow, each a few minutes of compilation on 2 cores:
`pytest -m slow tests/test_planning.py`) the planner in the loop, the real-time planner and
the command line on the overtake."""

import dataclasses
import json
import logging
import math
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import jaxtruck as jt
from helpers import assert_fits_layout
from jaxtruck.model import ParameterError
from jaxtruck.safety import (
    PLAN_INDICATORS,
    Context,
    OnlinePlanner,
    Plan,
    PlanRisk,
    RobustPlanner,
    cvar,
    decide,
    plan_risk,
    plan_run,
    risk_gradients,
)
from jaxtruck.sim import Planned
from jaxtruck.uncertainty import PAPER_PARAMETERS, Uniform


P = jt.TruckParams.nominal()
MODEL = jt.TractorSemitrailer()
IC = jt.increasing_curve()
V = 12.5  # [m/s] the increasing curve's speed
RK4_RISK_RTOL = 1e-3  # the fixed-step risk against the adaptive one at tolerances 1e-9


def _bank(n: int, seed: int = 1):
    """The nominal model and `n` draws at eps 15 % (member 0 nominal)."""
    models = Uniform.relative(P, PAPER_PARAMETERS, 0.15).sample(jax.random.key(seed), n)
    return jax.tree.map(lambda a, b: jnp.concatenate([jnp.asarray(a)[None], b]), P, models)


@pytest.fixture(scope="module")
def in_the_curve():
    """The nominal closed-loop run on the increasing curve, and its state at 12 s (radius
    about 57 m, the trailer's rear corner near the inner lane edge)."""
    tr = jt.simulate(MODEL, IC, P, outputs=True)
    k = int(round(12.0 / IC.dt_save))
    return tr, tr.x[k], tr.z[k], float(tr.t[k])


def test_a_plan_that_holds_is_the_path_follower(in_the_curve):
    """Speed knots at the profile's (constant) speed and no offset: the planned follower's run
    is the scenario's own closed loop."""
    tr, *_ = in_the_curve
    plan = Plan(jnp.full(6, V), jnp.zeros(6))
    mine = jt.simulate(MODEL, IC, P, controller=plan.controller(IC.controller, 0.0))
    np.testing.assert_allclose(mine.x, tr.x, rtol=0, atol=1e-9)


def test_an_offset_moves_the_truck_by_that_much_on_a_straight():
    """On a straight road both units settle onto the path shifted by the offset, d = 0.6 m to
    the left (independent fact: the goal lies on the shifted line, and on a straight the
    trailer tracks the tractor)."""
    path = jt.sim.Path.from_segments([jt.sim.straight(300.0)])
    follower = jt.sim.PathFollower(path=path, speed=jt.sim.constant_speed(10.0))
    sc = jt.Scenario(name="straight", duration=18.0, speed=10.0, controller=follower, path=path)
    ctrl = Planned(follower, jnp.full(6, 10.0), jnp.array([0.0, 0.6, 0.6, 0.6, 0.6, 0.6]), 0.0)
    tr = jt.simulate(MODEL, sc, P, controller=ctrl, ts=jnp.linspace(0.0, 18.0, 19))
    px, py, _ = follower.reference_point(tr.x[-1], P)
    assert abs(float(follower.path.project(px, py)[1]) - 0.6) < 2e-3
    np.testing.assert_allclose(tr.path.lateral[-1], [0.6, 0.6], atol=2e-3)
    assert abs(float(tr.x[-1, 0]) - 10.0) < 1e-3
    v, d = ctrl.at(jnp.array([0.0, 0.5, 1.0, 7.0]))
    np.testing.assert_allclose(d, [0.0, 0.3, 0.6, 0.6])


def test_cvar_is_the_mean_of_the_worst_fraction():
    v = jnp.array([3.0, 10.0, 1.0, 9.0, 2.0, 8.0, 4.0, 7.0, 5.0, 6.0])
    assert float(cvar(v, 0.9)) == 10.0
    assert math.isclose(float(cvar(v, 0.75)), (10 + 9 + 0.5 * 8) / 2.5)
    assert math.isclose(float(cvar(v, 0.0)), 5.5)
    assert float(cvar(v[:3], 0.9)) == 10.0  # fewer than 1 / (1 - alpha) values: the worst


@pytest.fixture(scope="module")
def gradients(in_the_curve):
    """The risk gradients of a plan that slows and swings out, over 4 models, with the
    default fixed-step predictions (a central difference sees the same steps as the
    derivative)."""
    _, x, z, t0 = in_the_curve
    planner = RobustPlanner(beta=20.0, horizon=3.0, tail=1.0)
    plan = Plan(jnp.array([V, 12.0, 11.5, 11.0]), jnp.array([0.0, -0.2, -0.4, -0.4]))
    bank = _bank(3)
    rg = risk_gradients(MODEL, IC, plan, bank, x0=x, z0=z, t0=t0, planner=planner)
    return planner, plan, bank, (x, z, t0), rg


@pytest.mark.extended
def test_risk_gradients_match_central_differences(gradients):
    """d CVaR / d speed knot, d CVaR / d offset knot and d CVaR / d (the trailer's CoG height
    in every model) against central differences of the same risk measure, for the trailer's
    roll, LTR and the trailer's lane ratio."""
    planner, plan, bank, (x, z, t0), rg = gradients

    def risk(plan, bank):
        return np.asarray(plan_risk(MODEL, IC, plan, bank, x0=x, z0=z, t0=t0,
                                    planner=planner).risk)

    np.testing.assert_allclose(risk(plan, bank), rg.risk, rtol=1e-8)
    checks = [("speed", 2, 0.01, rg.wrt_plan.speed[:, 2]),
              ("offset", 2, 0.01, rg.wrt_plan.offset[:, 2])]
    for field, k, h, g in checks:
        base = getattr(plan, field)
        plus = Plan(**{"speed": plan.speed, "offset": plan.offset, field: base.at[k].add(h)})
        minus = Plan(**{"speed": plan.speed, "offset": plan.offset, field: base.at[k].add(-h)})
        fd = (risk(plus, bank) - risk(minus, bank)) / (2 * h)
        for i in (1, 2, 4):  # roll_s, ltr, lane_s
            np.testing.assert_allclose(g[i], fd[i], rtol=2e-4, atol=1e-6 * abs(fd).max())
    h = 1e-3  # [m] on every model's trailer CoG height
    up = eqx.tree_at(lambda b: b.trailer.h, bank, bank.trailer.h + h)
    down = eqx.tree_at(lambda b: b.trailer.h, bank, bank.trailer.h - h)
    fd = (risk(plan, up) - risk(plan, down)) / (2 * h)
    for i in (1, 2):
        np.testing.assert_allclose(rg.wrt_params.trailer.h[i], fd[i], rtol=2e-4)
        assert rg.wrt_params.trailer.h[i] > 0  # a higher trailer CoG rolls and loads more
    np.testing.assert_allclose(np.sum(rg.wrt_models.trailer.h, axis=1), rg.wrt_params.trailer.h)
    assert rg.wrt_plan.offset.shape == (len(PLAN_INDICATORS), 4)


@pytest.mark.extended
def test_fixed_step_predictions_match_the_adaptive_solve(gradients, caplog):
    """A second method: the risk of the default fixed RK4 steps (0.05 s) against Tsit5 at
    tolerances 1e-9, on every indicator and model; and a second call with a new plan
    compiles nothing."""
    planner, plan, bank, (x, z, t0), rg = gradients
    exact = plan_risk(MODEL, IC, plan, bank, x0=x, z0=z, t0=t0,
                      planner=dataclasses.replace(planner, step=None, rtol=1e-9, atol=1e-11))
    mine = plan_risk(MODEL, IC, plan, bank, x0=x, z0=z, t0=t0, planner=planner)
    np.testing.assert_allclose(mine.peak, exact.peak, rtol=RK4_RISK_RTOL)
    np.testing.assert_allclose(mine.progress, exact.progress, rtol=1e-6)
    again = Plan(plan.speed - 0.5, plan.offset)
    jax.config.update("jax_log_compiles", True)
    try:
        with caplog.at_level(logging.WARNING):
            rg2 = risk_gradients(MODEL, IC, again, bank, x0=x, z0=z, t0=t0, planner=planner)
    finally:
        jax.config.update("jax_log_compiles", False)
    compiles = [r.getMessage() for r in caplog.records if "Compiling" in r.getMessage()]
    assert not compiles, compiles
    assert not np.allclose(rg2.risk, rg.risk)


@pytest.mark.extended
def test_indicators_left_out_of_the_tail_are_as_without_a_tail(gradients):
    """A tail that counts no indicator gives the risk of no tail (the same horizon; the
    solver's last steps before the horizon's end differ); the planner's own tail raises the
    indicators it counts and leaves the others."""
    planner, plan, bank, (x, z, t0), rg = gradients

    def risk(**kw):
        pl = dataclasses.replace(planner, **kw)
        return np.asarray(plan_risk(MODEL, IC, plan, bank, x0=x, z0=z, t0=t0, planner=pl).risk)

    none = risk(tail_indicators=())
    np.testing.assert_allclose(none, risk(tail=0.0), rtol=1e-4)  # last steps differ
    counted = np.array([i in planner.tail_indicators for i in PLAN_INDICATORS])
    mine = np.asarray(rg.risk)
    assert np.all(mine[counted] >= none[counted]) and np.any(mine[counted] > none[counted]
                                                             + 1e-3)  # peaks over more time
    np.testing.assert_allclose(mine[~counted], none[~counted], rtol=1e-9)


@pytest.mark.extended
def test_a_failed_model_counts_as_exceeding_and_leaves_the_others(gradients):
    planner, plan, bank, (x, z, t0), _ = gradients
    bad = eqx.tree_at(lambda b: b.trailer.m, bank, bank.trailer.m.at[2].set(jnp.nan))
    good = plan_risk(MODEL, IC, plan, bank, x0=x, z0=z, t0=t0, planner=planner)
    pr = plan_risk(MODEL, IC, plan, bad, x0=x, z0=z, t0=t0, planner=planner)
    ok, peak, rest = np.asarray(pr.ok), np.asarray(pr.peak), [0, 1, 3]
    assert not ok[2] and ok[rest].all()
    np.testing.assert_array_equal(peak[2], planner.failed_ratio)
    np.testing.assert_array_equal(peak[rest], np.asarray(good.peak)[rest])


def test_every_plan_keeps_its_bounds_and_one_at_the_lowest_speed_can_speed_up():
    """For any theta the speed steps keep within -decel_max .. accel_max, the speeds within
    min_speed .. the top speed and the offsets within offset_max; a plan at the lowest speed
    has the analytic derivative of its next knot towards a faster one, (accel_max - 0)
    sigmoid'(theta) times the period (a clip there would give none)."""
    pl = RobustPlanner()
    theta = 4.0 * jax.random.normal(jax.random.key(3), (200, 2, pl.knots - 1))
    v0 = jnp.linspace(5.0, 12.5, 200)
    plans = jax.vmap(lambda th, v: pl.plan(th, v, 0.0, 12.5))(theta, v0)
    acc = np.diff(np.asarray(plans.speed), axis=-1) / pl.interval
    assert acc.min() >= -1.5 - 1e-12 and acc.max() <= 0.5 + 1e-12
    assert np.asarray(plans.speed).min() >= 5.0 - 1e-12
    assert np.asarray(plans.speed).max() <= 12.5 + 1e-12
    assert np.abs(np.asarray(plans.offset)).max() <= 1.0
    th = pl.theta_hold()
    dv = jax.grad(lambda t: pl.plan(t, 5.0, 0.0, 12.5).speed[1])(th)[0, 0]
    s = jax.nn.sigmoid(th[0, 0])
    np.testing.assert_allclose(dv, 0.5 * s * (1 - s) * pl.interval, rtol=1e-12)


def _stand_in(calls, bound):
    """A stand-in for the plan's risk: objective sum (theta - 1)^2, excess theta[0, 0] -
    `bound` where positive; `calls` counts the traces."""
    def evaluate(planner, ctx, theta):
        calls.append(1)
        excess = jnp.maximum(theta[0, 0] - bound, 0.0)
        pr = PlanRisk(risk=jnp.full(5, excess), peak=jnp.zeros((1, 5)),
                      progress=jnp.zeros(()), ok=jnp.ones(1, bool))
        return jnp.sum((theta - 1.0) ** 2), (pr, excess)
    return evaluate


@pytest.mark.parametrize("bound", [np.inf, 0.6, -1.0])
def test_a_decision_traces_one_gradient_and_keeps_the_best_candidate(monkeypatch, bound):
    """Against an independent loop of Adam steps on a stand-in risk: every iterate and the
    fallback are the candidates, a safe one beats an unsafe one, then the lower objective;
    the start's risk is the fallback's. The traces do not grow with the iterations (one
    gradient for all of them: the compile time of a decision does not either)."""
    from jaxtruck.safety import _plan_search

    pl = RobustPlanner(learning_rate=0.3)
    theta0 = jnp.zeros((2, pl.knots - 1))
    fallback = jnp.full((2, pl.knots - 1), 0.5)
    ctx = Context(None, None, None, None, None, jnp.asarray(V), jnp.asarray(0.0), None, None,
                  None, jnp.asarray(V), V)
    traces = []
    for n in (2, 6):
        calls = []
        monkeypatch.setattr(_plan_search, "_evaluate", _stand_in(calls, bound))
        dec = decide(pl, ctx, theta0, iterations=n, fallback=fallback)
        traces.append(len(calls))
        # the reference: plain Adam in Python, the candidates ranked by the documented rule
        opt = optax.adam(0.3)
        th, state, cands = np.asarray(theta0), opt.init(theta0), [np.asarray(fallback)]
        for _ in range(n):
            cands.append(np.asarray(th))
            g = 2.0 * (th - 1.0)
            upd, state = opt.update(g, state, th)
            th = np.asarray(optax.apply_updates(th, upd))
        key = [(c[0, 0] > bound, float(np.sum((c - 1.0) ** 2))) for c in cands]
        best = cands[min(range(len(cands)), key=lambda i: key[i])]
        np.testing.assert_allclose(dec.theta, best, rtol=1e-12)
        assert int(dec.iterations) == n and bool(dec.safe) == (best[0, 0] <= bound)
        np.testing.assert_allclose(dec.risk_start.risk, max(0.5 - bound, 0.0))
    assert traces == [2, 2]  # the fallback's evaluation and the one gradient


def test_planners_differing_in_indicators_and_offset_share_one_compilation():
    """The speed-only planner of a comparison (the rollover indicators, no offset) and the
    full one differ only in what `shared` holds as an array: in that form a jitted function
    of the planner traces once for both, and each keeps its own plan and objective exactly
    (no offset past the one in force; only the constraining risks count above the target)."""
    full = RobustPlanner()
    speed = dataclasses.replace(full, plan_offset=False, indicators=("roll_t", "roll_s", "ltr"))
    theta = jnp.array([[0.3, -0.2, 1.0, 0.0, -1.5], [0.4, -0.7, 0.2, 1.1, 0.0]])
    pr = PlanRisk(risk=jnp.array([0.95, 0.5, 0.92, 0.97, 0.99]), peak=jnp.zeros((1, 5)),
                  progress=jnp.asarray(40.0), ok=jnp.ones(1, bool))
    traces = []

    @eqx.filter_jit
    def run(planner):
        traces.append(1)
        plan = planner.plan(theta, jnp.asarray(V), jnp.asarray(0.2), jnp.asarray(V + 2.0))
        return plan.speed, plan.offset, planner.objective(plan, pr, V)

    out = {}
    for name, pl in (("speed", speed), ("full", full)):
        out[name] = run(pl.shared())
        jax.tree.map(np.testing.assert_array_equal, out[name], run(pl))
    assert len(traces) == 3  # each plain planner, and the shared form once for both
    np.testing.assert_array_equal(out["speed"][1], [0.2, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(out["full"][1][1:], full.offset_max * np.tanh(theta[1]),
                               rtol=1e-12)  # offset_max tanh(theta)
    np.testing.assert_allclose(out["speed"][2][1], 0.05, rtol=1e-12)  # roll_t: 0.95 - 0.9
    np.testing.assert_allclose(out["full"][2][1], 0.09, rtol=1e-12)  # lane_s: 0.99 - 0.9
    with pytest.raises(ParameterError, match="before shared"):  # no silent full planner
        dataclasses.replace(full.shared(), plan_offset=False)


def test_the_table_of_plants_that_never_complete_is_nan_without_a_warning():
    """A method with which no plant reaches the route's end (a short run) has no completion
    time or mean speed: NaN in the table, and the targets say it does not complete in time;
    NumPy's empty-slice warning is not printed."""
    from jaxtruck.safety import Outcome, PlanningComparison

    def outcome(t_complete):
        p = len(t_complete)
        return Outcome(t_complete=np.array(t_complete), peak=np.full((p, 4), 0.5),
                       peak_roll_s=np.full(p, 0.01), oscillations=np.zeros(p),
                       lane_events=np.zeros(p), min_speed=np.full(p, 10.0),
                       failed=np.zeros(p, bool))

    methods = ("none", "rule", "plan-speed-offset")
    times = {"none": [20.0, 21.0], "rule": [22.0, 24.0], "plan-speed-offset": [np.nan] * 2}
    per = lambda v: {m: np.full(2, v) for m in methods}  # noqa: E731
    cmp = PlanningComparison(
        outcomes={m: outcome(times[m]) for m in methods}, margin_s=per(0.1), margin_t=per(0.2),
        mean_speed={m: 200.0 / np.array(times[m]) for m in methods}, runs={},
        values=np.zeros((2, 1)), names=("trailer.h",), scenario="increasing-curve",
        methods=methods)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rows = dict(cmp.table())
        checks = cmp.checks()
    assert rows["time to complete, mean [s]"][:2] == [20.5, 23.0]
    assert math.isnan(rows["time to complete, mean [s]"][2])
    assert math.isnan(rows["mean speed, mean [km/h]"][2])
    assert rows["plants that completed the route [%]"] == [100.0, 100.0, 0.0]
    assert checks["trailer inside its lane on every plant"]
    assert not checks["completes no later than the rule"]


def _rk4_gain(z):
    return abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def test_the_prediction_step_keeps_rk4_stable_at_the_top_speed():
    """The fastest mode of the closed loop (the tyres' slip relaxation), from the eigenvalues
    of the field's Jacobian at the overtake's start (65 km/h), scaled to its top speed (85
    km/h; the rate is proportional to speed): RK4 at the default 0.05 s is unstable there,
    so the planner shortens the step to one whose RK4 gain is below 1 at the top speed; on
    the increasing curve (45 km/h) it keeps 0.05 s, stable."""
    from jaxtruck.safety._planning import top_speed

    for sc, kept in ((jt.overtake(), False), (IC, True)):
        x0 = sc.initial_state(P)
        loop = jt.sim.ClosedLoop(MODEL, sc.controller, x0.shape[0])
        jac = jax.jacfwd(lambda y: loop.field(0.0, y, P))(loop.initial(x0, P))
        ev = np.linalg.eigvals(np.asarray(jac))
        fastest = ev[np.argmax(np.abs(ev))] * top_speed(sc) / float(x0[0])
        assert fastest.real < 0 and abs(fastest.imag) < 1e-6 * abs(fastest)
        step = RobustPlanner().fitted(sc, P).step
        assert step is not None and _rk4_gain(fastest * step) < 0.99
        assert (step == 0.05) == kept and (_rk4_gain(fastest * 0.05) < 1.0) == kept
        assert math.isclose(RobustPlanner().dt / step, round(RobustPlanner().dt / step))
    assert RobustPlanner(step=None).fitted(IC, P).step is None
    with pytest.raises(ParameterError, match=r"step = 0.03 \[s\]"):
        RobustPlanner(step=0.03)


def test_settings_are_checked_with_units():
    for kw, match in (({"horizon": 4.5}, r"horizon = 4.5 \[s\]"),
                      ({"indicators": ("lane",)}, "indicators"),
                      ({"offset_max": -1.0}, r"offset_max = -1.0 \[m\]"),
                      ({"alpha": 1.0}, r"alpha = 1.0 \[-\]"),
                      ({"tail_indicators": ("roll",)}, "tail_indicators")):
        with pytest.raises(ParameterError, match=match):
            RobustPlanner(**kw)


@pytest.fixture(scope="module")
def short_runs():
    """Two plants (the nominal one and a heavier, higher trailer) through the first 6 s of
    the increasing curve (into its start), with 3 models and 3 Adam steps a decision."""
    plants = jax.tree.map(lambda a: jnp.stack([a, a]), P)
    plants = eqx.tree_at(lambda p: (p.trailer.m, p.trailer.h), plants,
                         (plants.trailer.m.at[1].mul(1.15), plants.trailer.h.at[1].mul(1.15)))
    models = jax.tree.map(lambda a: a[1:], _bank(3))
    both = plan_run(MODEL, IC, plants, models, nominal=P,
                    planner=RobustPlanner(iterations=3, horizon=3.0, tail=1.0), duration=6.0)
    return plants, both


@pytest.mark.slow
def test_the_planner_in_the_loop_keeps_its_plans_in_bounds(short_runs):
    """Every plan starts where the one in force is (continuity of the target), its speed
    steps keep within the acceleration bounds, its offset within offset_max; a decision that
    starts from a safe plan keeps a safe one."""
    _, run = short_runs
    pl = RobustPlanner(horizon=3.0, tail=1.0)
    sp, off = run.speed_plan, run.offset_plan
    np.testing.assert_allclose(sp[:, 1:, 0], sp[:, :-1, 1], atol=1e-12)
    np.testing.assert_allclose(off[:, 1:, 0], off[:, :-1, 1], atol=1e-12)
    acc = np.diff(sp, axis=-1) / pl.interval
    assert np.all(acc >= -float(pl.decel_max) - 1e-9) and np.all(acc <= float(pl.accel_max) + 1e-9)
    assert np.all(np.abs(off) <= float(pl.offset_max) + 1e-12)
    assert run.x.shape == (2, 600, len(run.state_names)) and np.all(run.step_status == 0)
    sel = np.array([i in pl.indicators for i in PLAN_INDICATORS])
    worst = lambda r: np.max(np.maximum(r[..., sel] - float(pl.target), 0), -1)  # noqa: E731
    assert np.all(run.safe == (worst(run.risk) <= 0))
    assert np.all(run.safe[worst(run.risk_start) <= 0])  # a safe start is never given up


@pytest.mark.slow
def test_online_planner_is_the_compiled_decision_and_degrades_gracefully(in_the_curve):
    """With time enough, the real-time planner's decision is the compiled `decide`'s (the
    same iterations, one by one); with no time left it keeps the last plan moved on (its first
    knot is where the last plan was one period later) and says so."""
    tr, x, z, t0 = in_the_curve
    bank = _bank(2)
    pl = RobustPlanner(iterations=3, horizon=3.0, tail=1.0)
    online = OnlinePlanner(MODEL, IC, bank, planner=pl, budget=1e9)
    online.warm_up(x, z)
    first = online.decide(x, z, t0)
    assert first.iterations == 3 and not first.out_of_time and first.decision is not None
    ctx = Context(MODEL, IC, x, z, jnp.asarray(t0), jnp.asarray(V), jnp.asarray(0.0), bank,
                  jt.SolveConfig(), jnp.asarray(IC.route_end), jnp.asarray(V), V)
    ref = eqx.filter_jit(decide)(pl, ctx, pl.theta_hold())
    np.testing.assert_allclose(first.plan.speed, ref.plan.speed, rtol=1e-12)
    np.testing.assert_allclose(first.plan.offset, ref.plan.offset, rtol=1e-12, atol=1e-12)
    online.budget = 0.0
    k = int(round((t0 + 1.0) / IC.dt_save))
    late = online.decide(tr.x[k], tr.z[k], t0 + 1.0)
    assert late.decision is None and late.out_of_time and late.iterations == 0
    assert "kept the last plan" in late.message
    np.testing.assert_allclose(late.plan.speed[0], first.plan.speed[1])
    np.testing.assert_allclose(late.plan.offset[:-1], first.plan.offset[1:])


@pytest.mark.slow
def test_plan_cli_on_the_overtake_writes_its_layout_and_summary(tmp_path, capsys):
    """In process, one plant and one model over the first 4 s of the overtake, the planner
    with offset and the rule: the table, the npz against its layout, the summary JSON."""
    from jaxtruck.cli import main
    from jaxtruck.io import PLAN

    out, summary = tmp_path / "plan.npz", tmp_path / "plan.json"
    assert main(["plan", "--scenario", "overtake", "--scenario-set", "duration=4",
                 "--plants", "1", "--samples", "1", "--iterations", "2",
                 "--methods", "rule,plan-speed-offset", "--out", str(out),
                 "--summary", str(summary)]) == 0
    text = capsys.readouterr().out
    assert "plants with the trailer outside its lane [%]" in text and "targets:" in text
    assert_fits_layout(PLAN, out)
    with np.load(out) as f:
        assert list(f["methods"]) == ["none", "rule", "plan-speed-offset"]
        assert f["plan_speed_offset_speed_plan"].shape == (1, 5, 6)
        assert f["table_values"].shape == (len(f["table_names"]), 3)
    s = json.loads(summary.read_text())
    assert s["methods"] == ["none", "rule", "plan-speed-offset"] and s["plants"] == 1
    assert s["machine"]["command"].startswith("jaxtruck plan") and s["planner"]["iterations"] == 2
    # at the overtake's 85 km/h the default 0.05 s puts the tyres' relaxation (v / sigma,
    # sigma 0.3 m) at 3.9 outside RK4's real-axis bound 2.79: the runs shorten it to 0.025 s
    assert s["planner"]["step"] == 0.05 and s["planner"]["step_used"] == pytest.approx(0.025)
    assert set(s["checks"]) == {"no more exceedances than the rule",
                                "trailer inside its lane on every plant",
                                "completes no later than the rule"}


def test_plan_cli_rejects_bad_input_with_the_unit(capsys):
    from jaxtruck.cli import main

    assert main(["plan", "--offset-max", "-1"]) == 2
    assert "[m]" in capsys.readouterr().err
    assert main(["plan", "--iterations", "0"]) == 2
    assert "--iterations must be >= 1" in capsys.readouterr().err
    assert main(["plan", "--methods", "rule,magic"]) == 2
    assert "magic" in capsys.readouterr().err
    assert main(["plan", "--scenario", "ramp-steer"]) == 2
