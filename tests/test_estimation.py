"""The prediction-error method: transforms, fit %, the multiple-shooting layout and its block
Jacobian, and (slow-marked: each fit compiles for 1-2 minutes) recovery of parameters from
synthetic recordings, the standard errors against 20 noise seeds, held-out fit %."""

import diffrax as dfx
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from helpers import assert_fits_layout
from jaxtruck.estimation import Experiment, Transform, fit, fit_percent, signal_scales
from jaxtruck.io import FIT_REPORT, RECORDING, Recording
from jaxtruck.sim import trajectory_columns


P = jt.TruckParams.nominal()
MODEL = jt.TractorSemitrailer()
FORWARD = jt.SolveConfig(adjoint=dfx.ForwardMode())
MEASURED = ("vx", "yaw_rate_t", "yaw_rate_s", "roll_t", "roll_s", "ay_t", "ay_s",
            "articulation")


def test_transform_round_trip_and_scaling():
    names = ("axles.trailer.C_alpha", "tractor.x_G", "axles.front.c")
    tf = Transform.around(P, names)
    assert tf.log == (True, False, False)  # positive -> log; finite / nonneg -> affine
    theta = jnp.array([np.log(1.3), 0.2, -0.1])
    v = tf.to_values(theta)
    np.testing.assert_allclose(v, np.asarray(P.values(names)) * np.array([1.3, 1.2, 0.9]),
                               rtol=1e-12)
    np.testing.assert_allclose(tf.to_theta(v), theta, atol=1e-12)
    np.testing.assert_allclose(tf.to_values(jnp.zeros(3)), P.values(names), rtol=1e-15)
    with pytest.raises(jt.ParameterError, match="twice"):
        Transform.around(P, ("trailer.m", "trailer.m"))
    with pytest.raises(jt.ParameterError):
        Transform.around(P, ("trailer.mass",))


def test_fit_percent_is_matlabs_compare():
    t = np.linspace(0.0, 1.0, 101)
    y = np.stack([np.sin(6 * t), t], axis=1)
    assert np.allclose(fit_percent(y, y, np.ones_like(y, bool)), 100.0)
    mean = np.broadcast_to(y.mean(axis=0), y.shape)
    assert np.allclose(fit_percent(y, mean, np.ones_like(y, bool)), 0.0)
    # 10 % of the deviation from the mean everywhere: 90 %
    assert np.allclose(fit_percent(y, y + 0.1 * (mean - y), np.ones_like(y, bool)), 90.0)
    mask = np.ones_like(y, bool)
    mask[:50, 0] = False
    bad = y.copy()
    bad[:50, 0] = 1e6  # masked samples do not count
    assert np.isclose(fit_percent(y, bad, mask)[0], 100.0)


def _recording(sc, name, params=P, dt=0.02):
    tr = jt.simulate(MODEL, sc, params, ts=np.arange(0.0, sc.duration + 1e-9, dt))
    c = trajectory_columns(tr, params)
    return Recording(t=c["t"], columns={k: c[k] for k in ("delta_f", "kappa_left",
                                                            "kappa_right", *MEASURED)},
                     name=name)


def test_experiment_from_recording_masks_nan_and_scales():
    t = np.linspace(0.0, 1.0, 11)
    rec = Recording(t=t, columns={"delta_f": 0 * t, "v_target": 10 + 0 * t,
                                  "vx": np.where(t > 0.5, np.nan, 10 + t)})
    e = Experiment.from_recording(rec)
    assert e.speed_controlled and float(e.v0) == 10.0
    assert int(np.asarray(e.mask).sum()) == 6 and np.all(np.isfinite(np.asarray(e.y)))
    np.testing.assert_allclose(signal_scales([e])["vx"], np.std(10 + t[:6]))
    no_speed = Recording(t=t, columns={"delta_f": 0 * t, "kappa_left": 0 * t,
                                       "kappa_right": 0 * t, "roll_s": 0 * t})
    with pytest.raises(ValueError, match="initial speed"):
        Experiment.from_recording(no_speed)


V = 60 / 3.6
SINE = jt.Scenario(name="sine", duration=6.0, speed=V, dt_save=0.02,
                   controller=jt.SteerWithSpeedControl(jt.Sine(0.03, 0.5, 0.5), jt.Constant(V)))
