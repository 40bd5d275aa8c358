"""Scenarios users change and bring: settings with units and ranges, roads that must not come
back on themselves, routes through x, y points (a natural cubic spline), route CSVs and
scenario files."""

import math

import jax
import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck.io import load_route, load_scenario, scenario_from
from jaxtruck.sim import LEAD, SCENARIOS, TAIL, Path, ScenarioError


def test_every_named_scenario_builds_from_its_defaults_and_records_them():
    for name, spec in SCENARIOS.items():
        sc = spec()
        assert sc.name == name and dict(sc.settings) == spec.defaults()
        assert (sc.path is not None) == spec.closed_loop
        assert sc.duration == spec.defaults()["duration"]


def test_settings_change_the_scenario_as_their_meaning_says():
    ic = jt.increasing_curve(speed_kmh=60.0, clothoid_length=150.0, arc_length=40.0)
    assert float(ic.speed) == pytest.approx(60.0 / 3.6)
    assert dict(ic.settings)["speed_kmh"] == 60.0
    # the road: lead, 30 m straight, the clothoid, the arc, the tail
    assert ic.path.length == pytest.approx(LEAD + 30.0 + 150.0 + 40.0 + TAIL, abs=1e-9)
    k = np.asarray(ic.path.curvature)
    assert k.max() == pytest.approx(1 / 35.0, rel=1e-12) and k.min() == 0.0
    ot = jt.overtake(lane_offset=-3.0)  # to the right and back
    y = np.asarray(ot.path.y)
    assert y.min() == pytest.approx(-3.0, abs=0.01) and abs(y[-1]) < 0.01


def test_the_identification_ramp_is_the_ramp_steer_at_its_settings():
    from jaxtruck.estimation import manoeuvre

    sc = manoeuvre("ramp-steer")
    assert sc.name == "ramp-steer" and dict(sc.settings)["delta_final_deg"] == 4.0
    assert float(sc.speed) == pytest.approx(60 / 3.6)
    assert float(sc.controller.steer.value) == pytest.approx(math.radians(4.0), rel=1e-15)


@pytest.mark.parametrize("settings, words", [
    ({"speed": 60.0}, ["no setting 'speed'", "speed_kmh [km/h]"]),
    ({"speed_kmh": -5.0}, ["speed_kmh = -5 [km/h] must be"]),
    ({"speed_kmh": 2.0}, ["speed_kmh = 2 [km/h]", ">= 3.6"]),
    ({"radius": 5.0}, ["radius = 5 [m]", ">= 15"]),
    ({"duration": float("nan")}, ["duration", "[s]", "not finite"]),
    ({"lane_width": "wide"}, ["lane_width must be a number [m]"]),
    ({"arc_length": 300.0}, ["comes back within", "of itself"]),
])
def test_bad_settings_name_the_setting_and_its_unit(settings, words):
    with pytest.raises(ScenarioError) as e:
        jt.get_scenario("increasing-curve", **settings)
    assert all(w in str(e.value) for w in words), str(e.value)
    assert "\n" not in str(e.value)


def test_unknown_scenario_suggests_the_closest():
    with pytest.raises(ScenarioError, match="did you mean ramp-steer"):
        jt.get_scenario("ramp")


# ------------------------------------------------------------------ routes through points
def test_a_path_through_points_of_a_circle_has_its_radius_and_length():
    r, a = 50.0, np.linspace(0.0, np.pi, 40)  # half a circle, anticlockwise
    path, heading = Path.from_points(r * np.sin(a), r * (1 - np.cos(a)), lead=10.0, tail=10.0)
    assert heading == pytest.approx(0.0, abs=0.03)  # a natural spline's end tangent
    s, k = np.asarray(path.s), np.asarray(path.curvature)
    middle = (s > 10.0 + 0.2 * np.pi * r) & (s < 10.0 + 0.8 * np.pi * r)
    np.testing.assert_allclose(k[middle], 1 / r, rtol=1e-3)  # natural ends: 0 at the points
    assert path.length - 20.0 == pytest.approx(np.pi * r, rel=1e-4)
    x, y = (np.asarray(v) for v in path.position(s[middle]))
    np.testing.assert_allclose(np.hypot(x, y - r), r, atol=2e-3)


