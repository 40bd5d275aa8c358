"""Recordings: every run reads back equal from either format, metadata included; a file that
cannot be read is one line naming it; values implausible for their unit warn with the likely
unit, infinite ones are errors."""

import json
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from jaxtruck.io import (
    PLAUSIBLE,
    Recording,
    RecordingError,
    load_dataset,
    load_recording,
    plausible_range,
    save_recording,
)


SHIPPED = Path(__file__).parent.parent / "data" / "synthetic"


@pytest.fixture(scope="module")
def shipped():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the shipped runs are plausible: no warning
        return {r.name: r for r in load_dataset(SHIPPED)}


def _assert_same(back: Recording, rec: Recording):
    np.testing.assert_array_equal(back.t, rec.t)
    assert list(back.columns) == list(rec.columns)
    for k, v in rec.columns.items():
        np.testing.assert_array_equal(back.columns[k], v)  # bit for bit, NaN where missing
        np.testing.assert_array_equal(np.isnan(back.columns[k]), np.isnan(v))
    assert back.meta == rec.meta


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
@pytest.mark.parametrize("run", ["acceleration", "increasing-curve", "lane-change", "overtake",
                                 "ramp-steer", "sine-steer", "slalom"])
def test_every_recording_reads_back_equal_metadata_included(shipped, tmp_path, run, suffix):
    """The make-data runs (v0, noise, seed, settings in their metadata), and the same with a
    mask and sensor positions, through CSV and npz."""
    rec = shipped[run]
    assert rec.meta["v0"] > 10 and rec.meta["noise"] and rec.meta["manoeuvre"] == run
    _assert_same(load_recording(save_recording(rec, tmp_path / f"{run}{suffix}")), rec)
    name = rec.measured[-1]
    cols = {**rec.columns, name: np.where(rec.t > 1.0, np.nan, rec.columns[name])}
    sensors = {"ay_t": {"x": 2.5, "z": 1}} if "ay_t" in rec.measured else {}
    meta = {**rec.meta, "note": "a, b: [c]", "sensors": sensors}
    masked = Recording(t=rec.t, columns=cols, name=run, meta=meta)
    back = load_recording(save_recording(masked, tmp_path / f"m{suffix}"))
    _assert_same(back, masked)
    assert back.sensors == ({"ay_t": (2.5, 0.0, 1.0)} if sensors else {})
    assert back.source == str(tmp_path / f"m{suffix}")


def test_a_csv_of_the_former_layout_keeps_its_metadata(tmp_path):
    """Earlier versions wrote the metadata after the run's name in the first comment."""
    p = tmp_path / "old.csv"
    p.write_text('# jaxtruck recording old: {"v0": 16.5, "seed": 3}\n'
                 "t [s],delta_f [rad],v_target [m/s],roll_s [rad]\n0,0,16,0\n0.1,0,16,0.001\n")
    assert load_recording(p).meta == {"v0": 16.5, "seed": 3}


