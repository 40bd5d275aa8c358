"""`jaxtruck.configure_host`: XLA_FLAGS for the CPU backend, set before JAX starts it."""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck._host import (
    DEVICES_FLAG,
    EMITTERS_FLAG,
    YNN_FLAG,
    _jaxlib_knows,
    configure_host,
    host_flags,
)
from jaxtruck.uncertainty import parameter_sets, rollout


def test_flags_the_user_set_win():
    mine = f"{DEVICES_FLAG}=3 {YNN_FLAG}=dot {EMITTERS_FLAG}=true"
    assert host_flags(2, flags=mine) == mine
    assert DEVICES_FLAG not in host_flags(1, flags="")  # one device: no count
    assert host_flags(2, ynn_dots=True, fusion_emitters=True,
                      flags="--xla_cpu_enable_fast_math=false") == (
        f"--xla_cpu_enable_fast_math=false {DEVICES_FLAG}=2")


def test_the_earlier_fusion_emitters_are_the_default_where_xla_has_the_switch():
    knows = _jaxlib_knows(EMITTERS_FLAG)
    assert (f"{EMITTERS_FLAG}=false" in host_flags(flags="")) == knows
    assert EMITTERS_FLAG not in host_flags(fusion_emitters=True, flags="")
    with pytest.raises(ValueError, match="devices must be an integer >= 1"):
        host_flags(0, flags="")


def test_flag_detection_reads_this_jaxlib():
    assert _jaxlib_knows(DEVICES_FLAG)
    assert not _jaxlib_knows("--xla_cpu_no_such_flag_in_any_jaxlib")


def test_configure_after_the_backend_started_is_an_error():
    jnp.ones(1).block_until_ready()  # (the backend runs in the test process)
    before = os.environ.get("XLA_FLAGS")
    with pytest.raises(RuntimeError, match="already started"):
        configure_host(2)
    assert os.environ.get("XLA_FLAGS") == before


_CHILD = """
import sys, numpy as np, jax
jax.config.update("jax_enable_x64", True)
import jaxtruck as jt
from jaxtruck.uncertainty import parameter_sets, rollout
flags = jt.configure_host(2)
sc = jt.Scenario(name="r", duration=1.0, speed=50 / 3.6, controller=jt.OpenLoop(
    steer=jt.Ramp(np.radians(8.0), 1.0)), dt_save=0.05)
p = jt.TruckParams.nominal()
ps = parameter_sets(p, ("trailer.m", "trailer.h"), np.array([[3.0e4, 2.0], [4.0e4, 2.3]] * 2))
ens = rollout(jt.TractorSemitrailer(), sc, ps,
              solve=jt.SolveConfig(solver=jt.RK4(), dt0=0.05, fixed_steps=20))
np.savez(sys.argv[1], x=ens.trajectory.x, devices=jax.device_count(), flags=flags)
"""


@pytest.mark.extended
def test_configured_process_gets_its_devices_and_the_same_states(tmp_path):
    """A fresh process that calls `configure_host(2)` first has two devices (and, where this
    jaxlib knows the flags, the YNNPACK and fusion-emitter settings), and its sharded
    ensemble's states equal those of this process, one device, to rounding (and those of a
    process with XLA's defaults: `test_the_cli_settings_change_no_state`)."""
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    out = tmp_path / "child.npz"
    subprocess.run([sys.executable, "-c", _CHILD, str(out)], env=env, check=True, timeout=300)
    child = np.load(out)
    assert int(child["devices"]) == 2
    assert (YNN_FLAG in str(child["flags"])) == _jaxlib_knows(YNN_FLAG)
    assert (EMITTERS_FLAG in str(child["flags"])) == _jaxlib_knows(EMITTERS_FLAG)
    sc = jt.Scenario(name="r", duration=1.0, speed=50 / 3.6, controller=jt.OpenLoop(
        steer=jt.Ramp(np.radians(8.0), 1.0)), dt_save=0.05)
    ps = parameter_sets(jt.TruckParams.nominal(), ("trailer.m", "trailer.h"),
                        jnp.array([[3.0e4, 2.0], [4.0e4, 2.3]] * 2))
    ens = rollout(jt.TractorSemitrailer(), sc, ps, devices=jax.devices()[:1],
                  solve=jt.SolveConfig(solver=jt.RK4(), dt0=0.05, fixed_steps=20))
    x = np.asarray(ens.trajectory.x)
    assert np.all(np.isfinite(x)) and np.abs(x[:, -1, 1]).max() > 1e-3  # it did steer
    np.testing.assert_allclose(child["x"], x, rtol=1e-12, atol=1e-12)


_DEFAULTS_CHILD = """
import sys, numpy as np, jax
jax.config.update("jax_enable_x64", True)
import diffrax, jaxtruck as jt
from jaxtruck.uncertainty import parameter_sets, rollout
sc = jt.Scenario(name="r", duration=1.0, speed=50 / 3.6, controller=jt.OpenLoop(
    steer=jt.Ramp(np.radians(8.0), 1.0)), dt_save=0.05)
p = jt.TruckParams.nominal()
ps = parameter_sets(p, ("trailer.m", "trailer.h"), np.array([[3.0e4, 2.0], [4.0e4, 2.3]]))
x = rollout(jt.TractorSemitrailer(), sc, ps,
            solve=jt.SolveConfig(solver=jt.RK4(), dt0=0.05, fixed_steps=20)).trajectory.x
J = jax.jacfwd(lambda p: jt.simulate(jt.TractorSemitrailer(), sc, p, outputs=False,
               adjoint=diffrax.ForwardMode()).x)(p).trailer.h
np.savez(sys.argv[1], x=x, J=J)
"""


def test_the_cli_settings_change_no_state(tmp_path):
    """The CPU-backend settings of `configure_host` (which the test session uses) change how
    XLA compiles, not what it computes: an ensemble and a forward-mode sensitivity in a process
    with XLA's defaults equal this process's to rounding."""
    assert EMITTERS_FLAG in os.environ.get("XLA_FLAGS", "") or not _jaxlib_knows(EMITTERS_FLAG)
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    out = tmp_path / "defaults.npz"
    subprocess.run([sys.executable, "-c", _DEFAULTS_CHILD, str(out)], env=env, check=True,
                   timeout=300)
    child = np.load(out)
    here = {}
    exec(_DEFAULTS_CHILD.replace("np.savez(sys.argv[1], x=x, J=J)", "here.update(x=x, J=J)"),
         {"here": here})
    assert np.abs(child["J"]).max() > 1e-3  # (the sensitivity is not trivially zero)
    np.testing.assert_allclose(child["x"], here["x"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(child["J"], here["J"], rtol=1e-10,
                               atol=1e-12 * np.abs(here["J"]).max())