RAMP = jt.ramp_steer(speed_kmh=60, delta_final_deg=4.0, duration=5.0, dt_save=0.02)
FREE = ("axles.front.C_alpha", "axles.drive.C_alpha", "axles.trailer.C_alpha", "trailer.h",
        "trailer.Ixx", "trailer.Izz", "tractor.Izz", "axles.trailer.k_arb", "axles.trailer.c")


@pytest.mark.slow
def test_noise_free_recovery_of_nine_parameters_started_30_percent_off():
    """The recovery check: 8 or more free parameters started 30 % off, recovered to 0.5 %
    (Levenberg-Marquardt, output error, two runs; about 2 minutes). Multiple shooting from
    this far off on these short runs stops short: its nodes absorb what the slow roll
    dynamics would tell; it is checked on the shipped data set below."""
    exps = [Experiment.from_recording(_recording(sc, sc.name)) for sc in (SINE, RAMP)]
    factors = jnp.array([1.3, 0.7, 1.3, 0.7, 1.3, 0.7, 1.3, 0.7, 1.3])
    start = P.with_values(FREE, P.values(FREE) * factors)
    r = fit(MODEL, start, exps, FREE, method="lm", steps=80)
    assert r.success
    err = r.values / np.asarray(P.values(FREE)) - 1
    assert np.abs(err).max() < 0.005, dict(zip(FREE, err))
    assert all(f > 99.0 for run in r.fit.values() for f in run.values()), r.fit
    assert np.all(np.isfinite(r.std)) and r.loss_history[-1] < 1e-6 * r.loss_history[0]


@pytest.mark.slow
def test_a_parameter_the_data_cannot_see_is_flagged():
    """Trailer pitch inertia with no pitch excitation (a sine steer at constant speed, noise
    at the documented levels): flagged, while the trailer cornering stiffness is estimated
    within 3 standard errors."""
    import jax

    from jaxtruck.estimation import synthetic_recording

    exps = [Experiment.from_recording(synthetic_recording(MODEL, P, "sine-steer",
                                                          key=jax.random.key(1)))]
    free = ("axles.trailer.C_alpha", "trailer.Iyy")
    start = P.with_values(free, P.values(free) * jnp.array([1.1, 1.3]))
    r = fit(MODEL, start, exps, free, method="lm", steps=40)
    assert not r.unidentifiable[0] and r.unidentifiable[1]
    assert abs(r.values[0] - float(P.get(free[0]))) < 3 * r.std[0]


def test_synthetic_recording_has_the_documented_noise():
    import jax

    from jaxtruck.estimation import NOISE, synthetic_recording

    key = jax.random.key(7)
    noisy = synthetic_recording(MODEL, P, "sine-steer", key=key)
    clean = synthetic_recording(MODEL, P, "sine-steer", key=key, noise={})
    for name in ("delta_f", "kappa_left", "kappa_right"):
        np.testing.assert_array_equal(noisy.columns[name], clean.columns[name])
    for name in noisy.measured:
        e = noisy.columns[name] - clean.columns[name]
        assert abs(np.std(e) / NOISE[name] - 1) < 0.2, name  # 301 samples
        assert abs(np.mean(e)) < 4 * NOISE[name] / np.sqrt(e.size), name  # white, zero mean
    assert noisy.meta["noise"]["roll_s"] == pytest.approx(np.radians(0.05))


def test_the_shipped_data_set():
    """data/synthetic: the seven manoeuvres of data/make_synthetic.sh, under 1 MB, with the
    truth beside it."""
    from pathlib import Path

    from jaxtruck.estimation import MANOEUVRES
    from jaxtruck.io import load_dataset, load_params

    root = Path(__file__).parent.parent / "data" / "synthetic"
    runs = load_dataset(root)
    assert sorted(r.name for r in runs) == sorted(MANOEUVRES)
    assert sum(f.stat().st_size for f in root.iterdir()) < 1_000_000
    assert all(r.meta["seed"] == 0 and r.meta["dt"] == 0.02 for r in runs)
    truth = load_params(root / "true_params.toml")
    assert float(truth.get("trailer.h")) == pytest.approx(1.05 * float(P.get("trailer.h")))
    script = (root.parent / "make_synthetic.sh").read_text()
    assert "--seed 0" in script and "trailer.h=2.0475" in script
    exps = [Experiment.from_recording(r) for r in runs]
    assert all(float(e.v0) > 10 for e in exps)