def _csv(tmp_path, text, name="bad.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


HEAD = "t [s],delta_f [rad],v_target [m/s],vx [m/s]\n"


@pytest.mark.parametrize("text, match", [
    (HEAD + "0,0,1,1\n0.1,0,abc,1\n", r"line 3, column v_target \[m/s\]: 'abc' is not a number"),
    (HEAD + "0,0,1,1\n0.1,0,1\n", r"line 3 \(data row 2\) has 3 fields, the header 4"),
    ("t [s],delta_f [rad],vx [m/s]\n0,0,1\n0.1,0,1\n", "inputs missing"),
    (HEAD + "0,0,1,1\n0.1,0,1,inf\n", r"column vx \[m/s\] has an infinite sample at t = 0.1 s"),
    (HEAD + "0,0,1,1\n0.1,-inf,1,1\n", r"input delta_f \[rad\] has a missing or non-finite"),
    ("# metadata: {v0: 3}\n" + HEAD + "0,0,1,1\n0.1,0,1,1\n", "line 1: the metadata comment"),
    ("# metadata: {\"sensors\": {\"roll_s\": {\"x\": 1}}}\n" + HEAD + "0,0,1,1\n0.1,0,1,1\n",
     "'roll_s' has no sensor position"),
    ("# metadata: {\"noise\": {\"vx\": -1}}\n" + HEAD + "0,0,1,1\n0.1,0,1,1\n",
     "metadata noise must be"),
    (HEAD.replace("vx [m/s]", "vx [m/s],vx [m/s]") + "0,0,1,1,1\n", "column vx appears twice"),
])
def test_bad_csv_cells_and_metadata_give_one_line_naming_the_file(tmp_path, text, match):
    with pytest.raises(RecordingError, match=match) as e:
        load_recording(_csv(tmp_path, text))
    assert "\n" not in str(e.value) and str(tmp_path / "bad.csv") in str(e.value)


def test_nan_is_a_missing_measurement_not_an_error(tmp_path):
    rec = load_recording(_csv(tmp_path, HEAD + "0,0,1,1\n0.1,0,1,nan\n0.2,0,1,\n"))
    assert np.isnan(rec.columns["vx"]).sum() == 2


def test_unreadable_npz_files_are_one_line_errors_never_unpickled(tmp_path):
    good = save_recording(Recording(t=np.arange(5) * 0.1, columns={
        "delta_f": np.zeros(5), "v_target": np.full(5, 10.0), "vx": np.full(5, 10.0)}),
        tmp_path / "good.npz")
    data = good.read_bytes()
    cases = {"truncated.npz": data[: len(data) // 2], "text.npz": b"t,vx\n0,1\n",
             "empty.npz": b""}
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(RecordingError, match="not an npz archive \\(truncated or not a "
                                                 "zip file\\)") as e:
            load_recording(tmp_path / name)
        assert str(tmp_path / name) in str(e.value) and "\n" not in str(e.value)
    with zipfile.ZipFile(good) as z:  # a member cut short: the archive's CRC fails
        entries = {n: z.read(n) for n in z.namelist()}
    with zipfile.ZipFile(tmp_path / "crc.npz", "w") as z:
        for n, b in entries.items():
            z.writestr(n, b[:-8] if n == "vx.npy" else b)
    with pytest.raises(RecordingError, match="crc.npz"):
        load_recording(tmp_path / "crc.npz")
    meta = json.dumps({"units": {"t": "s", "delta_f": "rad", "v_target": "m/s", "vx": "m/s"}})
    np.savez(tmp_path / "objects.npz", t=np.arange(3) * 0.1, delta_f=np.zeros(3),
             v_target=np.ones(3), vx=np.array([1, "a", None], dtype=object),
             metadata=np.asarray(meta))
    with pytest.raises(RecordingError, match="pickled data"):
        load_recording(tmp_path / "objects.npz")
    np.savez(tmp_path / "json.npz", t=np.arange(3) * 0.1, metadata=np.asarray("{units"))
    with pytest.raises(RecordingError, match="metadata entry is not JSON"):
        load_recording(tmp_path / "json.npz")
    (tmp_path / "binary.csv").write_bytes(b"\xff\xfe\x00t [s]")
    with pytest.raises(RecordingError, match="not UTF-8"):
        load_recording(tmp_path / "binary.csv")


def _run(n=101, dt=0.02, **cols):
    t = np.arange(n) * dt
    base = {"delta_f": 0.02 * np.sin(t), "kappa_left": 0 * t, "kappa_right": 0 * t,
            "vx": 16.7 + 0 * t, "roll_s": 0.03 * np.sin(t)}
    return t, {**base, **cols}


@pytest.mark.parametrize("what, make, words", [
    ("roll in degrees", lambda t, c: (t, {**c, "roll_s": 12.3 * np.sin(t)}),
     "column roll_s: max |value| 12.3 exceeds 0.5 rad; is it in degrees?"),
    ("steering of 4 rad", lambda t, c: (t, {**c, "delta_f": 4 + 0 * t}),
     "column delta_f: max |value| 4 exceeds 1 rad; is it in degrees?"),
    ("speed in km/h", lambda t, c: (t, {**c, "vx": 3.6 * c["vx"]}),
     "column vx: max value 60.12 exceeds 50 m/s; is it in km/h?"),
    ("yaw rate in deg/s", lambda t, c: (t, {**c, "yaw_rate_t": 10 + 0 * t}),
     "column yaw_rate_t: max |value| 10 exceeds 2 rad/s; is it in deg/s?"),
    ("time in ms", lambda t, c: (1000 * t, c),
     "column t: median sample interval 20 exceeds 1 s; is it in ms?"),
])
def test_values_implausible_for_their_unit_warn_with_the_likely_unit(what, make, words):
    t, cols = make(*_run())
    with pytest.warns(UserWarning) as caught:
        Recording(t=t, columns=cols, name="r")
    messages = [str(w.message) for w in caught]
    assert any(words in m for m in messages), (what, messages)
    assert all("\n" not in m for m in messages)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Recording(t=_run()[0], columns=_run()[1], name="fine")


def test_the_plausible_ranges_cover_the_recordings_signals_in_si_units():
    """Degrees, km/h and percent read as SI fall outside: 20 deg of roll, 60 km/h, 50 % LTR,
    which the SI values are well inside."""
    for name, si, other in (("roll_t", np.radians(20), 20.0), ("articulation",
                            np.radians(60), 60.0), ("vx", 60 / 3.6, 60.0),
                            ("LTR_s", 0.5, 50.0), ("alpha_front_L", np.radians(8), 8.0)):
        lo, hi, _, _ = plausible_range(name)  # type: ignore[misc]
        assert lo <= si <= hi and not lo <= other <= hi, name
    assert plausible_range("yaw_t") is None and len(PLAUSIBLE) >= 10
