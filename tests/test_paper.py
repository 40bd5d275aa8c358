"""`jaxtruck paper`: the claims' verdicts follow the numbers, the quick run writes every figure
and the report, and a run stopped midway leaves nothing of its own behind."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck import paper, paper as report
from jaxtruck.io import PAPER_REPORT, PAPER_STUDY


ROOT = Path(__file__).parent.parent


def _cli(*args):
    return [sys.executable, "-m", "jaxtruck.cli", *args]


# ------------------------------------------------------------------ verdicts (no simulation)
def _measured(**over):
    """A `measured` dict of every study shaped as the studies write it, with numbers chosen so
    that every claim holds; `over` replaces entries ("study/key/..." -> value)."""
    eps = {e: {"max_displacement_m": 1.5, "max_lateral_displacement_m": 0.5,
               "p95_displacement_m": 1.0, "peak_roll_deg": r, "samples_over_limit": n,
               "samples_oscillating": o, "failed": 0}
           for e, r, n, o in (("0.05", 4.2, 1, 0), ("0.1", 4.8, 3, 2), ("0.15", 5.6, 6, 5))}
    ot = {e: dict(v, max_lateral_displacement_m=0.2) for e, v in eps.items()}
    m = {
        "sensitivity": {
            "growth_with_steering": {"rising_steps": 40, "steps": 42,
                                     "at_50_kmh": {"x_t": [0.1, 0.3], "y_t": [0.2, 0.5]}},
            "lift_off_at_paper_point": False,
            "peak_x_t_over_y_t_C_alpha": 1.3,
            "peak": {"roll_s": {"trailer.m": 4.0, "trailer.h": 10.0, "trailer.Ixx": 0.03,
                                "trailer.Izz": 0.02, "axles.trailer.C_alpha": 0.1,
                                "axles.trailer.sigma": 0.001},
                     "yaw_s": {"trailer.m": 14.0, "trailer.h": 0.3}},
            "roll_s_Ixx_extrema_s": [0.9, 1.5, 1.9, 2.5, 3.0],
            "roll_s_Ixx_period_s": 1.05, "roll_s_Izz_over_Ixx": 0.7,
            "roll_s_Izz_corr_with_roll": 0.5,
            "sweep": {"points_y_t_more_sensitive": [[20.0, 12.0], [30.0, 10.0]],
                      "mean_speed_kmh_y_t_more": 25.0, "mean_speed_kmh_x_t_more": 50.0,
                      "mean_steer_deg_y_t_more": 11.0, "mean_steer_deg_x_t_more": 6.0},
            "ranking": {"y_s": ["trailer.x_G", "axles.trailer.C_alpha", "trailer.m"],
                        "y_t": ["axles.front.C_alpha", "tractor.x_G", "trailer.m"],
                        "roll_s": ["trailer.h", "trailer.m", "tractor.h"]},
            "ranking_without_coordinates": {
                "y_s": ["axles.drive.C_alpha", "axles.trailer.C_alpha", "trailer.m"],
                "y_t": ["axles.front.C_alpha", "trailer.m", "tractor.Izz"],
                "roll_s": ["trailer.h", "trailer.m", "tractor.h"]},
        },
        "prediction_increasing-curve": {"samples": 100, "eps": eps, "nominal_peak_roll_deg": 3.1,
                                        "nominal_oscillating_windows": 0},
        "prediction_overtake": {"samples": 100, "eps": ot, "nominal_peak_roll_deg": 1.0,
                                "nominal_oscillating_windows": 0},
        "adaptation": {"plants": 4, "samples": 20, "eps": 0.15,
                       "table": {"plants exceeding the roll limit [%]": {"without": 25.0,
                                                                         "with": 0.0},
                                 "time lost, mean [%]": {"without": 0.0, "with": 10.0}},
                       "checks": {"no failed solve": True},
                       "with": {"envelope_oscillations": 0, "predicted_peak_roll_deg": 3.5,
                                "plant_peak_roll_deg": 2.0, "t_end_s": 24.0},
                       "without": {"envelope_oscillations": 9, "predicted_peak_roll_deg": 6.0,
                                   "plant_peak_roll_deg": 3.1, "t_end_s": 22.3}},
        "estimation": {"train": ["sine-steer"], "held_out": ["slalom"], "z": [0.5, -1.2],
                       "free": ["trailer.h", "trailer.Ixx"], "unidentifiable": [False, True],
                       "correlation_max": 0.8,
                       "fit_held_out": {"slalom": {"roll_s": 93.0, "vx": 97.0}},
                       "fit_held_out_noise_free": {"slalom": {"roll_s": 98.0, "vx": 99.0}}},
    }
    for key, value in over.items():
        study, *path = key.split("/")
        d = m[study]
        for k in path[:-1]:
            d = d[k]
        d[path[-1]] = value
    return m


def _verdicts(m):
    return {r["id"]: r["verdict"] for r in report.verdicts(m)}


def test_every_claim_is_reproduced_on_numbers_that_satisfy_it():
    v = _verdicts(_measured())
    assert set(v) == {c.id for c in report.CLAIMS} and len(v) == len(report.CLAIMS)
    assert all(x == report.REPRODUCED for x in v.values()), v


@pytest.mark.parametrize("key, value, claim", [
    ("sensitivity/peak_x_t_over_y_t_C_alpha", 0.43, "x-over-y"),
    ("sensitivity/growth_with_steering/rising_steps", 30, "sens-growth"),
    ("sensitivity/sweep/mean_speed_kmh_y_t_more", 60.0, "x-over-y-speed"),
    ("sensitivity/roll_s_Izz_over_Ixx", 0.05, "izz-cross"),
    ("sensitivity/roll_s_Ixx_extrema_s", [1.0, 2.0], "roll-periodic"),
    ("sensitivity/ranking_without_coordinates",
     {"y_s": ["trailer.cdA", "axles.front.C_alpha"], "y_t": ["axles.front.C_alpha"],
      "roll_s": ["trailer.h"]}, "others-less"),
    ("sensitivity/ranking_without_coordinates",
     {"y_s": ["trailer.m", "trailer.h"], "y_t": ["axles.front.C_alpha"],
      "roll_s": ["trailer.h"]}, "c-alpha-lateral"),
    ("prediction_increasing-curve/eps/0.15/max_lateral_displacement_m", 1.8, "ic-displacement"),
    ("prediction_increasing-curve/eps/0.15/peak_roll_deg", 4.4, "ic-roll"),
    ("prediction_increasing-curve/eps/0.15/samples_oscillating", 1, "ic-oscillation"),
    ("prediction_overtake/eps/0.15/max_lateral_displacement_m", 0.9, "ot-spread"),
    ("adaptation/with/envelope_oscillations", 4, "fig7"),
    ("adaptation/with/predicted_peak_roll_deg", 4.3, "fig7"),
    ("adaptation/with/plant_peak_roll_deg", 4.2, "fig7"),
    ("estimation/fit_held_out_noise_free", {"slalom": {"roll_s": 94.0}}, "pem-accuracy"),
])
def test_a_claim_differs_when_its_number_does(key, value, claim):
    v = _verdicts(_measured(**{key: value}))
    assert v[claim] == report.DIFFERS, v
    assert sum(x == report.DIFFERS for x in v.values()) == 1, v  # no other claim moved


def test_minor_perturbation_claim_needs_an_exceedance_at_ten_percent_or_less():
    m = _measured()
    for e in ("0.05", "0.1"):
        m["prediction_increasing-curve"]["eps"][e]["samples_over_limit"] = 0
    assert _verdicts(m)["ic-minor"] == report.DIFFERS


def test_claims_of_studies_not_run_say_so_and_the_report_renders():
    m = _measured()
    del m["adaptation"], m["prediction_overtake"], m["sensitivity"]["ranking_without_coordinates"]
    v = _verdicts(m)
    assert (v["fig7"] == v["ot-spread"] == v["others-less"] == v["c-alpha-lateral"]
            == report.NOT_RUN)
    meta = {"size": "quick", "sizes": {"samples": 20}, "figures": ["fig2_planar_C_alpha"],
            "timings_s": {"sensitivity": 1.0}, "versions": {"jaxtruck": "x"}}
    md = report.render_markdown(m, meta)
    for c in report.CLAIMS:
        assert f"| {c.id} |" in md
    n_not_run = sum(x == report.NOT_RUN for x in v.values())
    assert f"{n_not_run} not run" in md and "fig2_planar_C_alpha.pdf" in md
    assert "flagged unidentifiable: trailer.Ixx" in md  # (the adaptation was not run)
    assert "25 % -> 0 %" in report.render_markdown(_measured(), meta)
    data = json.loads(report.render_json(m, meta))
    assert [c["id"] for c in data["claims"]] == [c.id for c in report.CLAIMS]


# ------------------------------------------------------------------ the studies' pieces
def test_truth_is_the_shipped_data_sets():
    """The estimation example's truth equals the one data/make_synthetic.sh wrote."""
    shipped = jt.load_params(ROOT / "data" / "synthetic" / "true_params.toml")
    names = jt.TruckParams.nominal().leaf_names()
    np.testing.assert_allclose(paper.truth(jt.TruckParams.nominal()).values(names),
                               shipped.values(names), rtol=1e-12)


