"""Recordings (measured data) in CSV and npz: round trips, masks, and clear errors."""

import json
from pathlib import Path

import numpy as np
import pytest

from jaxtruck.io import (
    Recording,
    RecordingError,
    load_dataset,
    load_recording,
    recording_units,
    save_recording,
)


def _rec(n=6, name="run", **extra):
    t = np.linspace(0.0, 0.5, n)
    cols = {"delta_f": 0.01 * t, "kappa_left": 0 * t, "kappa_right": 0 * t,
            "vx": 13.9 + 0.1 * t, "yaw_rate_t": np.where(t > 0.2, np.nan, 0.02 * t), **extra}
    return Recording(t=t, columns=cols, name=name, meta={"seed": 3})


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_round_trip_keeps_values_nan_and_names(tmp_path, suffix):
    rec = _rec()
    path = save_recording(rec, tmp_path / f"a{suffix}")
    back = load_recording(path)
    assert back.name == "a" and back.measured == ("vx", "yaw_rate_t")
    np.testing.assert_array_equal(back.t, rec.t)
    for k, v in rec.columns.items():
        np.testing.assert_array_equal(back.columns[k], v)  # bit for bit, NaN where missing
    assert np.isnan(back.columns["yaw_rate_t"]).sum() == 3
    assert not back.speed_controlled
    assert not list(tmp_path.glob(".*.tmp"))


def test_csv_header_carries_the_units_and_a_speed_profile_is_an_input(tmp_path):
    t = np.arange(4) * 0.1
    rec = Recording(t=t, columns={"delta_f": 0 * t, "v_target": 10 + 0 * t, "roll_s": 0 * t})
    path = save_recording(rec, tmp_path / "b.csv")
    header = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")][0]
    assert header == "t [s],delta_f [rad],v_target [m/s],roll_s [rad]"
    assert load_recording(path).speed_controlled
    units = recording_units()
    assert units["ay_s"] == "m/s^2" and units["yaw_rate_s"] == "rad/s"
    assert units["articulation"] == "rad" and units["alpha_trailer_R"] == "rad"


def test_a_directory_is_a_data_set_in_name_order(tmp_path):
    save_recording(_rec(name="z"), tmp_path / "2.csv")
    save_recording(_rec(name="y"), tmp_path / "1.npz")
    (tmp_path / "notes.txt").write_text("ignored")
    runs = load_dataset(tmp_path)
    assert [r.name for r in runs] == ["1", "2"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="no .csv or .npz"):
        load_dataset(tmp_path / "empty")


def _csv(tmp_path, text):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, match", [
    ("", "empty file"),
    ("t [s],delta_f [rad],v_target [m/s],vx [m/s]\n", "no data rows"),
    ("t [s],delta_f [rad],v_target [m/s],vx [km/h]\n0,0,1,1\n", r"vx has unit \[km/h\], "
                                                                r"expected \[m/s\]"),
    ("t [s],delta_f [rad],v_target [m/s],speed [m/s]\n0,0,1,1\n", "unknown column 'speed'"),
    ("t,delta_f [rad]\n0,0\n", "must be 'name \\[unit\\]'"),
    ("t [s],delta_f [rad],v_target [m/s],vx [m/s]\n0,0,1,1\n0,0,1,1\n", "increase strictly"),
    ("t [s],delta_f [rad],v_target [m/s],vx [m/s]\n0,0,1,1\n0.1,0,1\n", "3 fields"),
    ("t [s],delta_f [rad],v_target [m/s],vx [m/s]\n0,0,1,1\n0.1,0,x,1\n", "not a number"),
    ("t [s],delta_f [rad],v_target [m/s],vx [m/s]\n0,0,1,1\n0.1,,1,1\n", "input delta_f"),
    ("t [s],delta_f [rad],vx [m/s]\n0,0,1\n0.1,0,1\n", "inputs missing"),
    ("t [s],delta_f [rad],v_target [m/s]\n0,0,1\n0.1,0,1\n", "no measured signal"),
    ("delta_f [rad],v_target [m/s],vx [m/s]\n0,0,1\n", "no time column"),
])
def test_bad_csv_files_give_clear_errors(tmp_path, text, match):
    with pytest.raises(RecordingError, match=match):
        load_recording(_csv(tmp_path, text))


def test_bad_npz_files_give_clear_errors_and_saving_changes_nothing(tmp_path):
    good = save_recording(_rec(), tmp_path / "a.npz")
    with np.load(good) as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads(str(arrays["metadata"]))
    meta["units"]["vx"] = "km/h"
    np.savez(tmp_path / "b.npz", **{**arrays, "metadata": np.asarray(json.dumps(meta))})
    with pytest.raises(RecordingError, match=r"vx has unit \[km/h\]"):
        load_recording(tmp_path / "b.npz")
    np.savez(tmp_path / "c.npz", **{k: v for k, v in arrays.items() if k != "metadata"})
    with pytest.raises(RecordingError, match="metadata"):
        load_recording(tmp_path / "c.npz")
    with pytest.raises(RecordingError, match="no such file"):
        load_recording(tmp_path / "missing.csv")
    before = good.read_bytes()
    with pytest.raises(RecordingError, match=".csv or .npz"):
        save_recording(_rec(), tmp_path / "a.txt")
    assert good.read_bytes() == before and not (tmp_path / "a.txt").exists()
    with pytest.raises(RecordingError, match="7 samples, t has 6"):
        _rec(vy=np.zeros(7))


def test_a_layout_names_what_a_file_gets_wrong():
    """The validator can fail: an unknown key, a key written always but missing, a dimension
    of two sizes, a dtype; and it passes the file it describes."""
    from jaxtruck.io import PREDICT

    T, W, N = 5, 2, 3
    good = {"t0": np.zeros(W), "t": np.zeros(T), "eps": np.array([0.1]),
            "wrt": np.array(["trailer.m"]), "quantiles": np.array([0.5]), "run_t": np.zeros(7),
            "run_roll_s": np.zeros(7), "nominal_roll_s": np.zeros((W, T)),
            "eps0.1_values": np.zeros((N, 1)), "eps0.1_status": np.zeros((W, N), int),
            "eps0.1_regime": np.zeros((W, N), int), "eps0.1_roll_s": np.zeros((W, N, T)),
            "eps0.1_min_roll_s": np.zeros((W, T)),
            "eps0.1_max_roll_s": np.zeros((W, T)), "eps0.1_q_roll_s": np.zeros((1, W, T))}
    vocab = {"state": ("roll_s",)}
    assert PREDICT.validate(good, vocab) == []
    bad = dict(good, extra=np.zeros(3), **{"eps0.1_max_roll_s": np.zeros((W, T + 1)),
                                          "eps0.1_status": np.zeros((W, N))})
    del bad["t0"]
    problems = "; ".join(PREDICT.validate(bad, vocab))
    for words in ("'extra' is not in the layout", "'t0' is missing", "T = 6, other keys T = 5",
                  "eps0.1_status has dtype float64"):
        assert words in problems, problems
    assert PREDICT.validate(good, vocab, metadata={}) and "scenario" in PREDICT.text()


def test_the_layout_page_is_made_from_the_layouts():
    """docs/layouts.md is `python -m jaxtruck.io`'s output (regenerate it when a layout
    changes)."""
    from jaxtruck.io._layouts import markdown

    page = Path(__file__).parent.parent / "docs" / "layouts.md"
    assert page.read_text() == markdown(), "run: python -m jaxtruck.io > docs/layouts.md"
