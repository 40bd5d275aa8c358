import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck import ParameterError, TruckParams


def test_nominal_derived_values_match_model_md():
    # docs/model.md §5.8: preloads 31 238 / 50 810 / 114 153 N, kingpin 85 615 N,
    # axle loads 6.4 / 10.4 / 23.3 t, total 40.0 t
    p = TruckParams.nominal()
    F0 = np.asarray(p.static_preloads())
    np.testing.assert_allclose(F0[::2], [31238, 50810, 114153], atol=1.0)
    np.testing.assert_allclose(F0[::2], F0[1::2])
    np.testing.assert_allclose(float(p.kingpin_load()), 85615, atol=1.0)
    loads_t = np.asarray(p.axle_loads()[0]) / 9.81 / 1000
    np.testing.assert_allclose(loads_t, [6.4, 10.4, 23.3], atol=0.05)
    np.testing.assert_allclose(F0.sum(), 40000 * 9.81, rtol=1e-12)


def test_preloads_balance_each_unit_about_the_hitch():
    for p in (TruckParams.nominal(), TruckParams.nominal_five_axles()):
        F0 = np.asarray(p.static_preloads())
        x = np.repeat(np.asarray(p.axles.x), 2)
        unit = np.repeat(p.axles.unit, 2)
        for u, body in ((0, p.tractor), (1, p.trailer)):
            np.testing.assert_allclose((F0 * x)[unit == u].sum(),
                                       float(body.m * p.g * body.x_G), rtol=1e-12)
        np.testing.assert_allclose(F0.sum(), float((p.tractor.m + p.trailer.m) * p.g),
                                   rtol=1e-12)


def test_derived_values_follow_perturbed_leaves():
    p = TruckParams.nominal()
    F_K = jax.vmap(lambda m: p.set("trailer.m", m).kingpin_load())(jnp.array([30e3, 32e3]))
    assert F_K[0] < F_K[1]
    dFK = jax.grad(lambda m: p.set("trailer.m", m).kingpin_load())(32e3)
    np.testing.assert_allclose(float(dFK), 9.81 * (1 - 5.6 / 7.7), rtol=1e-12)


BAD = [
    ("trailer.m", 0.0, "kg"), ("tractor.m", -1.0, "kg"), ("trailer.Ixx", 0.0, "kg m^2"),
    ("tractor.Izz", -5.0, "kg m^2"), ("axles.front.k", 0.0, "N/m"),
    ("axles.trailer.C_alpha", -1.0, "N/rad"), ("axles.drive.C_kappa", 0.0, "N"),
    ("axles.front.b", 0.0, "m"), ("axles.trailer.sigma", 0.0, "m"),
    ("axles.drive.c", -1.0, "N s/m"), ("g", 0.0, "m/s^2"), ("trailer.h", float("nan"), "m"),
    ("axles.front.x", float("inf"), "m"), ("tractor.Ixz", float("nan"), "kg m^2"),
]


@pytest.mark.parametrize("name,value,unit", BAD)
def test_bad_parameter_is_rejected_with_name_and_unit(name, value, unit):
    with pytest.raises(ParameterError) as e:
        TruckParams.nominal().update({name: value})
    assert name in str(e.value) and f"[{unit}]" in str(e.value)


@pytest.mark.parametrize("name", ["axles.front.c", "tractor.Ixz", "fifth_wheel.c5", "c1", "c2",
                                  "trailer.cdA", "axles.trailer.k_arb"])
def test_physical_zeros_are_accepted(name):
    TruckParams.nominal().update({name: 0.0})


def test_signed_positions_are_accepted():
    TruckParams.nominal().update({"axles.drive.x": -1.0, "trailer.x_G": -6.0})


@pytest.mark.parametrize("overrides,needle", [
    ({"axles.front.x": -0.1}, "cannot carry the load"),  # both tractor axles behind the hitch
    ({"trailer.x_G": -8.0}, "kingpin load"),  # trailer CoG behind its axles
    ({"axles.front.x": -1.0}, "ahead of its rear"),
])
def test_impossible_axle_layout_is_rejected(overrides, needle):
    with pytest.raises(ParameterError, match=needle):
        TruckParams.nominal().update(overrides)


def test_inertia_tensor_must_be_positive_definite():
    with pytest.raises(ParameterError, match="tractor.Ixz"):
        TruckParams.nominal().update({"tractor.Ixz": 2e4})


def test_dotted_names_get_set_and_alias():
    p = TruckParams.nominal()
    assert float(p.get("axles.trailer.C_alpha")) == 3.3e5
    q = p.set("axles.C_alpha[2]", 3.5e5)
    assert float(q.get("axles.trailer.C_alpha")) == 3.5e5
    assert float(p.get("axles.trailer.C_alpha")) == 3.3e5  # immutable
    assert p.unit_of("trailer.Izz") == "kg m^2"
    q = p.update(["trailer.m=35000", "fifth_wheel.k5=3e6"])
    assert float(q.trailer.m) == 35000 and float(q.fifth_wheel.k5) == 3e6
    for bad in ("trailer.mass", "axles.rear.x", "axles.x[7]", "nothing"):
        with pytest.raises(ParameterError, match="unknown|out of range"):
            p.get(bad)
    with pytest.raises(ParameterError, match="not a number"):
        p.update(["trailer.m=heavy"])
    names = p.leaf_names()
    assert len(names) == len(set(names)) == 6 + 2 * 13 + 2 + 3 * 9
    for name in names:
        p.get(name)


