import json
import os
import subprocess
import sys

import numpy as np
import pytest

import jaxtruck as jt
from helpers import assert_fits_layout
from jaxtruck.io import PREDICT, SENSITIVITY, SIMULATE


STATIONS = jt.TruckParams.nominal().axles.station_names()


def _run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "jaxtruck.cli", *args], capture_output=True,
                          text=True, timeout=600, cwd=cwd)


def test_simulate_writes_npz_with_every_name_and_metadata(tmp_path):
    p_file = tmp_path / "truck.toml"
    r = _run("params", "--set", "axles.trailer.C_alpha=3.5e5")
    assert r.returncode == 0, r.stderr
    p_file.write_text(r.stdout)
    out, png = tmp_path / "run.npz", tmp_path / "run.png"
    r = _run("simulate", "--scenario", "ramp-steer", "--params", str(p_file), "--set",
             "trailer.m=35000", "--out", str(out), "--plot", str(png))
    # the ramp steer ends with the drive axle's inner wheel up: solved, written, exit 3
    assert r.returncode == 3, r.stderr
    assert "left the model's regime" in r.stdout and "wheel lift-off: drive_L from" in r.stdout
    assert png.stat().st_size > 10_000
    with np.load(out) as f:  # no pickle needed
        keys = set(f.files)
        for name in ("t", *jt.STATE_NAMES, *jt.INPUT_NAMES, "LTR_t", "LTR_s", "ay_t", "ay_s",
                     "articulation", "hitch_x", "hitch_y", "Fz_front_L", "lift_off_drive_L"):
            assert name in keys, name
        assert f["t"].shape == f["vx"].shape == (501,)
        meta = json.loads(str(f["metadata"]))
        vx = f["vx"]
    assert meta["versions"]["jax"] and meta["solver"]["name"] == "Tsit5"
    assert meta["units"]["roll_s"] == "rad" and meta["units"]["Fz_trailer_R"] == "N"
    assert set(meta["units"]) == keys - {"metadata"}
    q = jt.params_from_toml(meta["params_toml"])
    assert float(q.trailer.m) == 35000 and float(q.get("axles.trailer.C_alpha")) == 3.5e5
    assert np.abs(vx * 3.6 - 50).max() < 1.5
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporary files
    assert_fits_layout(SIMULATE, out, state=jt.STATE_NAMES, station=STATIONS)


def test_fused_loops_reach_the_xla_flags_of_the_commands_that_solve(monkeypatch, capsys):
    from jaxtruck._host import FUSED_LOOPS_OPTION, _jaxlib_knows
    from jaxtruck.cli import _configure, parser

    for argv, fused in ((["simulate", "--fused-loops"], True), (["plan", "--fused-loops"], True),
                        (["simulate"], False)):
        monkeypatch.setenv("XLA_FLAGS", "")
        _configure(parser().parse_args(argv))  # (JAX's backend has started: XLA ignores them)
        assert (FUSED_LOOPS_OPTION in os.environ["XLA_FLAGS"]) == (
            fused and _jaxlib_knows(FUSED_LOOPS_OPTION)), argv
    with pytest.raises(SystemExit):  # listing parameters compiles nothing
        parser().parse_args(["params", "--fused-loops"])
    assert "--fused-loops" in capsys.readouterr().err


def test_bad_override_is_a_clear_error(tmp_path):
    r = _run("simulate", "--set", "trailer.m=-3", "--out", str(tmp_path / "x.npz"))
    assert r.returncode == 2
    assert "trailer.m = -3.0 [kg] must be > 0" in r.stderr
    assert not (tmp_path / "x.npz").exists()
    r = _run("params", "--set", "trailer.mass=3")
    assert r.returncode == 2 and "unknown parameter 'trailer.mass'" in r.stderr


def test_params_prints_toml_that_reads_back():
    r = _run("params")
    assert r.returncode == 0
    q = jt.params_from_toml(r.stdout)
    assert float(q.trailer.Izz) == 1.5e5 and q.axles.names == ("front", "drive", "trailer")


