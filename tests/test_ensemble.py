"""Ensemble rollouts and the paper's re-initialised horizon predictions (its section V-B)."""

import logging
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck.uncertainty import (
    PAPER_PARAMETERS,
    STATUS,
    Uniform,
    make_protocol,
    parameter_sets,
    predict,
    rollout,
)


P = jt.TruckParams.nominal()
EPS = (0.05, 0.10, 0.15)


@pytest.fixture(scope="module")
def ic(ic_protocol):
    return {e: predict(ic_protocol, Uniform.relative(P, PAPER_PARAMETERS, e), n=100, seed=0)
            for e in EPS}


@pytest.fixture(scope="module")
def ot_protocol():
    return make_protocol(jt.overtake(), P)


def _lateral(protocol, x):
    """Lateral deviation of the trailer CoG from the path, for states (..., n)."""
    path = protocol.scenario.path
    ix, iy = (protocol.state_names.index(s) for s in ("x_s", "y_s"))
    _, lat = jax.vmap(path.project)(jnp.asarray(x[..., ix]).ravel(),
                                    jnp.asarray(x[..., iy]).ravel())
    return np.asarray(lat).reshape(x.shape[:-1])


def test_windows_follow_the_papers_protocol(ic_protocol, ic):
    pr = ic_protocol
    # every second while a whole 5 s horizon fits in the 22.4 s run: starts 0, 1, ..., 17 s
    np.testing.assert_allclose(np.asarray(pr.t0), np.arange(18.0), atol=1e-12)
    pred = ic[0.05]
    assert pred.x.shape == (18, 100, 101, 24) and pred.nominal.shape == (18, 101, 24)
    assert pred.q.shape == (3, 18, 101, 24) and pred.values.shape == (100, 6)
    # every window starts from the nominal run's state, for every sampled model
    k = np.round(np.asarray(pr.t0) / pr.scenario.dt_save).astype(int)
    np.testing.assert_array_equal(pred.x[:, :, 0], np.broadcast_to(
        np.asarray(pr.run.x)[k][:, None], pred.x[:, :, 0].shape))
    # the same 100 models in every window
    assert np.unique(pred.values, axis=0).shape[0] == 100


def test_nominal_prediction_replays_the_closed_loop_run(ic_protocol, ic):
    """With the nominal parameters, the stored inputs reproduce the closed-loop run they were
    recorded from (an independent check of input storage and replay)."""
    pr = ic_protocol
    k = np.round(np.asarray(pr.ts) / pr.scenario.dt_save).astype(int)
    run = np.asarray(pr.run.x)[k]  # (W, T, n)
    pos = [pr.state_names.index(s) for s in ("x_t", "y_t", "x_s", "y_s")]
    assert np.abs(ic[0.05].nominal[..., pos] - run[..., pos]).max() < 1e-4  # [m]
    i = pr.state_names.index("roll_s")
    assert np.abs(ic[0.05].nominal[..., i] - run[..., i]).max() < 1e-6  # [rad]


def test_same_seed_gives_identical_arrays(ic_protocol, ic):
    again = predict(ic_protocol, Uniform.relative(P, PAPER_PARAMETERS, 0.05), n=100, seed=0)
    np.testing.assert_array_equal(again.x, ic[0.05].x)
    np.testing.assert_array_equal(again.q, ic[0.05].q)
    other = predict(ic_protocol, Uniform.relative(P, PAPER_PARAMETERS, 0.05), n=100, seed=1)
    assert not np.array_equal(other.values, ic[0.05].values)


def test_envelopes_contain_the_nominal_and_widen_with_eps(ic):
    spread = []
    for e in EPS:
        pred = ic[e]
        assert (pred.status == 0).all()
        tol = 1e-9 * np.maximum(1.0, np.abs(pred.nominal))
        assert (pred.lower <= pred.nominal + tol).all() and (pred.nominal <= pred.upper + tol).all()
        assert (pred.q[0] <= pred.q[1]).all() and (pred.q[1] <= pred.q[2]).all()
        spread.append([pred.spread(s)[:, 1:].mean() for s in ("x_s", "y_s", "roll_s")])
    spread = np.array(spread)
    assert (np.diff(spread, axis=0) > 0).all(), spread


