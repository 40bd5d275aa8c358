"""The learning environment: a step with zero action follows `simulate`, the return's
gradients match central differences, batches equal single trucks, episodes end and reset
without breaking gradients, failures stay in their truck, and the Gymnasium face passes
Gymnasium's own checker."""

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
from jaxtruck.env import OBS_NAMES, AutoReset, EnvParams, TruckEnv
from jaxtruck.uncertainty import PAPER_PARAMETERS, Uniform


ENV = TruckEnv("increasing-curve")
P = ENV.default_params
KEY = jax.random.key(0)
DIST = Uniform.relative(P.truck, PAPER_PARAMETERS, 0.15)
RAND = TruckEnv("increasing-curve", randomise=DIST)


@eqx.filter_jit
def drive(env, state, actions, params):
    """Step `env` through `actions` `(H, 2)`: (final state, rewards, dones, states' x)."""
    def body(st, a):
        _, st, r, d, _ = env.step(KEY, st, a, params)
        return st, (r, d, st.x)

    st, (r, d, xs) = jax.lax.scan(body, state, actions)
    return st, r, d, xs


def ret(actions, state, params):
    return drive(ENV, state, actions, params)[1].sum()


@pytest.fixture(scope="module")
def start():
    return ENV.reset(KEY, P)


@pytest.fixture(scope="module")
def in_curve(start):
    """The state 12 s into the increasing curve with zero actions, and the run up to it."""
    st, _, _, xs = drive(ENV, start[1], jnp.zeros((120, 2)), P)
    return st, xs


def test_zero_action_follows_simulate_to_solver_tolerance(in_curve):
    _, xs = in_curve
    sc = ENV.scenario
    ref = jt.simulate(ENV.model, sc, P.truck, ts=0.1 * np.arange(121.0),
                      solve=jt.SolveConfig(solver=dfx.Dopri8(), rtol=1e-10, atol=1e-12))
    err = np.abs(np.asarray(xs) - np.asarray(ref.x)[1:])
    assert err[:, 2:6].max() < 1e-6, err[:, 2:6].max()  # positions [m]
    assert err.max() < 1e-5


def test_observation_names_units_and_values_at_the_start(start):
    obs, st = start
    o = dict(zip(OBS_NAMES, np.asarray(obs)))
    assert len(OBS_NAMES) == np.asarray(obs).shape[0]
    assert o["vx"] == pytest.approx(45 / 3.6) and o["target_speed"] == pytest.approx(45 / 3.6)
    for k in ("lateral_t", "heading_error", "articulation", "roll_s", "ltr_s", "delta"):
        assert abs(o[k]) < 1e-9, k
    # centred in the 3.5 m lane: (3.5 - width) / 2
    assert o["lane_margin_t"] == pytest.approx((3.5 - 2.5) / 2, abs=1e-6)
    # the clothoid starts at 50 m along the path (20 m lead, 30 m straight), its curvature
    # rising linearly to 1/35 over 200 m
    s0 = float(st.s)
    assert o["curvature_0m"] == 0.0
    for d in (30.0, 50.0):
        assert o[f"curvature_{d:g}m"] == pytest.approx((s0 + d - 50.0) / 200 / 35, rel=1e-3)


@pytest.mark.extended
def test_return_gradients_in_the_actions_and_the_truck_match_central_differences(in_curve):
    st, _ = in_curve

    def of(actions, h):
        # the episode's truck comes from the parameters, through reset
        params = EnvParams(truck=P.truck.with_values(["trailer.h"], jnp.reshape(h, (1,))))
        fresh = ENV.reset(KEY, params)[1]
        return ret(actions, eqx.tree_at(lambda s: s.truck, st, fresh.truck), P)

    acts, h = 0.3 * jnp.ones((10, 2)), jnp.asarray(1.95)
    ga, gh = jax.jit(jax.grad(of, argnums=(0, 1)))(acts, h)
    f = jax.jit(of)
    step = 1e-3  # (smaller steps meet the round-off of the path projection's search)
    for i, j in ((0, 0), (2, 0), (6, 1)):
        e = jnp.zeros_like(acts).at[i, j].set(step)
        fd = (f(acts + e, h) - f(acts - e, h)) / (2 * step)
        assert float(ga[i, j]) == pytest.approx(float(fd), rel=1e-5), (i, j)
    fd = (f(acts, h + step) - f(acts, h - step)) / (2 * step)
    assert float(gh) == pytest.approx(float(fd), rel=1e-4) and float(gh) != 0.0