@pytest.mark.extended
def test_closed_loop_scenario_writes_path_outputs_and_plan_view(tmp_path):
    out, png = tmp_path / "ic.npz", tmp_path / "ic.png"
    r = _run("simulate", "--scenario", "increasing-curve", "--out", str(out), "--plot", str(png))
    assert r.returncode == 0, r.stderr
    assert "lateral deviation RMS" in r.stdout
    assert png.stat().st_size > 20_000
    with np.load(out) as f:
        for name in ("lateral_t", "lateral_s", "lane_margin_t", "lane_margin_s", "s_path",
                     "path_x", "path_y", "path_heading", "delta_f"):
            assert name in f.files, name
        meta = json.loads(str(f["metadata"]))
        assert meta["units"]["lateral_t"] == "m" and meta["path"]["lane_width_m"] == 3.5
        assert np.sqrt(np.mean(f["lateral_t"] ** 2)) < 0.2
        assert f["s_path"][-1] > 280  # the hitch has driven the manoeuvre's 280 m
        assert set(meta["units"]) == set(f.files) - {"metadata"}
    assert_fits_layout(SIMULATE, out, state=jt.STATE_NAMES, station=STATIONS)


def test_defaults_take_the_precision_in_force_when_built():
    code = ("import jaxtruck as jt, jax; jax.config.update('jax_enable_x64', True); "
            "c = jt.get_scenario('overtake').controller; "
            "assert c.pi.kp.dtype == 'float64' and c.pursuit.k_v.dtype == 'float64'")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr


def test_columns_without_outputs():
    p = jt.TruckParams.nominal()
    tr = jt.simulate(jt.TractorSemitrailer(), jt.ramp_steer(duration=0.5, dt_save=0.1), p,
                     outputs=False)
    cols = jt.trajectory_columns(tr, p)
    assert set(cols) == {"t", *jt.STATE_NAMES, *jt.INPUT_NAMES}


def test_sensitivity_writes_arrays_by_name_and_the_paper_figure(tmp_path):
    out, figs = tmp_path / "sens.npz", tmp_path / "figs"
    r = _run("sensitivity", "--scenario", "ramp-steer", "--wrt", "trailer.m,trailer.h",
             "--out", str(out), "--plot", str(figs))
    assert r.returncode == 0, r.stderr
    assert (figs / "fig4_angles_mass_height.png").stat().st_size > 10_000
    with np.load(out) as f:
        assert [str(w) for w in f["wrt"]] == ["trailer.m", "trailer.h"]
        assert f["values"].tolist() == [32000.0, 1.95]
        for name in (*jt.STATE_NAMES, "LTR_t", "LTR_s"):
            assert f[name].shape == (501,) and f[f"n_{name}"].shape == (2, 501), name
        # normalised = value x raw, by name
        np.testing.assert_allclose(f["n_roll_s"], f["values"][:, None] * f["d_roll_s"])
        meta = json.loads(str(f["metadata"]))
    assert meta["loop"] == "open" and meta["parameter_units"]["trailer.h"] == "m"
    assert meta["units"]["roll_s"] == "rad"
    assert_fits_layout(SENSITIVITY, out, signal=(*jt.STATE_NAMES, "LTR_t", "LTR_s"))


def test_sensitivity_rejects_closed_loop_without_path_and_bad_names(tmp_path):
    r = _run("sensitivity", "--scenario", "ramp-steer", "--closed-loop")
    assert r.returncode == 2 and "path scenario" in r.stderr
    r = _run("sensitivity", "--wrt", "trailer.mass")
    assert r.returncode == 2 and "trailer.mass" in r.stderr


@pytest.mark.extended
def test_sensitivity_tyres_reach_the_simulation_and_the_metadata(tmp_path, capsys):
    """In process: `--tyres fiala` gives other sensitivities than the linear tyre (central
    differences, 1 s of a 1 s ramp to 8 deg: the Fiala tyre saturates) and the metadata says
    which tyre ran."""
    from jaxtruck.cli import main

    runs = {}
    for tyres in ("linear", "fiala"):
        out = tmp_path / f"{tyres}.npz"
        assert main(["sensitivity", "--scenario", "ramp-steer", "--scenario-set", "duration=1",
                     "ramp_time=1", "dt_save=0.1", "--wrt", "trailer.h", "--method", "central",
                     "--tyres", tyres, "--quiet", "--out", str(out)]) == 0, capsys.readouterr()
        with np.load(out) as f:
            runs[tyres] = ({k: f[k] for k in ("n_roll_s", "n_LTR_s")},
                           json.loads(str(f["metadata"])))
    (lin, lin_meta), (fia, fia_meta) = runs["linear"], runs["fiala"]
    assert lin_meta["tyres"] == "linear" and fia_meta["tyres"] == "fiala"
    for k in lin:  # measured: about 10 % of the peak apart
        peak = np.abs(lin[k]).max()
        assert np.isfinite(fia[k]).all() and np.abs(fia[k] - lin[k]).max() > 0.02 * peak, k