def test_papers_findings_on_the_increasing_curve(ic_protocol, ic):
    """At eps = 15 %: the trailer's lateral position spreads by the order of half a metre at the
    end of the curve, and some models roll the trailer past 4 degrees."""
    pred = ic[0.15]
    lat = _lateral(ic_protocol, pred.x)  # (W, N, T)
    lat_nom = _lateral(ic_protocol, pred.nominal)
    dev = np.abs(lat - lat_nom[:, None]).max(axis=(1, 2))  # per window
    # the last window ends at the end of the curve (the run ends there); README: 1.1 m here
    assert 0.25 < dev[-1] < 2.5, dev
    roll = np.degrees(np.abs(pred.state("roll_s")).max(axis=(0, 2)))  # per model
    i = ic_protocol.state_names.index("roll_s")
    assert (roll > 4.0).any() and np.degrees(np.abs(pred.nominal[..., i]).max()) < 4.0


@pytest.mark.slow  # (over a minute on 2 cores; `pytest -m slow`)
def test_overtake_spreads_less_than_the_increasing_curve(ic_protocol, ic, ot_protocol):
    ot = predict(ot_protocol, Uniform.relative(P, PAPER_PARAMETERS, 0.15), n=100, seed=0)
    assert (ot.status == 0).all()
    dev = {}
    for name, pr, pred in (("IC", ic_protocol, ic[0.15]), ("OT", ot_protocol, ot)):
        lat = _lateral(pr, pred.x)
        dev[name] = np.abs(lat - _lateral(pr, pred.nominal)[:, None]).max()
    assert dev["OT"] < dev["IC"] / 2, dev


def _window_batch(protocol, w, values):
    """params, x0, ts of the models `values` (N, P) in window w."""
    n = values.shape[0]
    params = parameter_sets(protocol.params, PAPER_PARAMETERS, values)
    return params, np.repeat(np.asarray(protocol.x0)[w:w + 1], n, 0), np.repeat(
        np.asarray(protocol.ts)[w:w + 1], n, 0)


def _states(traj, params):
    return traj.x


def test_failed_members_are_flagged_and_leave_the_others_bit_identical(ic_protocol):
    pr = ic_protocol
    d = Uniform.relative(P, PAPER_PARAMETERS, 0.1)
    clean = np.asarray(d.sample_values(jax.random.key(5), 8))
    bad = clean.copy()
    bad[2, 0] = np.nan  # trailer mass NaN: out of range, not run
    bad[5, 5] = 1e-4  # relaxation length 0.1 mm: stiff, exhausts max_steps
    kw = dict(controller=pr.replay, summary=_states, solve=jt.SolveConfig(max_steps=400))
    runs = {}
    for name, values in (("clean", clean), ("bad", bad)):
        params, x0, ts = _window_batch(pr, 10, values)
        runs[name] = rollout(pr.model, pr.scenario, params, x0=x0, ts=ts, **kw)
    assert runs["clean"].success.all()
    assert runs["bad"].failures() == {2: STATUS[1], 5: STATUS[2]}
    ok = np.array([i not in (2, 5) for i in range(8)])
    np.testing.assert_array_equal(runs["bad"].trajectory[ok], runs["clean"].trajectory[ok])
    assert np.isnan(runs["bad"].trajectory[~ok]).all()
    # chunked (padded last chunk) gives the same members
    params, x0, ts = _window_batch(pr, 10, bad)
    chunked = rollout(pr.model, pr.scenario, params, x0=x0, ts=ts, chunk_size=3, **kw)
    np.testing.assert_array_equal(chunked.status, runs["bad"].status)
    np.testing.assert_allclose(chunked.trajectory[ok], runs["clean"].trajectory[ok],
                               rtol=1e-12, atol=1e-12)


def _short_batch(n):
    values = Uniform.relative(P, PAPER_PARAMETERS, 0.1).sample_values(jax.random.key(3), n)
    return jt.ramp_steer(duration=0.5, dt_save=0.05), parameter_sets(P, PAPER_PARAMETERS,
                                                                       values)


def test_rollout_save_times_one_row_for_all_or_one_per_sample():
    sc, params = _short_batch(3)
    model = jt.TractorSemitrailer()
    solve = jt.SolveConfig(solver=jt.RK4(), dt0=0.05, fixed_steps=5)
    row = 0.05 * np.arange(6)
    one = rollout(model, sc, params, ts=row, solve=solve)
    tiled = rollout(model, sc, params, ts=np.tile(row, (3, 1)), solve=solve)
    np.testing.assert_array_equal(tiled.trajectory.x, one.trajectory.x)
    # parameters on the host are packed there, on the devices there: the same runs
    host = rollout(model, sc, jax.device_get(params), ts=row, solve=solve)
    np.testing.assert_array_equal(host.trajectory.x, one.trajectory.x)
    # rows that differ: each sample from its own start on the step grid, as its own simulate
    rows = np.stack([0.05 * (i + np.arange(6)) for i in range(3)])
    own = rollout(model, sc, params, ts=rows, solve=solve, chunk_size=2)
    for i in range(3):
        p = jax.tree.map(lambda a, i=i: a[i], params)
        single = jt.simulate(model, sc, p, ts=rows[i], solve=solve, outputs=False)
        np.testing.assert_array_equal(own.trajectory.t[i], rows[i])
        np.testing.assert_allclose(own.trajectory.x[i], single.x, rtol=1e-12, atol=1e-12)
    assert not np.allclose(own.trajectory.x[1], own.trajectory.x[0])