def test_make_data_cli_writes_loadable_recordings_or_nothing(tmp_path):
    from jaxtruck.cli import main
    from jaxtruck.io import load_dataset, load_params

    out = tmp_path / "d"
    assert main(["make-data", "--out", str(out), "--manoeuvres", "nope"]) == 2
    assert not out.exists()
    assert main(["make-data", "--out", str(out), "--manoeuvres", "sine-steer", "--format",
                 "csv", "--seed", "7"]) == 0
    (run,) = load_dataset(out)
    assert run.name == "sine-steer" and len(run.t) == 301
    assert float(load_params(out / "true_params.toml").trailer.m) == float(P.trailer.m)
    assert not RECORDING.validate({"t": run.t, **run.columns}, {"signal": MEASURED})
    # the CSV keeps the metadata: the initial speed (vx is not measured) and the noise
    from jaxtruck.estimation import NOISE

    assert run.meta["v0"] == pytest.approx(60 / 3.6) and run.meta["seed"] == 7
    assert run.meta["noise"] == {n: NOISE[n] for n in run.measured}
    assert float(Experiment.from_recording(run).v0) == run.meta["v0"]


@pytest.mark.extended
def test_fit_cli_writes_the_fitted_set_and_the_report_layout(tmp_path, capsys):
    """One LM step on the shipped sine steer: a TOML that reads back and a report that fits
    the fit-report layout."""
    from pathlib import Path

    from jaxtruck.cli import main

    data = Path(__file__).parent.parent / "data" / "synthetic" / "sine-steer.npz"
    out, report = tmp_path / "fitted.toml", tmp_path / "fit.json"
    assert main(["fit", "--data", str(data), "--free", "trailer.h", "--steps", "1", "--out",
                 str(out), "--report", str(report)]) == 0
    assert "trailer.h" in capsys.readouterr().out
    assert float(jt.load_params(out).trailer.h) > 0
    assert_fits_layout(FIT_REPORT, report)