def test_oscillation_count_of_a_sine():
    t = np.linspace(0.0, 3.0, 601)
    rate = 0.05 * np.sin(2 * np.pi * t)  # three cycles above 0.02 rad/s: 5 reversals
    assert int(paper.oscillation_count(rate[None])[0]) == 5
    assert int(paper.oscillation_count(0.01 * rate[None])[0]) == 0  # below the threshold


# ------------------------------------------------------------------ the command
def test_bad_stage_and_unwritable_folder_give_one_clear_line(tmp_path):
    r = subprocess.run(_cli("paper", "--quick", "--stages", "sensitivty", "--out",
                            str(tmp_path / "p")), capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "unknown --stages ['sensitivty']" in r.stderr
    assert not (tmp_path / "p").exists()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = subprocess.run(_cli("paper", "--quick", "--out", str(blocker / "sub")),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "is a file, not a folder" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.slow  # (over a minute on 2 cores; `pytest -m slow`)
def test_interrupted_run_leaves_no_file_of_its_own(tmp_path):
    """SIGTERM after the first stage has finished (its figures are drawn, in the staging
    folder): exit status 143, the folder holds what it held before, no staging folder, no
    lock, and the worker processes are gone; a second run into a folder that is being
    written is refused."""
    import queue
    import threading

    out = tmp_path / "paper"
    out.mkdir()
    (out / "report.md").write_text("an earlier report\n")
    (out / ".paper-partial-old").mkdir()  # left by a killed run: removed
    proc = subprocess.Popen(_cli("paper", "--quick", "--stages", "prediction_overtake,estimation",
                                 "--out", str(out)), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ,
                                                                    "PYTHONUNBUFFERED": "1"})
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(s) for s in proc.stdout], daemon=True).start()
    seen, deadline = [], time.monotonic() + 400
    while time.monotonic() < deadline and not any(" prediction_overtake: " in s for s in seen):
        try:
            seen.append(lines.get(timeout=5))
        except queue.Empty:
            assert proc.poll() is None, proc.stderr.read()
        if len(seen) == 1:  # the run has started: a second one into the folder is refused
            r = subprocess.run(_cli("paper", "--quick", "--stages", "prediction_overtake",
                                    "--out", str(out)), capture_output=True, text=True,
                               timeout=120)
            assert r.returncode == 2 and "another jaxtruck paper" in r.stderr, r.stderr
    assert any(" prediction_overtake: " in s for s in seen), seen
    children = _children(proc.pid)
    assert children  # the workers
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert sorted(p.name for p in out.iterdir()) == ["report.md"]
    assert (out / "report.md").read_text() == "an earlier report\n"
    time.sleep(2)
    assert not [c for c in children if Path(f"/proc/{c}").exists()
                and "zombie" not in Path(f"/proc/{c}/status").read_text().lower()]