@pytest.mark.slow  # (over a minute on 2 cores; `pytest -m slow`)
def test_sensitivity_runs_in_float32(tmp_path):
    from jaxtruck.uncertainty import sensitivities

    out = tmp_path / "f32.npz"
    r = _run("sensitivity", "--float32", "--wrt", "trailer.h", "--rtol", "1e-5", "--atol",
             "1e-6", "--out", str(out))
    assert r.returncode == 0, r.stderr
    params = jt.TruckParams.nominal()
    ref = sensitivities(jt.ramp_steer(), params, ("trailer.h",))
    lift = np.asarray(jt.simulate(jt.TractorSemitrailer(), jt.ramp_steer(), params)
                      .outputs.lift_off).any(-1)
    before = slice(0, int(np.argmax(lift)))  # the drive axle's inner wheel lifts at 4.86 s
    assert 400 < before.stop < 500, before
    with np.load(out) as f:
        assert f["n_roll_s"].dtype == np.float32
        expect = np.asarray(ref.series("roll_s", "trailer.h"))
        err, peak = np.abs(f["n_roll_s"][0] - expect), np.abs(expect).max()
        # float32 against float64 while every wheel is on the ground: within 1e-4 of the peak
        # (measured: 3e-5). Past the lift-off the vector field has a kink (the contact is a
        # max), the step that straddles it is first-order accurate in either precision and
        # the two runs straddle it differently: within 2e-2 (measured: 6.4e-3 at 5 s)
        assert err[before].max() < 1e-4 * peak, err[before].max() / peak
        assert err.max() < 2e-2 * peak, err.max() / peak


@pytest.mark.extended
def test_predict_writes_the_layout_and_figures(tmp_path):
    out, figs = tmp_path / "pred.npz", tmp_path / "figs"
    args = ["predict", "--scenario", "overtake", "--eps", "0.05,0.15", "--samples", "6",
            "--seed", "2", "--reinit", "4", "--horizon", "3", "--states", "x_s,y_s,roll_s",
            "--out", str(out), "--plot", str(figs)]
    r = _run(*args)
    assert r.returncode == 0, r.stderr
    with np.load(out) as f:
        meta = json.loads(str(f["metadata"]))
        W, T = f["t0"].shape[0], f["t"].shape[0]
        assert (W, T) == (5, 61)  # starts 0, 4, ..., 16 s (a 3 s horizon fits in 22 s)
        assert f["eps0.05_roll_s"].shape == (W, 6, T) and f["nominal_roll_s"].shape == (W, T)
        assert f["eps0.15_q_y_s"].shape == (3, W, T) and f["eps0.15_values"].shape == (6, 6)
        assert "eps0.05_vx" not in f.files  # only the requested states
        lo, hi = f["eps0.15_min_roll_s"], f["eps0.15_max_roll_s"]
        assert (lo <= f["nominal_roll_s"] + 1e-12).all() and (hi >= lo).all()
        # the same seed draws the same uniforms for every eps: deviations scale with eps
        mu = np.asarray(jt.TruckParams.nominal().values(meta["wrt"]))
        np.testing.assert_allclose(f["eps0.15_values"] / mu - 1,
                                   3 * (f["eps0.05_values"] / mu - 1), rtol=0, atol=1e-9)
        first = f["eps0.05_roll_s"].copy()
    assert meta["samples"] == 6 and meta["states"] == ["x_s", "y_s", "roll_s"]
    if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
        assert cores is None or len(meta["devices"]) == cores  # one host device per core
    assert meta["status_codes"][0] == "ok" and "layout" in meta
    assert (figs / "fig6_ot_predictions.png").stat().st_size > 10_000
    assert np.isfinite(first).all()
    assert_fits_layout(PREDICT, out, state=jt.STATE_NAMES)