def test_rollout_compiles_once_for_new_values_and_a_rebuilt_scenario(caplog):
    sc, params = _short_batch(4)
    model = jt.TractorSemitrailer()
    solve = jt.SolveConfig(solver=jt.RK4(), dt0=0.05, fixed_steps=10)
    first = rollout(model, sc, params, solve=solve, chunk_size=2)
    _, other = _short_batch(4)
    other = jax.tree.map(lambda a: a * 1.01, other)
    jax.config.update("jax_log_compiles", True)
    try:
        with caplog.at_level(logging.WARNING):
            again = rollout(model, jt.ramp_steer(duration=0.5, dt_save=0.05), other,
                            solve=solve, chunk_size=2)
    finally:
        jax.config.update("jax_log_compiles", False)
    compiles = [r.getMessage() for r in caplog.records if "Compiling" in r.getMessage()]
    assert not compiles, compiles
    assert again.success.all() and not np.allclose(again.trajectory.x, first.trajectory.x)


def test_rollout_rejects_an_unbatched_parameter_set(ic_protocol):
    with pytest.raises(ValueError, match="leading sample axis"):
        rollout(ic_protocol.model, ic_protocol.scenario, P)
    pr = ic_protocol
    params, x0, ts = _window_batch(pr, 10, np.full((4, 6), np.nan))
    with pytest.raises(ValueError, match="every sample's parameters are out of range"):
        rollout(pr.model, pr.scenario, params, x0=x0, ts=ts, controller=pr.replay)
    with pytest.raises(ValueError, match="chunk_size"):
        rollout(pr.model, pr.scenario, params, x0=x0, ts=ts, chunk_size=0)
    with pytest.raises(ValueError, match=r"ts \[s\] must be \(T,\) or \(N, T\) with N = 4"):
        sc, good = _short_batch(4)
        rollout(pr.model, sc, good, ts=np.tile(np.linspace(0.0, 0.5, 11), (2, 1)))


def test_predict_refuses_a_distribution_of_another_truck(ic_protocol):
    other = Uniform.relative(P.set("tractor.m", 9000.0), ("trailer.m",), 0.05)
    with pytest.raises(ValueError, match="other parameters"):
        predict(ic_protocol, other, n=2)


def test_protocol_rejects_bad_windows():
    with pytest.raises(ValueError, match="reinit"):
        make_protocol(jt.overtake(), P, reinit=0.015)
    with pytest.raises(ValueError, match="horizon"):
        make_protocol(jt.overtake(), P, horizon=30.0)


SCRIPT = textwrap.dedent("""
    import sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import jaxtruck as jt
    from jaxtruck.uncertainty import Uniform
    from jaxtruck.uncertainty import make_protocol, predict
    from jaxtruck.uncertainty import PAPER_PARAMETERS
    assert len(jax.devices()) == 2, jax.devices()
    p = jt.TruckParams.nominal()
    pr = make_protocol(jt.increasing_curve(), p)
    pr = pr.subset(slice(15, None))
    d = Uniform.relative(p, PAPER_PARAMETERS, 0.15)
    one = predict(pr, d, n=24, seed=3, devices=jax.devices()[:1])
    two = predict(pr, d, n=24, seed=3)  # all visible devices: sharded
    # an odd batch in padded chunks, copied from both devices' shards (one failed sample)
    from jaxtruck.uncertainty import parameter_sets, rollout
    vals = np.array(d.sample_values(jax.random.key(1), 5))
    vals[3, 0] = np.nan
    ps = parameter_sets(p, PAPER_PARAMETERS, vals)
    sc, m = jt.ramp_steer(duration=0.5, dt_save=0.05), jt.TractorSemitrailer()
    solve = jt.SolveConfig(solver=jt.RK4(), dt0=0.05, fixed_steps=10)
    runs = [rollout(m, sc, ps, solve=solve, devices=jax.devices()[:1])] + [
        rollout(m, sc, ps, solve=solve, chunk_size=c) for c in (2, 4)]
    np.savez(sys.argv[1], one=one.x, two=two.x, status=two.status,
             chunked=np.stack([r.trajectory.x for r in runs]),
             chunked_status=np.stack([r.status for r in runs]))
""")


