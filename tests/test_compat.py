"""The forms of 0.9 that still work for one minor version, each with a DeprecationWarning: the
flat module paths, a few names that moved, and solver keywords in place of `SolveConfig`."""

import importlib
import re
import sys

import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck import uncertainty


def _fresh(name):
    sys.modules.pop(name, None)
    with pytest.warns(DeprecationWarning, match=f"{name} is deprecated"):
        return importlib.import_module(name)


@pytest.mark.parametrize("old, name, new", [
    ("jaxtruck.ensemble", "rollout", uncertainty.rollout),
    ("jaxtruck.ensemble", "make_protocol", uncertainty.make_protocol),
    ("jaxtruck.sensitivity", "PAPER_PARAMETERS", jt.PAPER_PARAMETERS),
    ("jaxtruck.warning", "Limits", jt.safety.Limits),
    ("jaxtruck.adaptation", "WARN_LAYOUT", jt.io.WARN.text()),
    ("jaxtruck.params", "TruckParams", jt.TruckParams),
    ("jaxtruck.report", "verdicts", jt.paper.verdicts),
    ("jaxtruck.host", "configure_host", jt.configure_host),
])
def test_old_module_paths_give_the_same_objects(old, name, new):
    module = _fresh(old)
    assert getattr(module, name) == new
    with pytest.raises(AttributeError, match="moved to"):
        getattr(module, "no_such_name")


def test_importing_the_old_simulate_module_keeps_the_function():
    _fresh("jaxtruck.simulate")
    from jaxtruck.simulate import Trajectory

    assert Trajectory is jt.Trajectory and callable(jt.simulate)
    assert jt.simulate.__name__ == "simulate"


def test_moved_names_warn_and_keep_their_values():
    with pytest.warns(DeprecationWarning, match="jaxtruck.model.ROLL_LIMIT_DEG"):
        assert jt.paper.ROLL_LIMIT_DEG == 4.0
    _fresh("jaxtruck.params")
    with pytest.warns(DeprecationWarning, match="PAPER_PARAMETERS"):
        assert sys.modules["jaxtruck.params"].PAPER_VALUES == frozenset(jt.PAPER_PARAMETERS)
    with pytest.warns(DeprecationWarning, match="jaxtruck.io.eps_prefix"):
        import jaxtruck.plotting as pl

        assert pl.eps_prefix(0.05) == "eps0.05_"


def test_solver_keywords_still_work_and_give_the_same_result():
    sc = jt.ramp_steer(duration=0.5, dt_save=0.05)
    ps = uncertainty.parameter_sets(jt.TruckParams.nominal(), ("trailer.m",),
                                    np.array([[30e3], [34e3]]))
    new = uncertainty.rollout(jt.TractorSemitrailer(), sc, ps,
                              solve=jt.SolveConfig(rtol=1e-8, atol=1e-10))
    with pytest.warns(DeprecationWarning, match="solve=SolveConfig"):
        old = uncertainty.rollout(jt.TractorSemitrailer(), sc, ps, rtol=1e-8, atol=1e-10)
    np.testing.assert_array_equal(np.asarray(old.trajectory.x), np.asarray(new.trajectory.x))
    with pytest.raises(jt.InputError, match="unknown solver keyword tolerance"):
        uncertainty.rollout(jt.TractorSemitrailer(), sc, ps, tolerance=1e-3)


def test_solve_config_checks_its_fields():
    for kw, words in [({"rtol": -1.0}, "rtol = -1.0 [-] must be"), ({"dt0": 0.0}, "dt0 = 0.0 [s]"),
                      ({"max_steps": 0}, "max_steps = 0"),
                      ({"fixed_steps": 10}, "fixed_steps needs solver=RK4()")]:
        with pytest.raises(jt.InputError, match=re.escape(words)):
            jt.SolveConfig(**kw)
    with pytest.raises(jt.InputError, match="no field tol"):
        jt.SolveConfig().replace(tol=1.0)
    assert jt.SolveConfig(rtol=1e-3).replace(atol=1e-4).rtol == 1e-3