def test_toml_round_trip(tmp_path):
    for p in (TruckParams.nominal().set("trailer.m", 31234.5),
              TruckParams.nominal_five_axles()):
        path = jt.save_params(p, tmp_path / "p.toml")
        q = jt.load_params(path)
        assert q.axles.names == p.axles.names and q.axles.unit == p.axles.unit
        for a, b in zip(jax.tree_util.tree_leaves(p), jax.tree_util.tree_leaves(q)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-11)


def test_partial_toml_falls_back_to_nominal_and_rejects_unknown_keys():
    p = jt.params_from_toml("[trailer]\nm = 30000.0\n")
    assert float(p.trailer.m) == 30000 and float(p.tractor.m) == 8000
    with pytest.raises(ParameterError, match="unknown key trailer.mass"):
        jt.params_from_toml("[trailer]\nmass = 30000.0\n")
    with pytest.raises(ParameterError, match="must be a number"):
        jt.params_from_toml('[trailer]\nm = "heavy"\n')
    with pytest.raises(ParameterError, match="missing"):
        jt.params_from_toml('[[axles]]\nname = "front"\n')


def test_structure_is_static_and_layout_changes_state_size():
    p5 = TruckParams.nominal_five_axles().validate()
    assert len(jt.state_names(p5.axles)) == 28
    assert jt.state_names(TruckParams.nominal().axles) == jt.STATE_NAMES
    with pytest.raises(ParameterError):
        dataclasses.replace(p5.axles, names=("a", "a", "b", "c", "d"))


# ------------------------------------------------------------------ physical and typical ranges
def _ranges_table() -> str:
    """The table of docs/model.md's "Parameter ranges", made from `RANGES`."""
    from jaxtruck.model import RANGES

    p, scalars = jt.TruckParams.nominal(), ("g", "rho", "h_H", "c1", "c2", "mu")
    rows = ["| parameter | unit | physical range (error outside) | typical range (warning "
            "outside) |", "|---|---|---|---|"]
    for name, r in RANGES.items():
        if name.startswith("axles."):
            label, probe = f"axles.<group>.{name[6:]}", f"axles.front.{name[6:]}"
        elif "." in name or name in scalars:
            label, probe = name, name
        else:
            label, probe = f"tractor.{name}, trailer.{name}", f"trailer.{name}"
        rows.append(f"| `{label}` | {p.unit_of(probe)} | {r.low:g} to {r.high:g} | "
                    f"{r.typical_low:g} to {r.typical_high:g} |")
    return "\n".join(rows)


def test_the_documented_ranges_are_the_code_s():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "model.md").read_text()
    assert _ranges_table() in text, "docs/model.md's range table is stale:\n" + _ranges_table()


def test_every_parameter_has_a_range_and_the_nominal_sets_are_typical():
    """Every leaf of both shipped layouts has a range, and every nominal value lies inside
    its typical range (validating the nominal sets warns about nothing)."""
    import warnings

    from jaxtruck.model import range_of

    for p in (jt.TruckParams.nominal(), jt.TruckParams.nominal_five_axles()):
        for name in p.leaf_names():
            r = range_of(name)
            assert r is not None, name
            assert r.low <= r.typical_low <= float(p.get(name)) <= r.typical_high <= r.high, name
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            jt.TruckParams.nominal_five_axles().update(["trailer.m=32000"])


@pytest.mark.parametrize("setting, words", [
    ("trailer.h=195", ["trailer.h = 195 [m]", "physical range 0 to 5 [m]"]),
    ("trailer.m=1e12", ["trailer.m = 1e+12 [kg]", "200000"]),
    ("axles.trailer.b=20", ["axles.trailer.b = 20 [m]"]),
    ("axles.trailer.x=0.5", ["axles.trailer.x = 0.5 [m]", "behind the hitch", "trailer.x_G"]),
])
def test_values_outside_the_physical_range_are_errors_and_invalid_samples(setting, words):
    with pytest.raises(ParameterError) as e:
        jt.TruckParams.nominal().update([setting])
    assert all(w in str(e.value) for w in words), str(e.value)
    name, value = setting.split("=")
    p = jt.TruckParams.nominal().set(name, float(value))  # unvalidated, as a sample would be
    assert not bool(p.is_valid())


def test_a_typical_range_warning_names_the_value_and_its_unit():
    from jaxtruck.model import ParameterWarning

    with pytest.warns(ParameterWarning, match=r"trailer\.m = 32 \[kg\] is outside the typical "
                                              r"range 1000 to 50000 \[kg\]"):
        jt.TruckParams.nominal().update(["trailer.m=32"])


def test_a_name_given_twice_is_an_error():
    with pytest.raises(ParameterError, match="trailer.m twice"):
        jt.TruckParams.nominal().update(["trailer.m=30000", "trailer.m =31000"])


def test_the_toml_tags_a_changed_value_as_set_and_keeps_the_source_of_the_rest():
    text = jt.params_to_toml(jt.TruckParams.nominal().update(["trailer.m=35000"]))
    lines = {ln.split(" = ")[0]: ln for ln in text.splitlines() if " = " in ln}
    assert text.count("(set; nominal 32000.0)") == 1 and "(set" not in lines["h"]
    assert "(S)" in lines["Izz"] or "(C)" in lines["Izz"]
    assert jt.params_from_toml(text).trailer.m == 35000