@pytest.mark.slow  # (1-2 minutes; `pytest -m slow`)
def test_two_devices_give_the_same_predictions(tmp_path, ic_protocol):
    """The sample axis sharded over two (host) devices gives the results of one device, in a
    fresh process with XLA_FLAGS=--xla_force_host_platform_device_count=2."""
    out = tmp_path / "dev.npz"
    # the CPU-backend settings of this process (XLA's fusion choices move an adaptive solve
    # by round-off), split into two devices
    from jaxtruck._host import host_flags

    env = dict(os.environ, XLA_FLAGS=host_flags(2))
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(out)], env=env, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    with np.load(out) as f:
        one, two, status = f["one"], f["two"], f["status"]
        chunked, chunked_status = f["chunked"], f["chunked_status"]
    assert (status == 0).all() and one.shape == (3, 24, 101, 24)
    assert chunked_status.tolist() == [[0, 0, 0, 1, 0]] * 3
    assert np.isnan(chunked[:, 3]).all() and np.isfinite(np.delete(chunked, 3, 1)).all()
    for c in chunked[1:]:  # two devices, chunks of 2 and of 4, against one device, one chunk
        np.testing.assert_allclose(c, chunked[0], rtol=0, atol=1e-12 * np.abs(one).max())
    np.testing.assert_allclose(two, one, rtol=0, atol=1e-12 * np.abs(one).max())
    # and the same as this (single-device) process
    pr = ic_protocol.subset(slice(15, None))
    here = predict(pr, Uniform.relative(P, PAPER_PARAMETERS, 0.15), n=24, seed=3)
    np.testing.assert_allclose(here.x, one, rtol=0, atol=1e-12 * np.abs(one).max())


def test_importing_jaxtruck_leaves_the_host_device_count_open():
    """XLA reads --xla_force_host_platform_device_count when the backend starts: importing the
    package must not start it, so that a script (or the CLI) can still ask for host devices."""
    code = ("import os, jaxtruck, jaxtruck.cli\n"
            "os.environ['XLA_FLAGS'] = '--xla_force_host_platform_device_count=2'\n"
            "import jax; print(jax.device_count())")
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == "2", r.stderr[-2000:]


MULTIHOST = textwrap.dedent("""
    import sys
    import jax
    pid, port, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=f"localhost:{port}", num_processes=2,
                               process_id=pid)
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import jaxtruck as jt
    from jaxtruck.uncertainty import Uniform
    from jaxtruck.uncertainty import make_protocol, predict
    from jaxtruck.uncertainty import PAPER_PARAMETERS
    assert jax.process_count() == 2 and len(jax.devices()) == 2
    p = jt.TruckParams.nominal()
    pr = make_protocol(jt.increasing_curve(), p)
    pr = pr.subset(slice(15, None))
    x = predict(pr, Uniform.relative(p, PAPER_PARAMETERS, 0.15), n=24, seed=3).x
    np.save(out, x)
""")


@pytest.mark.slow
def test_two_processes_through_jax_distributed(tmp_path, ic_protocol):
    """The README's multi-host recipe, as two processes on this machine (one CPU device each,
    gloo collectives): both receive the whole result, equal to one process's."""
    import socket

    with socket.socket() as s:
        s.bind(("localhost", 0))
        port = str(s.getsockname()[1])
    # this process's CPU-backend settings (XLA's fusion choices move an adaptive solve by
    # round-off), one device a process
    env = dict(os.environ)
    procs = [subprocess.Popen([sys.executable, "-c", MULTIHOST, str(i), port,
                               str(tmp_path / f"x{i}.npy")], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for i in range(2)]
    logs = [p.communicate(timeout=600)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), logs
    x0, x1 = np.load(tmp_path / "x0.npy"), np.load(tmp_path / "x1.npy")
    np.testing.assert_array_equal(x0, x1)
    pr = ic_protocol.subset(slice(15, None))
    here = predict(pr, Uniform.relative(P, PAPER_PARAMETERS, 0.15), n=24, seed=3).x
    np.testing.assert_allclose(x0, here, rtol=0, atol=1e-12 * np.abs(here).max())