def test_predict_rejects_bad_input_with_the_unit(capsys):
    """In process: each is refused before anything is simulated."""
    from jaxtruck.cli import main

    for args, words in [(("--eps", "5"), ("eps", "fraction")),
                        (("--devices=0",), ("--devices must be an integer >= 1",)),
                        (("--eps", "0.1,0.10"), ("twice",)),
                        (("--reinit", "0.013"), ("reinit = 0.013 s",)),
                        (("--quantiles", "0.5,2"), ("--quantiles values must lie in [0, 1]",))]:
        assert main(["predict", *args]) == 2
        err = capsys.readouterr().err
        assert all(w in err for w in words), (args, err)


def test_bench_runs_the_suite_of_the_checkout(capfd, monkeypatch):
    """`jaxtruck bench ARGS` runs benchmarks/run.py with ARGS (here its --help, in a child
    process); outside a checkout it is a clear error."""
    import jaxtruck.cli as cli

    r = _run("bench", "--help")
    assert r.returncode == 0 and "usage: run.py" in r.stdout and "--cases" in r.stdout
    assert "deprecated" in r.stderr and "python benchmarks/run.py" in r.stderr
    monkeypatch.setattr(cli._bench, "find_suite", lambda: None)
    assert cli.main(["bench", "--cases", "flops"]) == 2
    assert "source checkout" in capfd.readouterr().err


def test_a_newcomers_mistakes_get_one_line_that_says_what_to_do(tmp_path):
    """A scenario that does not exist, a typo in a parameter name, an unwritable output
    folder: exit status 2 and one line on stderr naming the problem and the way out."""
    cases = [(("simulate", "--scenario", "ramp"), ["unknown scenario 'ramp'",
                                                   "did you mean ramp-steer"]),
             (("smulate",), ["invalid choice: 'smulate'", "jaxtruck --help"]),
             (("simulate", "--set", "trailer.mass=3"),
              ["unknown parameter 'trailer.mass'", "did you mean trailer.m", "jaxtruck params"]),
             (("simulate", "--out", str(tmp_path / "file" / "run.npz")),
              ["is a file, not a folder", "choose a folder you can write to"])]
    (tmp_path / "file").write_text("not a folder")
    for args, words in cases:
        r = _run(*args)
        assert r.returncode == 2, (args, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1, (args, lines)
        assert all(w in lines[0] for w in words), (args, lines[0])
    assert (tmp_path / "file").read_text() == "not a folder"


@pytest.mark.extended
def test_scenarios_change_from_the_command_line_and_routes_come_from_files(tmp_path, capsys):
    """--scenario-set changes a named scenario's settings (recorded in the metadata); a CSV
    of x, y points is a route; a bad setting is one line naming it and its unit."""
    from jaxtruck.cli import main

    out = tmp_path / "ic60.npz"
    r = _run("simulate", "--scenario", "increasing-curve", "--scenario-set", "speed_kmh=60",
             "duration=4", "--out", str(out))
    assert r.returncode == 0, r.stderr
    with np.load(out) as f:
        meta = json.loads(str(f["metadata"]))
        assert abs(f["vx"][0] * 3.6 - 60.0) < 1e-9 and f["t"][-1] == 4.0
    assert meta["scenario_settings"]["speed_kmh"] == 60.0
    road = tmp_path / "road.csv"
    d = np.linspace(0.0, 120.0, 25)
    road.write_text("x [m],y [m]\n" + "".join(f"{v:.3f},{2.0 * np.sin(v / 40):.4f}\n"
                                              for v in d))
    r = _run("simulate", "--scenario", str(road), "--scenario-set", "speed_kmh=30", "--out",
             str(tmp_path / "road.npz"))
    assert r.returncode == 0, r.stderr
    with np.load(tmp_path / "road.npz") as f:
        assert np.abs(f["lateral_t"]).max() < 0.1 and f["path_x"][0] < 0  # the lead
    for args, words in [(["--scenario-set", "speed_kmh=500"], ["speed_kmh = 500 [km/h]",
                                                               "<= 150"]),
                        (["--scenario-set", "speed=3"], ["no setting 'speed'", "speed_kmh"]),
                        (["--scenario-set", "speed_kmh"], ["name=number"]),
                        (["--scenario", str(tmp_path / "none.csv")], ["cannot read route"])]:
        assert main(["simulate", *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and all(w in err[0] for w in words), (args, err)
    assert main(["scenarios"]) == 0
    text = capsys.readouterr().out
    assert "increasing-curve (closed loop)" in text and "clothoid_length = 200 [m]" in text