def test_the_points_of_a_road_give_that_road_back():
    """A spline through the increasing curve's points every 5 m lies within 2 mm of it, and
    its curvature along the clothoid within 1 % of the arc's (1/35 1/m) of the road's (the
    spline's curvature is zero at its ends, so the arc's last metres are left out)."""
    ic = jt.increasing_curve().path
    s0 = np.asarray(ic.s)
    keep = (s0 >= LEAD) & (s0 <= ic.length - TAIL)
    xs, ys = np.asarray(ic.x)[keep][::20], np.asarray(ic.y)[keep][::20]
    path, _ = Path.from_points(xs, ys, lead=LEAD, tail=TAIL)
    inner = (np.asarray(path.s) > LEAD + 15) & (np.asarray(path.s) < path.length - TAIL - 15)
    px, py = np.asarray(path.x)[inner], np.asarray(path.y)[inner]
    _, offset = (np.asarray(v) for v in jax.vmap(ic.project)(px, py))
    assert np.abs(offset).max() < 2e-3
    s_ic, _ = jax.vmap(ic.project)(px, py)
    clothoid = (np.asarray(s_ic) > LEAD + 40) & (np.asarray(s_ic) < LEAD + 230)
    k_ic = np.asarray(jax.vmap(ic.curvature_at)(s_ic))[clothoid]
    assert np.abs(np.asarray(path.curvature)[inner][clothoid] - k_ic).max() < 0.01 / 35.0


@pytest.mark.parametrize("x, y, words", [
    ([0.0, 10.0, 10.0], [0.0, 0.0, 0.0], ["points 2 and 3 are 0 m apart"]),
    ([0.0, 10.0, np.nan], [0.0, 0.0, 1.0], ["point 3 is not finite"]),
    ([0.0], [0.0], ["length >= 2"]),
    ([0.0, 10.0, 10.0, 0.0], [0.0, 0.0, 3.0, 3.0], ["radius of", "at least 8 m"]),
    (50 * np.cos(np.linspace(0, 2.2 * np.pi, 60)), 50 * np.sin(np.linspace(0, 2.2 * np.pi, 60)),
     ["comes back within"]),
])
def test_points_that_make_no_road_are_refused_with_one_line(x, y, words):
    with pytest.raises(ScenarioError) as e:
        Path.from_points(x, y)
    assert all(w in str(e.value) for w in words), str(e.value)


def test_a_route_starts_at_its_first_point_heading_along_it_and_follows_it():
    """A 200 m straight route at 30 deg from (100, 50): the truck starts on it, heading along
    it, and stays on it (states are invariant to where and which way the road lies)."""
    h = math.radians(30.0)
    d = np.linspace(0.0, 200.0, 11)
    sc = jt.route(100 + d * math.cos(h), 50 + d * math.sin(h), speed_kmh=36.0, duration=4.0)
    assert sc.start == pytest.approx((100.0, 50.0, h))
    p = jt.TruckParams.nominal()
    x0 = np.asarray(sc.initial_state(p))
    assert x0[14] == pytest.approx(h) and x0[17] == pytest.approx(h)
    assert x0[2] == pytest.approx(100 + 1.9 * math.cos(h)) and x0[3] == pytest.approx(
        50 + 1.9 * math.sin(h))
    tr = jt.simulate(jt.TractorSemitrailer(), sc, p)
    assert bool(tr.success)
    assert np.abs(np.asarray(tr.path.lateral)).max() < 1e-6
    np.testing.assert_allclose(np.asarray(tr.state("yaw_t")), h, atol=1e-9)


def test_route_csv_and_scenario_files(tmp_path):
    csv = tmp_path / "road.csv"
    d = np.linspace(0.0, 150.0, 16)
    csv.write_text("# a straight road\nx [m],y [m]\n" + "".join(f"{v},{0.0}\n" for v in d))
    x, y = load_route(csv)
    np.testing.assert_array_equal(x, d)
    sc = scenario_from(str(csv), speed_kmh=40.0)
    assert sc.name == "road" and dict(sc.settings)["speed_kmh"] == 40.0
    toml = tmp_path / "ic60.toml"
    toml.write_text('scenario = "increasing-curve"\n[settings]\nspeed_kmh = 60.0\n')
    assert dict(load_scenario(toml).settings)["speed_kmh"] == 60.0
    (tmp_path / "r.toml").write_text('scenario = "route"\nroute = "road.csv"\n[settings]\n'
                                     'duration = 3.0\n')
    assert load_scenario(tmp_path / "r.toml").duration == 3.0
    for text, words in [("x [km],y [km]\n0,0\n1,0\n", "metres"), ("0,0\n1\n", "two columns"),
                        ("0,0\n", "at least 2 points"), ("0,a\n1,2\n", "not two numbers")]:
        csv.write_text(text)
        with pytest.raises(ScenarioError, match=words):
            load_route(csv)
    toml.write_text('scenario = "increasing-curve"\nspeed = 3\n')
    with pytest.raises(ScenarioError, match="unknown key 'speed'"):
        load_scenario(toml)