@pytest.mark.extended
def test_a_batch_of_randomised_trucks_equals_each_truck_alone():
    keys = jax.random.split(KEY, 1024)
    obs, sts = jax.vmap(RAND.reset, in_axes=(0, None))(keys, P)
    lo, hi = DIST.bounds()
    vals = jax.vmap(lambda t: t.values(DIST.names))(sts.truck)
    assert np.all(np.asarray(vals) >= np.asarray(lo)) and np.all(np.asarray(vals) <= hi)
    assert np.std(np.asarray(vals), axis=0).min() > 0  # each episode its own truck
    acts = jnp.tile(jnp.array([0.2, -0.3]), (1024, 1))
    step = jax.jit(jax.vmap(RAND.step, in_axes=(0, 0, 0, None)))
    _, sts1, r, d, _ = step(keys, sts, acts, P)
    assert sts1.x.shape == (1024, sts.x.shape[1]) and np.all(np.isfinite(np.asarray(r)))
    for i in (0, 517, 1023):
        one = jax.tree.map(lambda a: a[i], sts)
        _, s1, r1, _, _ = RAND.step(keys[i], one, acts[i], P)
        np.testing.assert_allclose(np.asarray(sts1.x[i]), np.asarray(s1.x), rtol=1e-12,
                                   atol=1e-12)
        assert float(r[i]) == pytest.approx(float(r1), rel=1e-12)


@pytest.mark.extended
def test_vmap_over_parameter_sets_changes_the_reward_by_its_weights(in_curve):
    st, _ = in_curve
    sets = jax.tree.map(lambda *a: jnp.stack(a), P, P, P)
    sets = eqx.tree_at(lambda p: p.rewards.action, sets, jnp.array([0.0, 1.0, 2.0]))
    a = jnp.array([0.5, 0.5])
    r = jax.jit(jax.vmap(lambda p: ENV.step(KEY, st, a, p)[2]))(sets)
    # the action term is -w |a|^2 = -0.5 w
    np.testing.assert_allclose(np.diff(np.asarray(r)), [-0.5, -0.5], rtol=1e-9)


@pytest.fixture(scope="module")
def at_the_end(in_curve):
    """The run from 12 s to the route's end with zero actions, and a state whose next step
    completes the route."""
    st, r, d, _ = drive(ENV, in_curve[0], jnp.zeros((120, 2)), P)
    return st, r, d, eqx.tree_at(lambda s: s.done, st, jnp.asarray(False))


@pytest.mark.extended
def test_episode_completes_and_autoreset_starts_the_next(start, at_the_end):
    st, r, d, end = at_the_end
    k = int(np.argmax(np.asarray(d)))
    assert np.asarray(d)[k] and k < 119 and float(st.s) >= ENV.route_end
    assert np.all(np.asarray(r)[k + 1:] == 0.0)  # a done state stays as it is
    auto = AutoReset(ENV)
    obs, nxt, _, done, info = jax.jit(auto.step)(KEY, end, jnp.zeros(2), P)
    assert bool(done) and bool(info["complete"]) and int(nxt.steps) == 0
    np.testing.assert_allclose(np.asarray(obs), np.asarray(start[0]))
    assert np.asarray(info["final_obs"])[OBS_NAMES.index("progress")] >= 1.0


@pytest.mark.slow
def test_gradients_pass_an_autoreset(at_the_end):
    end, auto = at_the_end[3], AutoReset(ENV)

    def total(a):  # the first step ends the episode, the next two run in the next one
        def body(s, ai):
            _, s, rr, _, _ = auto.step(KEY, s, ai, P)
            return s, rr

        return jax.lax.scan(body, end, a)[1].sum()

    a = 0.2 * jnp.ones((3, 2))
    g = jax.jit(jax.grad(total))(a)
    f = jax.jit(total)
    assert np.all(np.isfinite(np.asarray(g)))
    for i in (0, 2):
        e = jnp.zeros_like(a).at[i, 0].set(1e-3)
        fd = (f(a + e) - f(a - e)) / 2e-3
        assert float(g[i, 0]) == pytest.approx(float(fd), rel=1e-5, abs=1e-9), i


