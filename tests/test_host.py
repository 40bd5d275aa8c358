"""`jaxtruck.configure_host`: XLA_FLAGS for the CPU backend, set before JAX starts it."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import child_process, host_case
from jaxtruck._host import (
    DEVICES_FLAG,
    EMITTERS_FLAG,
    EXTRA_FLAG,
    FUSED_LOOP_BYTES,
    FUSED_LOOPS_OPTION,
    MOF_OPTION,
    YNN_FLAG,
    _jaxlib_knows,
    configure_host,
    host_flags,
)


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


def test_multi_output_fusion_only_when_asked_and_the_users_options_win():
    assert EXTRA_FLAG not in host_flags(flags="")
    on = host_flags(multi_output_fusion=True, flags="")
    assert (f"{EXTRA_FLAG}={MOF_OPTION}" in on) == _jaxlib_knows(MOF_OPTION)
    mine = f"{EXTRA_FLAG}=xla_cpu_some_option"
    assert host_flags(multi_output_fusion=True, flags=mine).count(EXTRA_FLAG) == 1


def test_fused_loops_only_when_asked_share_the_extra_options_flag():
    assert FUSED_LOOPS_OPTION not in host_flags(multi_output_fusion=True, flags="")
    both = host_flags(multi_output_fusion=True, fused_loops=True, flags="")
    if _jaxlib_knows(FUSED_LOOPS_OPTION) and _jaxlib_knows(MOF_OPTION):
        assert both.count(EXTRA_FLAG) == 1  # XLA reads the flag once: one list of options
        assert f"{EXTRA_FLAG}={MOF_OPTION},{FUSED_LOOPS_OPTION}=" in both
    mine = f"{EXTRA_FLAG}=xla_cpu_some_option"
    assert host_flags(fused_loops=True, flags=mine).count(EXTRA_FLAG) == 1
    assert FUSED_LOOPS_OPTION not in host_flags(fused_loops=True, flags=mine)  # the user's win


def test_flag_detection_reads_this_jaxlib():
    assert _jaxlib_knows(DEVICES_FLAG)
    assert not _jaxlib_knows("--xla_cpu_no_such_flag_in_any_jaxlib")


def test_configure_after_the_backend_started_is_an_error():
    jnp.ones(1).block_until_ready()  # (the backend runs in the test process)
    before = os.environ.get("XLA_FLAGS")
    with pytest.raises(RuntimeError, match="already started"):
        configure_host(2)
    assert os.environ.get("XLA_FLAGS") == before


@pytest.mark.extended
def test_configured_process_gets_its_devices_and_the_same_states(tmp_path):
    """A fresh process that calls `configure_host(2)` first has two devices (and, where this
    jaxlib knows the flags, the YNNPACK and fusion-emitter settings), and its sharded
    ensemble's states equal those of this process, one device, to rounding (and those of a
    process with XLA's defaults: `test_the_cli_settings_change_no_state`)."""
    child = child_process(
        "import jaxtruck as jt\nflags = jt.configure_host(2)\nfrom helpers import host_case\n"
        "save(**host_case(repeat=2), devices=jax.device_count(), flags=flags)",
        tmp_path / "child.npz")
    assert int(child["devices"]) == 2
    assert (YNN_FLAG in str(child["flags"])) == _jaxlib_knows(YNN_FLAG)
    assert (EMITTERS_FLAG in str(child["flags"])) == _jaxlib_knows(EMITTERS_FLAG)
    x = host_case(repeat=2, devices=jax.devices()[:1])["x"]
    assert np.all(np.isfinite(x)) and np.abs(x[:, -1, 1]).max() > 1e-3  # it did steer
    np.testing.assert_allclose(child["x"], x, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("flags", [
    "", pytest.param(f"{EXTRA_FLAG}={MOF_OPTION}", marks=pytest.mark.extended),
    host_flags(flags=f"{EXTRA_FLAG}={FUSED_LOOPS_OPTION}={FUSED_LOOP_BYTES}")],
    ids=["XLA's defaults", "multi-output fusion", "fused loops"])
def test_the_cli_settings_change_no_state(tmp_path, flags):
    """The CPU-backend settings of `configure_host` (which the test session uses), its
    multi-output fusion and its fused loops change how XLA compiles, not what it computes:
    an ensemble and a forward-mode sensitivity in a process with XLA's defaults (or with
    multi-output fusion, or with the fused loops, where the ensemble's RK4 scan is one
    kernel) equal this process's to rounding."""
    assert EMITTERS_FLAG in os.environ.get("XLA_FLAGS", "") or not _jaxlib_knows(EMITTERS_FLAG)
    for option in (MOF_OPTION, FUSED_LOOPS_OPTION):
        if option in flags and not _jaxlib_knows(option):
            pytest.skip(f"this jaxlib has no {option}")
    child = child_process("from helpers import host_case, hoisted_loop\n"
                          "save(**host_case(sensitivity=True), hoisted=hoisted_loop())",
                          tmp_path / "child.npz", env_flags=flags)
    assert bool(child["hoisted"]) == (FUSED_LOOPS_OPTION in flags)
    here = host_case(sensitivity=True)
    assert np.abs(child["J"]).max() > 1e-3  # (the sensitivity is not trivially zero)
    np.testing.assert_allclose(child["x"], here["x"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(child["J"], here["J"], rtol=1e-10,
                               atol=1e-12 * np.abs(here["J"]).max())