def _children(pid):
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(c) for c in text.split()]


FIGURES = ("fig2_planar_C_alpha", "fig3_angles_inertia", "fig4_angles_mass_height",
           "sweep_x_t_over_y_t", "fig5_ic_predictions", "increasing-curve_propagation",
           "fig6_ot_predictions", "fig7_ic_speed_adaptation", "ic_adaptation_summary",
           "fit_sine-steer", "fit_slalom", "ic_limits_by_friction", "increasing-curve_plans",
           "increasing-curve_plan_risk", "increasing-curve_plan_tradeoff")


@pytest.mark.slow
def test_quick_run_writes_every_figure_and_a_report_computed_from_the_run(tmp_path):
    """`jaxtruck paper --quick` (.ci/run runs this test, marked slow): every
    figure as PNG and PDF, the npz of every study, report.md and report.json whose verdicts
    are those of `report.verdicts` on the measured numbers it holds; then a rerun of one stage
    into the same folder leaves only that run's files."""
    out = tmp_path / "paper"
    r = subprocess.run(_cli("paper", "--quick", "--out", str(out)), capture_output=True,
                       text=True, timeout=1200)
    assert r.returncode == 0, r.stderr[-3000:]
    for name in FIGURES:
        for suffix in ("png", "pdf"):
            assert (out / f"{name}.{suffix}").stat().st_size > 5_000, (name, suffix)
    for study in paper.STAGES:
        with np.load(out / f"{study}.npz") as f:
            assert json.loads(str(f["metadata"]))["study"] == study
        assert not PAPER_STUDY[study].validate(dict(np.load(out / f"{study}.npz")),
                                               {"state": jt.STATE_NAMES})
    assert not PAPER_REPORT.validate(json.loads((out / "report.json").read_text()))
    data = json.loads((out / "report.json").read_text())
    assert [c["id"] for c in data["claims"]] == [c.id for c in report.CLAIMS]
    assert data["claims"] == report.verdicts(data["measured"])
    full_only = {"others-less", "c-alpha-lateral"}  # the ranking runs at the full size only
    assert all(c["verdict"] in (report.REPRODUCED, report.DIFFERS) for c in data["claims"]
               if c["id"] not in full_only)
    assert all(c["verdict"] == report.NOT_RUN for c in data["claims"] if c["id"] in full_only)
    md = (out / "report.md").read_text()
    assert all(f"| {c.id} |" in md for c in report.CLAIMS) and "## What jaxtruck adds" in md
    # the limits study: the linear tyre's trailer lifts at the roll-plane threshold's speed on
    # the 35 m arc (5.3 m/s^2: 49 km/h), and the Magic Formula tyre on mu = 0.3 slides before
    lim = data["measured"]["limits"]
    assert lim["linear_all"]["lift_off_kmh"] == 50.0 and "## Limits of the increasing" in md
    assert lim["magic_formula_0.3"]["lane_departure_kmh"] < lim["linear_all"][
        "lane_departure_kmh"]
    # the planning study: the quick size's methods on the same plants, all solved, the
    # targets judged, and its table in report.md
    plan = data["measured"]["planning"]
    assert plan["methods"] == ["none", "rule", "plan-speed-offset"]
    assert plan["table"]["plants (all runs solved)"] == dict.fromkeys(plan["methods"], 2.0)
    assert set(plan["checks"]) == {"no more exceedances than the rule",
                                   "trailer inside its lane on every plant",
                                   "completes no later than the rule"}
    assert "## Robust planning against the rule" in md
    assert data["meta"]["tyres"] == "linear"
    assert set(data["meta"]["timings_s"]) == {*paper.STAGES, "total"}
    assert not list(out.glob(".paper-partial-*")) and not list(out.glob("*.tmp"))

    before = (out / "fig6_ot_predictions.png").stat().st_mtime_ns
    code = ("import jaxtruck.paper as p; "
            f"r = p.run({str(out)!r}, 'quick', ['prediction_overtake'], log=None); "
            "print(sorted(r.files), r.verdicts[-2]['verdict'])")
    # two one-stage runs, at once (each is mostly compilation on one core): the paper from
    # Python into the same folder, and with the Magic Formula tyre against the linear run
    (tmp_path / "linear.json").write_text(json.dumps(data))
    out2 = tmp_path / "mf"
    logs = [(tmp_path / f"{k}.out", tmp_path / f"{k}.err") for k in ("python", "mf")]
    runs = []
    for cmd, (o, e) in zip(([sys.executable, "-c", code],
                            _cli("paper", "--quick", "--stages", "prediction_overtake",
                                 "--tyres", "mf", "--baseline", str(tmp_path / "linear.json"),
                                 "--out", str(out2))), logs):
        with o.open("w") as fo, e.open("w") as fe:
            runs.append(subprocess.Popen(cmd, stdout=fo, stderr=fe))
    try:
        for r in runs:
            r.wait(timeout=1200)
    finally:
        for r in runs:
            if r.poll() is None:
                r.kill()
    (py_out, py_err), (_, mf_err) = ((o.read_text(), e.read_text()) for o, e in logs)
    assert runs[0].returncode == 0, py_err[-3000:]
    assert "prediction_overtake.npz" in py_out and "not run" in py_out
    assert (out / "fig6_ot_predictions.png").stat().st_mtime_ns > before
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["fig6_ot_predictions.png", "fig6_ot_predictions.pdf", "prediction_overtake.npz",
         "report.md", "report.json"])
    # with the Magic Formula tyre, against the linear run: the report says what changed
    assert runs[1].returncode == 0, mf_err[-3000:]
    mf = json.loads((out2 / "report.json").read_text())
    assert mf["meta"]["tyres"] == "mf" and mf["meta"]["baseline"]["tyres"] == "linear"
    md = (out2 / "report.md").read_text()
    assert "## Against linear.json (linear tyres)" in md and "judged in both runs" in md
    assert (mf["measured"]["prediction_overtake"]
            != data["measured"]["prediction_overtake"])  # the tyre reached the study