def test_fit_cli_rejects_bad_input_and_writes_nothing(tmp_path, capsys):
    from pathlib import Path

    from jaxtruck.cli import main

    data = str(Path(__file__).parent.parent / "data" / "synthetic")
    out = tmp_path / "fitted.toml"
    args = ["fit", "--data", data, "--out", str(out)]
    assert main([*args, "--free", "trailer.mass"]) == 2
    assert "trailer.mass" in capsys.readouterr().err
    assert main([*args, "--free", "tyres", "--holdout", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
    assert main([*args, "--free", "tyres", "--loss", "multiple-shooting", "--segment", "0"]) == 2
    assert "--segment" in capsys.readouterr().err
    assert main(["fit", "--data", str(tmp_path / "missing"), "--free", "tyres"]) == 2
    assert "no such file" in capsys.readouterr().err
    assert not out.exists()
    from jaxtruck.estimation import expand_free

    free = expand_free(P, "tyres,trailer.h,axles.front.C_alpha")
    assert free[:2] == ("axles.front.C_alpha", "axles.front.sigma") and len(free) == 7


@pytest.mark.slow
@pytest.mark.parametrize("method, steps", [("lbfgs", 60), ("adam", 150)])
def test_optax_optimisers_recover_three_parameters(method, steps):
    """L-BFGS and Adam (Optax, reverse-mode gradients) on a noise-free sine steer: three
    parameters 10-20 % off come back within 0.05 % (measured: 33 L-BFGS steps, 150 Adam
    steps at learning rate 0.02)."""
    import jax

    from jaxtruck.estimation import synthetic_recording

    rec = synthetic_recording(MODEL, P, "sine-steer", key=jax.random.key(1), noise={})
    free = ("axles.front.C_alpha", "axles.trailer.C_alpha", "trailer.h")
    start = P.with_values(free, P.values(free) * jnp.array([1.2, 0.8, 1.1]))
    r = fit(MODEL, start, [Experiment.from_recording(rec)], free, method=method, steps=steps,
            learning_rate=0.02)
    err = r.values / np.asarray(P.values(free)) - 1
    assert r.success and np.abs(err).max() < 5e-4, err
    assert r.loss_history[-1] < 1e-5 * r.loss_history[0]
    assert len(r.loss_history) == r.steps + 1  # the start, then after every step


# ------------------------------------------------------------------ multiple shooting
def _short_run():
    sc = jt.Scenario(name="short", duration=2.0, speed=V,
                     controller=jt.SteerWithSpeedControl(jt.Sine(0.03, 0.5, 0.2), jt.Constant(V)))
    return Experiment.from_recording(_recording(sc, "short", dt=0.05))


@pytest.mark.slow  # (1-2 minutes; `pytest -m slow`)
def test_multiple_shooting_layout_and_block_jacobian():
    """Cut in two 1 s segments with nodes on the start parameters' own simulation, the segments'
    output residuals are the output-error residuals sample for sample and the defects vanish;
    the block Jacobian (k + n_y tangents per segment) equals forward mode over every unknown
    (a second method)."""

    import equinox as eqx
    import jax

    from jaxtruck.estimation import Problem, Segments
    from jaxtruck.estimation._fit import _state_history

    e = _short_run()
    free = ("axles.front.C_alpha",)
    start = P.with_values(free, P.values(free) * 1.2)
    solve = jt.SolveConfig(rtol=1e-10, atol=1e-12)
    hist = np.asarray(_state_history(MODEL, start, (e,), solve)[0])
    scale = np.maximum(hist.std(axis=0), 1e-3)
    ms = Segments.cut(e, 1.0, hist, scale)
    oe = Segments.cut(e, None)
    assert ms.n == 2 and oe.n == 1 and ms.ts.shape == (2, 21)
    assert int(np.asarray(ms.mask).sum()) == int(np.asarray(e.mask).sum())  # each sample once
    s = jnp.asarray([signal_scales([e])[n] for n in e.measured])
    tf = Transform.around(start, free)
    pb_ms = Problem(MODEL, start, tf, (ms,), (s,))
    pb_oe = Problem(MODEL, start, tf, (oe,), (s,))
    w = jnp.zeros(pb_ms.n_unknowns)
    r_ms = np.asarray(eqx.filter_jit(lambda w: pb_ms.residuals(w, solve))(w))
    r_oe = np.asarray(eqx.filter_jit(lambda w: pb_oe.residuals(w[:1], solve))(w))
    n_out = ms.mask.size
    idx = np.minimum(np.arange(2)[:, None] * 20 + np.arange(21), 40)
    laid = r_oe.reshape(e.y.shape)[idx] * np.asarray(ms.mask)
    np.testing.assert_allclose(r_ms[:n_out].reshape(laid.shape), laid, atol=1e-6)
    assert np.abs(r_ms[n_out:]).max() < 1e-5  # defects: solver tolerance times the weight
    # the block Jacobian against plain forward mode over all 1 + 24 unknowns
    w = 0.01 * jnp.arange(pb_ms.n_unknowns) / pb_ms.n_unknowns
    r, J = eqx.filter_jit(lambda w: pb_ms.residuals_and_jacobian(w))(w)
    J2 = eqx.filter_jit(jax.jacfwd(lambda w: pb_ms.residuals(w, FORWARD)))(w)
    assert J.shape == (n_out + 24, 1 + 24)
    np.testing.assert_allclose(np.asarray(J), np.asarray(J2), atol=1e-9 * float(np.abs(J2).max()))


@pytest.mark.slow  # (over a minute on 2 cores; `pytest -m slow`)
def test_block_jacobian_has_the_columns_of_a_small_learned_residual():
    """With a `SaturationResidual` (3 weights, knots at utilisations the run reaches) the
    unknowns are theta, the weights, then the nodes; the block Jacobian has a column for
    each, in that order, equal to plain forward mode over every unknown; a ridge
    (`weight_decay` 0.04) appends the rows 0.2 w of the weights, with their Jacobian."""

    import equinox as eqx
    import jax

    from jaxtruck.estimation import Problem, Segments
    from jaxtruck.estimation._fit import _state_history
    from jaxtruck.model import SaturationResidual

    e = _short_run()
    free = ("axles.front.C_alpha",)
    model = jt.TractorSemitrailer(tyre=SaturationResidual.init(knots=(0.02, 0.05, 0.1)))
    solve = jt.SolveConfig(rtol=1e-10, atol=1e-12)
    hist = np.asarray(_state_history(model, P, (e,), solve)[0])
    ms = Segments.cut(e, 1.0, hist, np.maximum(hist.std(axis=0), 1e-3))
    s = jnp.asarray([signal_scales([e])[n] for n in e.measured])
    pb = Problem(model, P, Transform.around(P, free), (ms,), (s,), n_learn=3,
                 learn_attr="tyre", weight_decay=0.04)
    assert pb.n_unknowns == 1 + 3 + 24 and pb.jac_learned
    w = (0.01 * jnp.arange(pb.n_unknowns) / pb.n_unknowns).at[1:4].set(
        jnp.array([0.3, 0.2, 0.1]))
    r, J = eqx.filter_jit(lambda w: pb.residuals_and_jacobian(w))(w)
    J2 = eqx.filter_jit(jax.jacfwd(lambda w: pb.residuals(w, FORWARD)))(w)
    assert J.shape == J2.shape == (r.shape[0], 28)
    np.testing.assert_allclose(np.asarray(r[-3:]), 0.2 * np.asarray(w[1:4]), rtol=1e-12)
    assert list(pb.row_signals()[-3:]) == [-1, -1, -1]
    assert np.all(np.abs(np.asarray(J2[:, 1:4])).max(axis=0) > 1e-3)  # the weights act
    np.testing.assert_allclose(np.asarray(J), np.asarray(J2), atol=1e-9 * float(np.abs(J2).max()))


def test_fit_rejects_bad_settings():
    import jax

    from jaxtruck.model import ResidualForces

    e = _short_run()
    with pytest.raises(ValueError, match="loss"):
        fit(MODEL, P, [e], ("trailer.Izz",), loss="k-step")
    with pytest.raises(ValueError, match="method"):
        fit(MODEL, P, [e], ("trailer.Izz",), method="newton")
    with pytest.raises(ValueError, match="learned residual"):
        fit(MODEL, P, [e], (), method="adam", learn=True)
    hybrid = jt.TractorSemitrailer(learned=ResidualForces.mlp(jax.random.key(0)))
    with pytest.raises(ValueError, match="lbfgs"):
        fit(hybrid, P, [e], (), method="lm", learn=True)
    with pytest.raises(ValueError, match="weight_decay"):
        fit(hybrid, P, [e], (), method="lbfgs", learn=True, weight_decay=-1.0)
    with pytest.raises(ValueError, match="segment"):
        fit(MODEL, P, [e], ("trailer.Izz",), loss="multiple-shooting", segment=0.0)
    with pytest.raises(ValueError, match="experiments"):
        fit(MODEL, P, [], ("trailer.Izz",))


def test_fit_result_feeds_the_ensembles_multivariate_normal():
    """`FitResult.distribution()`: N(estimate, covariance) over the identifiable parameters,
    whose samples have that mean and covariance."""
    import jax

    from jaxtruck.estimation import FitResult

    names = ("axles.front.C_alpha", "trailer.Izz", "trailer.Iyy")
    vals = np.asarray(P.values(names)) * np.array([1.01, 0.99, 3.0])
    cov = np.diag([2e3, 1e3, 0.0]) ** 2
    cov[0, 1] = cov[1, 0] = 0.5 * 2e3 * 1e3
    std = np.sqrt(np.diag(cov))
    res = FitResult(names=names, values=vals, start=np.asarray(P.values(names)),
                    params=P.with_values(names, vals), std=np.where(std > 0, std, np.inf),
                    covariance=cov, correlation=np.eye(3), unidentifiable=np.array([0, 0, 1], bool),
                    fit={}, loss_history=[], steps=0, seconds=0.0, method="lm", success=True)
    d = res.distribution()
    assert d.names == names[:2]
    x = np.asarray(d.sample_values(jax.random.key(0), 20000))
    np.testing.assert_allclose(x.mean(axis=0), vals[:2], rtol=2e-4)
    np.testing.assert_allclose(np.cov(x.T), cov[:2, :2], rtol=0.05)
    with pytest.raises(jt.ParameterError, match="trailer.Iyy"):
        res.distribution(include_unidentifiable=True)


# ------------------------------------------------------------------ the full studies (slow)
HELD_OUT = ("slalom", "acceleration")
TRUE_FREE = ("axles.front.C_alpha", "axles.drive.C_alpha", "axles.trailer.C_alpha", "trailer.h",
             "trailer.Ixx", "trailer.Izz", "tractor.Izz", "axles.trailer.k_arb")


@pytest.mark.slow
@pytest.mark.parametrize("loss", ["output-error", "multiple-shooting"])
def test_shipped_data_estimates_within_three_standard_errors_and_held_out_fit(loss):
    """The shipped data set (noise at the documented levels): the eight parameters its truth
    changes, fitted from the nominal values on five runs, each within 3 standard errors of
    the truth; the held-out slalom and acceleration runs fit >= 95 % on every measured output
    (measured: 96.1-99.5 %, the noise-limited caps 96.2-99.5 %; about 5 minutes)."""
    from pathlib import Path

    from jaxtruck.estimation import fits
    from jaxtruck.io import load_dataset, load_params

    root = Path(__file__).parent.parent / "data" / "synthetic"
    runs = load_dataset(root)
    truth = np.asarray(load_params(root / "true_params.toml").values(TRUE_FREE))
    train = [Experiment.from_recording(r) for r in runs if r.name not in HELD_OUT]
    test = [Experiment.from_recording(r) for r in runs if r.name in HELD_OUT]
    r = fit(MODEL, P, train, TRUE_FREE, loss=loss)
    assert r.success
    z = (r.values - truth) / r.std
    assert np.all(np.abs(z) < 3), dict(zip(TRUE_FREE, z))
    held = fits(MODEL, r.params, test)
    assert sorted(held) == sorted(HELD_OUT)
    assert all(f >= 95.0 for run in held.values() for f in run.values()), held


@pytest.mark.slow
def test_standard_errors_agree_with_the_spread_over_20_noise_seeds():
    """Twenty noise seeds of the same three runs (20 Hz, the documented noise levels), five
    parameters fitted each time from 10 % off: the mean standard error of each parameter
    within a factor 2 of the standard deviation of its 20 estimates, and the estimates
    within 3 standard errors of the truth (all but at most 2 of the 100; about 8 minutes,
    one compilation for all)."""
    import jax

    from jaxtruck.estimation import synthetic_recording

    free = TRUE_FREE[:3] + ("trailer.Izz", "tractor.Izz")
    truth = np.asarray(P.values(free))
    start = P.with_values(free, P.values(free) * jnp.array([1.1, 0.9, 1.1, 0.9, 1.1]))
    est, se = [], []
    for seed in range(20):
        key = jax.random.key(1000 + seed)
        exps = [Experiment.from_recording(synthetic_recording(MODEL, P, name, key=k, dt=0.05))
                for name, k in zip(("ramp-steer", "sine-steer", "lane-change"),
                                   jax.random.split(key, 3))]
        r = fit(MODEL, start, exps, free)
        assert r.success
        est.append(r.values)
        se.append(r.std)
    est, se = np.array(est), np.array(se)
    ratio = se.mean(axis=0) / est.std(axis=0, ddof=1)
    assert np.all((ratio > 0.5) & (ratio < 2.0)), dict(zip(free, ratio))
    z = (est - truth) / se
    assert np.count_nonzero(np.abs(z) >= 3) <= 2, z


# ------------------------------------------------------------------ sensors, noise, fit caps
SENSORS = {"ay_t": {"x": 3.0, "y": 0.5, "z": 1.0}, "ay_s": {"x": -4.0, "y": 0.0, "z": 0.8}}


@pytest.fixture(scope="module")
def sine_sensed():
    """The sine steer's trajectory and its recording with noise and without (same key), the
    lateral accelerations measured off the CoGs at `SENSORS` (the simulation is the one of
    `test_synthetic_recording_has_the_documented_noise`: compiled once for the file)."""
    import jax

    from jaxtruck.estimation import manoeuvre, synthetic_recording

    sc = manoeuvre("sine-steer")
    tr = jt.simulate(MODEL, sc, P, ts=np.arange(0.0, sc.duration + 1e-9, 0.02))
    key = jax.random.key(11)
    noisy = synthetic_recording(MODEL, P, "sine-steer", key=key, sensors=SENSORS)
    clean = synthetic_recording(MODEL, P, "sine-steer", key=key, sensors=SENSORS, noise={})
    return tr, noisy, clean


def test_lateral_acceleration_at_a_sensor_is_the_second_derivative_of_its_position(
        sine_sensed):
    """Rigid-body kinematics checked against geometry alone: the sensor's inertial position
    (hitch + R_z R_y R_x of its body vector) differentiated twice by central differences,
    projected on the unit's lateral axis, equals the predicted acceleration at the sensor to
    2 % of how far the sensor's value is from the CoG's (0.7-1 m/s^2 on this sine steer;
    measured: 1.1 % at the tractor, where the differences' truncation error is largest);
    the CoG's own value agrees alike, and the offset of a sensor at the CoG is exactly 0."""
    import jax
    import jax.numpy as jnp

    # the jitted `estimation.sensor_offsets` of synthetic_recording (compiled once)
    from jaxtruck.estimation._experiment import _jitted_offsets
    from jaxtruck.model import SL_ANGLES, lateral_acceleration_at
    from jaxtruck.model._kinematics import sprung_rotation_world

    tr, _, clean = sine_sensed
    x, h = np.asarray(tr.x), 0.02
    hitch = np.stack([np.asarray(tr.outputs.hitch_x), np.asarray(tr.outputs.hitch_y),
                      np.zeros(len(x))], axis=1)
    r = {n: jnp.asarray([SENSORS[n][c] for c in "xyz"]) for n in SENSORS}
    offsets = _jitted_offsets(MODEL, P, tr.x, tr.u, r)
    for unit, (name, body) in enumerate((("ay_t", P.tractor), ("ay_s", P.trailer))):
        roll, pitch, yaw = (x[:, SL_ANGLES][:, 3 * unit + i] for i in range(3))
        R = np.asarray(sprung_rotation_world(roll, pitch, yaw))
        cog = np.array([float(body.x_G), 0.0, float(body.h - P.h_H)])  # from the hitch
        ay_cog = np.asarray(tr.outputs.ay)[:, unit]
        for rb, ay in ((cog, ay_cog), (cog + np.asarray(r[name]), ay_cog + offsets[name])):
            pos = hitch + np.einsum("tij,j->ti", R, rb)
            acc = (pos[2:] - 2 * pos[1:-1] + pos[:-2]) / h**2
            lateral = -np.sin(yaw[1:-1]) * acc[:, 0] + np.cos(yaw[1:-1]) * acc[:, 1]
            away = np.abs(np.asarray(offsets[name])).max()
            assert away > 0.5, name
            assert np.abs(lateral - np.asarray(ay)[1:-1]).max() < 0.02 * away, name
        np.testing.assert_allclose(clean.columns[name], ay_cog + offsets[name], atol=1e-12)
    k = 120
    at = jax.jit(lambda x, u, r: lateral_acceleration_at(MODEL, 0.0, x, u, P, 1, r))
    assert float(at(tr.x[k], tr.u[k], jnp.zeros(3))) == pytest.approx(
        float(tr.outputs.ay[k, 1]), abs=1e-12)
    assert float(at(tr.x[k], tr.u[k], r["ay_s"])) == pytest.approx(
        float(tr.outputs.ay[k, 1] + offsets["ay_s"][k]), abs=1e-12)
    zero = _jitted_offsets(MODEL, P, tr.x, tr.u, {n: jnp.zeros(3) for n in r})
    assert all(np.all(np.asarray(v) == 0.0) for v in zero.values())


def test_the_noise_estimate_recovers_the_noise_of_synthetic_data(sine_sensed):
    """With the metadata's noise levels removed, the estimate from the data is within 20 %
    of the noise that was added (white, at the documented levels, 301 samples); with them,
    the fit weights by them."""
    from jaxtruck.estimation import NOISE, noise_levels

    _, noisy, _ = sine_sensed
    given = noise_levels([Experiment.from_recording(noisy)])[0]
    np.testing.assert_array_equal(given, [NOISE[n] for n in noisy.measured])
    blind = Recording(t=noisy.t, columns=noisy.columns, name="blind",
                      meta={k: v for k, v in noisy.meta.items() if k != "noise"})
    est = noise_levels([Experiment.from_recording(blind)])[0]
    ratio = est / np.array([NOISE[n] for n in noisy.measured])
    assert np.all(np.abs(ratio - 1) < 0.2), dict(zip(noisy.measured, ratio))


def test_a_signals_weight_does_not_depend_on_how_the_runs_differ_in_speed():
    """Two runs at 10 and 30 m/s (or at 10 and 11), each a smooth speed change with white
    noise of 0.01 m/s: vx is weighted by that noise, whatever the speed difference, while
    the spread over both runs (the former weighting) grows tenfold with it."""
    from jaxtruck.estimation import noise_levels

    rng = np.random.default_rng(0)
    t = np.arange(0.0, 8.0, 0.02)

    def run(v, name):
        vx = v + 0.3 * np.sin(0.5 * t) + 0.01 * rng.standard_normal(t.size)
        return Experiment.from_recording(Recording(
            t=t, columns={"delta_f": 0 * t, "v_target": v + 0 * t, "vx": vx}, name=name))

    far, near = [run(10, "a"), run(30, "b")], [run(10, "a"), run(11, "b")]
    w_far, w_near = (np.concatenate(noise_levels(runs)) for runs in (far, near))
    assert np.all(np.abs(w_far / 0.01 - 1) < 0.2) and np.all(np.abs(w_near / 0.01 - 1) < 0.2)
    assert signal_scales(far)["vx"] > 8 * signal_scales(near)["vx"]


def test_at_the_true_parameters_the_fit_percent_is_the_noise_limited_cap(sine_sensed):
    """The true model's prediction is the noise-free signal: its fit % on the noisy
    recording is within 1.5 points of the cap 100 (1 - sigma sqrt(N) / ||y - mean y||),
    which noise alone keeps well below 100 here (roll 83-87 %); a prediction off the truth
    by a tenth of the signal scores below its cap."""
    from jaxtruck.estimation import fit_cap, fit_caps

    _, noisy, clean = sine_sensed
    e = Experiment.from_recording(noisy)
    y_true = np.stack([clean.columns[n] for n in e.measured], axis=1)
    got = fit_percent(e.y, y_true, e.mask)
    caps = np.array(list(fit_caps([e])["sine-steer"].values()))
    assert np.all(np.abs(got - caps) < 1.5), dict(zip(e.measured, got - caps))
    assert caps.min() < 90
    off = fit_percent(e.y, 0.9 * y_true, e.mask)
    assert np.all(off < caps - 3)
    np.testing.assert_allclose(fit_cap(e.y, e.mask, np.zeros(len(e.measured))), 100.0)


@pytest.mark.extended
def test_predictions_measure_the_lateral_accelerations_at_the_sensors(sine_sensed):
    """The fit's prediction of a recording with sensor positions (the recorded inputs
    replayed) matches the noise-free recording at the sensors to 3 % of the sensors' offset
    from the CoG values, which it would miss by the whole offset if it ignored them."""
    tr, _, clean = sine_sensed
    e = Experiment.from_recording(clean)
    assert e.sensed == ("ay_t", "ay_s")
    from jaxtruck.estimation import predictions

    (pred,) = predictions(MODEL, P, [e])
    for unit, name in enumerate(("ay_t", "ay_s")):
        j = e.measured.index(name)
        away = np.abs(clean.columns[name] - np.asarray(tr.outputs.ay)[:, unit]).max()
        assert away > 0.5
        assert np.abs(pred[:, j] - clean.columns[name]).max() < 0.03 * away, name


@pytest.mark.slow  # (over a minute on 2 cores; `pytest -m slow`)
@pytest.mark.parametrize("method", ["lm", "adam"])
def test_the_loss_history_has_the_loss_after_every_step(method):
    """Three steps from 20 % off on a short noise-free run: the history holds the start and
    every step's loss (steps + 1 values, the first the start's loss), and under LM it never
    increases and ends lower."""
    e = _short_run()
    free = ("axles.front.C_alpha",)
    start = P.with_values(free, P.values(free) * 1.2)
    seen = []
    r = fit(MODEL, start, [e], free, method=method, steps=3,
            progress=lambda k, v: seen.append((k, v)))
    assert r.steps == 3 and len(r.loss_history) == r.steps + 1, r.loss_history
    assert np.all(np.isfinite(r.loss_history))
    assert [k for k, _ in seen] == [1, 2, 3] and [v for _, v in seen] == r.loss_history[1:]
    if method == "lm":
        assert np.all(np.diff(r.loss_history) <= 0) and r.loss_history[-1] < r.loss_history[0]
    assert set(r.fit_cap) == {"short"} and "noise-limited cap" in r.describe()
    summary = r.summary()
    assert summary["fit_cap_train"] == r.fit_cap and summary["loss_history"] == r.loss_history


@pytest.mark.slow  # (over a minute on 2 cores; `pytest -m slow`)
def test_fit_cli_fits_a_csv_recording_as_it_fits_the_npz(tmp_path, capsys):
    """make-data writes the same run as CSV and as npz; one LM step of `jaxtruck fit` on
    each gives the same estimate (the CSV's metadata carries the initial speed)."""
    import json

    from jaxtruck.cli import main

    reports = []
    for fmt in ("csv", "npz"):
        d, report = tmp_path / fmt, tmp_path / f"{fmt}.json"
        assert main(["make-data", "--out", str(d), "--manoeuvres", "ramp-steer", "--dt",
                     "0.05", "--format", fmt]) == 0
        assert main(["fit", "--data", str(d), "--free", "trailer.h", "--steps", "1",
                     "--report", str(report)]) == 0, capsys.readouterr().err
        reports.append(json.loads(report.read_text()))
        assert_fits_layout(FIT_REPORT, report)
    csv, npz = reports
    assert csv["values"] == npz["values"] and csv["loss_history"] == npz["loss_history"]
    assert len(csv["loss_history"]) == csv["steps"] + 1 and "fit_cap_train" in csv