@pytest.mark.extended
def test_a_failing_truck_is_marked_and_leaves_the_rest_of_the_batch_alone(in_curve):
    st, _ = in_curve
    sts = jax.tree.map(lambda a: jnp.stack([a, a, a]), st)
    bad = eqx.tree_at(lambda s: s.truck.trailer.m, sts, jnp.array([32e3, jnp.nan, 32e3]))
    acts = jnp.zeros((3, 2))
    _, s1, r, d, info = jax.jit(jax.vmap(ENV.step, in_axes=(None, 0, 0, None)))(
        KEY, bad, acts, P)
    assert list(np.asarray(info["failed"])) == [False, True, False] and bool(d[1])
    assert np.all(np.isfinite(np.asarray(s1.x[1])))  # the last good state is kept
    assert float(r[1]) < -50  # the failure's penalty
    _, one, _, _, _ = jax.jit(ENV.step)(KEY, st, acts[0], P)
    np.testing.assert_allclose(np.asarray(s1.x)[[0, 2]], np.asarray(one.x)[None].repeat(2, 0),
                               rtol=1e-12, atol=1e-15)
    # full steering: the truck leaves the road or rolls over, and the episode fails
    end, rr, dd, _ = drive(ENV, st, jnp.tile(jnp.array([1.0, 1.0]), (120, 1)), P)
    k = int(np.argmax(np.asarray(dd)))
    assert bool(np.asarray(dd)[k]) and float(end.s) < ENV.route_end and float(rr[k]) < -50


@pytest.mark.extended
def test_a_second_call_with_the_same_shapes_does_not_compile(start, caplog):
    step = jax.jit(ENV.step)
    step(KEY, start[1], jnp.zeros(2), P)
    jax.config.update("jax_log_compiles", True)
    try:
        with caplog.at_level(logging.WARNING):
            step(jax.random.key(5), start[1], jnp.array([0.1, -0.2]), P)
    finally:
        jax.config.update("jax_log_compiles", False)
    assert "Compiling" not in caplog.text


def test_bad_settings_are_one_line_errors_naming_the_setting():
    with pytest.raises(jt.InputError, match="closed-loop"):
        TruckEnv("ramp-steer")
    with pytest.raises(jt.ParameterError, match=r"dt = 0.105 \[s\]"):
        TruckEnv(dt=0.105)
    with pytest.raises(jt.ParameterError, match=r"dt_sim = -1 \[s\]"):
        TruckEnv(dt_sim=-1)
    with pytest.raises(jt.InputError, match="model or tyres"):
        TruckEnv(model=jt.TractorSemitrailer(), tyres="mf")
    with pytest.raises(jt.InputError, match="randomise"):
        TruckEnv(randomise="uniform")


