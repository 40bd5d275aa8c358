"""Speed adaptation: the speed-limit lag, the law, the compiled loop against plain simulation,
and the acceptance checks on true plants the supervisor does not know."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from helpers import assert_fits_layout
from jaxtruck.io import WARN
from jaxtruck.safety import LANE_DEPARTURE, Level, SpeedAdaptation, adapt, evaluate
from jaxtruck.sim import Resumed, SpeedLimited
from jaxtruck.uncertainty import PAPER_PARAMETERS, Uniform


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
# as the CLI passes them: the CLI test reuses the compile
SOLVE = jt.SolveConfig(rtol=1e-6, atol=1e-8)


@pytest.fixture(scope="module")
def ic_eval():
    return evaluate(MODEL, jt.increasing_curve(), DIST, plants=N_PLANTS, samples=N_MODELS,
                    seed=3, solve=SOLVE)


def test_warn_only_loop_reproduces_the_plain_closed_loop(ic_eval, ic_protocol):
    """With adaptation off, the stepped loop (a solve per decision interval, restarted from
    the state and controller state) is the scenario's closed loop: same roll to solver
    tolerance; and it warns before the plant goes over the LTR limit."""
    run = ic_eval.nominal_without
    assert np.all(run.command == run.v_free[:, None])
    tr = ic_protocol.run  # the nominal closed-loop run (conftest)
    n = tr.t.shape[0] - 1
    np.testing.assert_allclose(run.state("roll_s")[0, :n], tr.state("roll_s")[:n], atol=2e-6)
    ltr = np.abs(np.asarray(tr.outputs.LTR)).max(axis=1)
    t_over = float(tr.t[np.argmax(ltr > 0.8)])
    warned = run.t_decision[run.level[0] >= Level.WARNING]
    assert ltr.max() > 0.8 and warned.size and warned[0] < t_over - 2.0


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
    # a wheel lifts only near |LTR| = 1 (0.8 is the limit): never with adaptation
    assert not a.lifted.any() and rows["plants with a wheel lift-off [%]"][1] == 0.0
    assert np.all(b.peak[b.lifted, 2] * 0.8 > 0.9)
    assert rows["plants with a wheel lift-off [%]"][0] == pytest.approx(100 * b.lifted.mean())
    # the nominal plant with adaptation: slower, and never over a limit
    nom = ic_eval.nominal_with
    on_route = nom.s[0] <= jt.increasing_curve().route_end
    assert nom.command.min() < 12.0 and nom.ratio[0, on_route, :3].max() < 1.0


@pytest.mark.slow  # (1-2 minutes; `pytest -m slow`)
def test_no_false_alarm_on_a_gentle_curve(ic_eval):
    """IC at 60 % of its curvature: no WARNING for the nominal plant along the route (the
    full curve warns for the same plant and models: the test above)."""
    sc = jt.increasing_curve(radius=35.0 / 0.6)
    plants = jax.tree.map(lambda a: jnp.broadcast_to(a, (N_PLANTS + 2,) + jnp.shape(a)), P)
    models = DIST.sample(jax.random.split(jax.random.key(3))[1], N_MODELS)
    run = adapt(MODEL, sc, plants, models, nominal=P, solve=SOLVE)
    along = run.t_decision <= sc.duration
    assert np.all(run.level[:, along] < Level.WARNING)


def test_warn_cli_prints_the_table_and_writes_the_layout(ic_eval, tmp_path, capsys):
    """In process, with the sizes of the fixture (so the compiled loop is reused)."""
    from jaxtruck.cli import main

    out, figs = tmp_path / "warn.npz", tmp_path / "figs"
    assert main(["warn", "--plants", str(N_PLANTS), "--samples", str(N_MODELS), "--seed", "3",
                 "--out", str(out), "--plot", str(figs)]) == 0
    text = capsys.readouterr().out
    assert "plants exceeding the roll limit [%]" in text and "checks:" in text
    with np.load(out) as f:
        assert f["with_roll_s"].shape[0] == N_PLANTS
        assert f["level"].shape == (N_PLANTS, 28)
        np.testing.assert_allclose(f["with_peak_roll_s"], ic_eval.adapted.peak_roll_s)
        meta = json.loads(str(f["metadata"]))
    assert meta["checks"] == ic_eval.checks() and meta["roll_limit_deg"] == 4.0
    assert (figs / "fig7_ic_speed_adaptation.png").stat().st_size > 10_000
    assert (figs / "increasing-curve_adaptation_summary.png").stat().st_size > 10_000
    assert_fits_layout(WARN, out)


def test_warn_cli_rejects_bad_input_with_the_unit(capsys):
    from jaxtruck.cli import main

    assert main(["warn", "--roll-limit", "-1"]) == 2
    assert "[deg]" in capsys.readouterr().err
    assert main(["warn", "--ltr-limit", "1.5"]) == 2
    assert "[-]" in capsys.readouterr().err
    assert main(["warn", "--eps", "15"]) == 2
    assert main(["warn", "--indicators", "pitch"]) == 2
    assert "indicators" in capsys.readouterr().err


# ------------------------------------------------------------- the full-size evaluation
@pytest.mark.slow
def test_full_size_evaluation_50_plants():
    """The evaluation at full size: IC at eps = 15 %, 50 true plants, 100 models (about
    4 minutes on 2 cores), and the lane-departure function on OT."""
    ev = evaluate(MODEL, jt.increasing_curve(), DIST, plants=50, samples=100, seed=0)
    checks = ev.checks()
    assert all(checks.values()), checks
    assert ev.baseline.roll_exceeded.any()
    ot = evaluate(MODEL, jt.overtake(), DIST, plants=50, samples=100, seed=0,
                  adaptation=SpeedAdaptation(indicators=LANE_DEPARTURE))
    assert ot.checks(max_delay=0.2)["completes within the delay"]
    assert ot.adapted.lane_events.sum() < ot.baseline.lane_events.sum()


SHARDED = """
import sys, jax
jax.config.update("jax_enable_x64", True)
import numpy as np
import jaxtruck as jt
from jaxtruck.safety import adapt
from jaxtruck.uncertainty import Uniform
from jaxtruck.uncertainty import PAPER_PARAMETERS
assert jax.device_count() == 2
p = jt.TruckParams.nominal()
dist = Uniform.relative(p, PAPER_PARAMETERS, 0.15)
plants = dist.sample(jax.random.key(1), 3)  # odd: the last device's lane is padding
models = dist.sample(jax.random.key(2), 6)
run = adapt(jt.TractorSemitrailer(), jt.increasing_curve(), plants, models, nominal=p)
np.savez(sys.argv[1], command=run.command, roll_s=run.state("roll_s"), level=run.level)
"""


@pytest.mark.slow
def test_two_devices_give_the_same_adapted_runs(tmp_path):
    """The plants split over two host devices (shard_map) give the runs of one device."""
    import os
    import subprocess
    import sys

    out = tmp_path / "two.npz"
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    r = subprocess.run([sys.executable, "-c", SHARDED, str(out)], env=env, capture_output=True,
                       text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    plants = DIST.sample(jax.random.key(1), 3)
    models = DIST.sample(jax.random.key(2), 6)
    run = adapt(MODEL, jt.increasing_curve(), plants, models, nominal=P)
    with np.load(out) as f:
        np.testing.assert_array_equal(f["level"], run.level)
        np.testing.assert_allclose(f["command"], run.command, rtol=1e-10)
        np.testing.assert_allclose(f["roll_s"], run.state("roll_s"), atol=1e-10)