def test_a_nan_tail_is_no_oscillation():
    """An envelope cut off at the route's end (NaN after it) does not reverse there: a roll
    rising at 0.05 rad/s, then NaN, has no sign change (reading NaN as 0 made one)."""
    t = np.arange(0.0, 2.0, 0.05)
    env = np.where(t < 1.0, 0.05 * t, np.nan)
    assert int(paper.envelope_oscillations(env[None], 0.05)[0]) == 0
    assert int(paper.envelope_oscillations(np.nan_to_num(env)[None], 0.05)[0]) == 1


def test_report_json_is_strict_and_gives_the_same_verdicts():
    """NaN (a lifted-off grid point, a row that does not apply) is null in report.json, and
    the verdicts recomputed from report.json are the run's."""
    m = _measured()
    m["sensitivity"]["sweep"].update(speeds_kmh=[20.0, 50.0], steer_deg=[8.0],
                                     ratio_x_t_over_y_t=[[0.8], [float("nan")]])
    text = report.render_json(m, {"size": "quick"})
    assert "NaN" not in text
    data = json.loads(text)
    assert data["claims"] == report.verdicts(m) == report.verdicts(data["measured"])
    assert "0.8/n/a" in data["claims"][3]["jaxtruck"]


def test_lateral_offset_on_a_circle():
    """Travel anticlockwise on a circle of 50 m: a point on the 50.5 m circle at the same
    angle lies 0.5 m to the right of the direction of travel, one 1 m ahead on the same
    circle has (to first order) no lateral offset."""
    a = np.linspace(0.0, 1.0, 201)[None]  # (W=1, T)
    x, y = 50 * np.cos(a), 50 * np.sin(a)
    out = paper.lateral_offset((50.5 * np.cos(a))[:, None], (50.5 * np.sin(a))[:, None], x, y)
    np.testing.assert_allclose(out[0, 0, 1:-1], -0.5, atol=1e-4)
    ahead = a + 1.0 / 50
    out = paper.lateral_offset((50 * np.cos(ahead))[:, None], (50 * np.sin(ahead))[:, None],
                               x, y)
    assert np.abs(out[0, 0, 1:-1]).max() < 0.011  # the chord's sagitta, 1^2 / (2 * 50)