@pytest.mark.extended
def test_gymnasium_checker_passes_and_the_ids_are_registered():
    gym = pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    env = gym.make("jaxtruck/IncreasingCurve-v0", render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    obs, _ = env.reset(seed=3)
    obs2, _ = env.reset(seed=3)
    np.testing.assert_array_equal(obs, obs2)
    assert env.observation_space.contains(obs)
    obs, rew, term, trunc, info = env.step(np.zeros(2))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.std() > 0  # a picture, not a blank
    assert "jaxtruck/Overtake-v0" in gym.registry
    vec = gym.make_vec("jaxtruck/IncreasingCurve-v0", num_envs=4,
                       vectorization_mode="vector_entry_point")
    o, _ = vec.reset(seed=0)
    o, r, te, tr, info = vec.step(np.zeros((4, 2)))
    assert o.shape == (4, len(OBS_NAMES)) and r.shape == (4,) and te.dtype == bool
    # the vectorised form agrees with the single one (nothing is randomised)
    env.reset(seed=0)
    s1, sr, *_ = env.step(np.zeros(2))
    np.testing.assert_allclose(o[0], s1, rtol=1e-10)
    assert r[0] == pytest.approx(sr, rel=1e-10)


@pytest.mark.extended
def test_animate_writes_a_gif_whole(in_curve, tmp_path):
    from jaxtruck.plotting import animate

    _, xs = in_curve
    out = animate(ENV.scenario, np.asarray(xs), P.truck, tmp_path / "run.gif", dt=0.1,
                  every=30)
    data = out.read_bytes()
    assert data[:6] in (b"GIF87a", b"GIF89a") and len(data) > 1000
    assert [p.name for p in tmp_path.iterdir()] == ["run.gif"]  # no temporary left
    with pytest.raises(jt.InputError, match=r"\.gif or \.mp4"):
        animate(ENV.scenario, np.asarray(xs), P.truck, tmp_path / "run.avi", dt=0.1)


_F32 = """
import jax, jax.numpy as jnp, numpy as np
from jaxtruck.env import TruckEnv
env = TruckEnv("overtake", tyres="mf")
p = env.default_params
obs, st = env.reset(jax.random.key(0), p)
def body(s, _):
    o, s, r, d, _ = env.step(jax.random.key(0), s, jnp.zeros(2), p)
    return s, r
st, r = jax.lax.scan(body, st, None, length=30)
assert st.x.dtype == np.float32 and np.all(np.isfinite(np.asarray(r))), st.x.dtype
print(float(st.s))
"""


@pytest.mark.extended
def test_float32_with_the_magic_formula_tyre_runs_and_moves():
    env = dict(os.environ, JAX_ENABLE_X64="0")
    out = subprocess.run([sys.executable, "-c", _F32], check=True, env=env, timeout=600,
                         capture_output=True, text=True)
    s = float(out.stdout.strip().splitlines()[-1])
    # 3 s at the entry speed of 65 km/h from the tractor's CoG, 20 + 1.9 m along the path
    assert s == pytest.approx(21.9 + 3 * 65 / 3.6, abs=1.0)


def test_learn_cli_rejects_bad_input_with_the_unit(capsys):
    from jaxtruck.cli import main

    assert main(["learn", "--trucks", "0"]) == 2
    assert "--trucks must be >= 1" in capsys.readouterr().err
    assert main(["learn", "--eps", "1.5"]) == 2
    assert "(a fraction)" in capsys.readouterr().err
    assert main(["learn", "--randomise", "trailer.mass"]) == 2
    assert "trailer.mass" in capsys.readouterr().err
    assert main(["learn", "--scenario", "ramp-steer"]) == 2


@pytest.mark.slow
def test_learn_cli_quick_writes_its_curve_figure_and_policy(tmp_path, capsys):
    import json

    from jaxtruck.cli import main
    from jaxtruck.env import MLPPolicy

    summary, pol = tmp_path / "learn.json", tmp_path / "policy.eqx"
    assert main(["learn", "--quick", "--iterations", "4", "--evaluate-every", "2",
                 "--summary", str(summary), "--plot", str(tmp_path / "fig"),
                 "--policy", str(pol)]) == 0
    assert "env steps   return" in capsys.readouterr().out
    s = json.loads(summary.read_text())
    assert s["curve"]["env_steps"] == [0, 160, 320] and s["sizes"]["trucks"] == 8
    assert s["machine"]["command"].startswith("jaxtruck learn")
    assert (tmp_path / "fig" / "learning-curve.png").stat().st_size > 1000
    env = TruckEnv("increasing-curve")
    back = eqx.tree_deserialise_leaves(pol, MLPPolicy(env, KEY))
    assert float(jnp.abs(back.mlp.layers[-1].weight).max()) > 0  # trained, not the zero start


@pytest.mark.slow
def test_ppo_baseline_quick_learns_on_the_environment(tmp_path):
    """`benchmarks/learn_compare.py --quick --methods ppo` (the `ppo` extra): rejax's PPO
    trains through the gymnax adapter for the whole budget and is evaluated at its start, its
    middle and its end on the fixed draw; its curve is in the JSON."""
    pytest.importorskip("rejax")
    import json
    from pathlib import Path

    out = tmp_path / "ppo.json"
    script = Path(__file__).parents[1] / "benchmarks" / "learn_compare.py"
    subprocess.run([sys.executable, str(script), "--quick", "--methods", "ppo", "--out",
                    str(out), "--plot", str(tmp_path / "fig")], check=True, timeout=900,
                   capture_output=True)
    r = json.loads(out.read_text())
    assert "apg" not in r and r["machine"]["dtype"] == "float32"
    c = r["ppo"]["curve"]
    assert c["env_steps"] == [0, 1600, 3200] and r["budget"] == 3200
    assert np.all(np.isfinite(c["return"]))
    for k in ("completed", "roll_exceeded", "ltr_exceeded", "lane_exceeded"):
        assert all(0.0 <= v <= 1.0 for v in c[k]), k
    assert (tmp_path / "fig" / "learning-apg-ppo.png").stat().st_size > 1000
    # the start's policy is random, not trained: the evaluations differ
    assert c["return"][0] != c["return"][-1]
