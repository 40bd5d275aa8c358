"""Leaving the model's regime is an outcome of a run: wheel lift-off per tyre station (checked
against the saved normal loads and by mirror symmetry), low speed and reversing, the same in
a single run (from its outputs) and in an ensemble (from `regime_flags`)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck.model import I_VX
from jaxtruck.sim import REGIME_EXITS, Ramp, ramp_steer, regime_exits, trajectory_columns
from jaxtruck.uncertainty import Uniform, rollout


P = jt.TruckParams.nominal()
STATIONS = P.axles.station_names()
TRUCK = jt.TractorSemitrailer()


def _mirrored(scenario):
    flip = lambda s: eqx.tree_at(lambda r: r.value, s, -s.value) if isinstance(s, Ramp) else s
    return jax.tree.map(flip, scenario, is_leaf=lambda s: isinstance(s, Ramp))


@pytest.fixture(scope="module")
def ramp():
    """The paper's ramp steer (left) and its mirror image (right)."""
    return [jt.simulate(TRUCK, s, P) for s in (ramp_steer(), _mirrored(ramp_steer()))]


def test_lift_off_is_when_the_saved_normal_load_first_reaches_zero(ramp):
    traj = ramp[0]
    cols = trajectory_columns(traj, P)
    exits = regime_exits(traj, P)
    lift = np.asarray(exits.lift_off)
    for i, name in enumerate(STATIONS):
        zero = np.flatnonzero(cols[f"Fz_{name}"] <= 0.0)
        expected = cols["t"][zero[0]] if zero.size else np.inf
        assert lift[i] == expected, name
    # the drive axle's inner (left) wheel lifts near the end of the ramp, nothing else does
    assert 4.7 < lift[STATIONS.index("drive_L")] < 4.95
    assert np.isinf(np.delete(lift, STATIONS.index("drive_L"))).all()
    # ... while the tractor's LTR is still below 1: LTR is no lift-off indicator
    k = np.searchsorted(cols["t"], lift[STATIONS.index("drive_L")])
    assert 0.9 < cols["LTR_t"][k] < 0.995
    assert int(exits.code) == 1 and np.isinf(exits.low_speed) and np.isinf(exits.reversing)
    assert exits.describe(P) == [f"wheel lift-off: drive_L from {lift[2]:.2f} s"]
    assert np.array_equal(np.asarray(traj.exits.lift_off), lift)  # the property, same


def test_mirrored_steering_lifts_the_mirrored_wheel_at_the_same_time(ramp):
    left, right = (np.asarray(regime_exits(t, P).lift_off) for t in ramp)
    pairs = [(STATIONS.index(f"{g}_L"), STATIONS.index(f"{g}_R")) for g in P.axles.names]
    for i_l, i_r in pairs:
        assert left[i_l] == pytest.approx(right[i_r], abs=0.011)  # one save step
        assert left[i_r] == right[i_l] == np.inf


def test_gentle_steering_stays_in_the_regime():
    traj = jt.simulate(TRUCK, ramp_steer(delta_final_deg=2.0), P)
    exits = regime_exits(traj, P)
    assert int(exits.code) == 0 and exits.describe(P) == []


def test_low_speed_and_reversing_are_flagged_from_the_start():
    slow = eqx.tree_at(lambda s: s.speed, ramp_steer(delta_final_deg=2.0), jnp.asarray(0.5))
    back = eqx.tree_at(lambda s: s.speed, slow, jnp.asarray(-2.0))
    e_slow = regime_exits(jt.simulate(TRUCK, slow, P), P)
    e_back = regime_exits(jt.simulate(TRUCK, back, P), P)
    assert float(e_slow.low_speed) == 0.0 and np.isinf(e_slow.reversing)
    assert float(e_back.reversing) == 0.0 and int(e_back.code) & 4
    assert REGIME_EXITS[2] == "reversing"


def test_an_ensemble_flags_each_sample_like_its_single_run(ramp):
    """Without outputs the ensemble computes the flags from `regime_flags`; sample 0 is the
    nominal truck, whose single run (outputs) says drive_L from 4.8x s. A lower trailer CoG
    and a gentler truck stay on their wheels longer or entirely."""
    dist = Uniform.relative(P, ["trailer.h"], 0.3)
    values = jnp.array([[1.95], [1.4], [2.4]])
    ens = rollout(TRUCK, ramp_steer(), jax.vmap(dist.params_of)(values))
    assert ens.success.all()
    lift = np.asarray(ens.exits.lift_off)
    assert lift[0] == pytest.approx(np.asarray(regime_exits(ramp[0], P).lift_off), abs=1e-12)
    drive_l = STATIONS.index("drive_L")
    assert lift[2, drive_l] < lift[0, drive_l]  # a higher CoG lifts earlier
    assert lift[1, drive_l] > lift[0, drive_l]  # a lower one later (or never: inf)
    rolled = np.isfinite(np.asarray(ens.exits.rollover)).any(-1)
    assert list(ens.regime) == [(1 if np.isfinite(r).any() else 0) + 8 * o
                                for r, o in zip(lift, rolled)]
    assert list(ens.lifted) == [True, bool(np.isfinite(lift[1]).any()), True]
    assert (ens.in_regime == ~ens.lifted).all()


def test_a_fixed_step_solve_records_what_the_saved_states_give():
    """With fixed steps, every step saved, the outputs, the input rates and (without
    outputs) the regime flags are observed inside the step loop; they must equal what the
    saved states give after."""
    solve = jt.SolveConfig(solver=jt.RK4(), dt0=0.02, fixed_steps=250)
    sc, ts = ramp_steer(), jnp.linspace(0.0, 5.0, 251)  # every step
    full = jt.simulate(TRUCK, sc, P, solve=solve, ts=ts)
    after = jax.jit(jax.vmap(lambda x, u: TRUCK.outputs(x, u, P)))(full.x, full.u)
    for got, want in zip(jax.tree.leaves(full.outputs), jax.tree.leaves(after)):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    system = jt.sim.ClosedLoop(TRUCK, sc.controller, full.x.shape[-1])
    y = jnp.concatenate([full.x, full.z], -1)
    u_of = lambda t, y: system.inputs(t, y, P)
    rate = jax.jit(jax.vmap(lambda t, y: jax.jvp(
        u_of, (t, y), (jnp.ones_like(t), system.field(t, y, P)))[1]))(ts, y)
    np.testing.assert_allclose(full.u_rate, rate, rtol=1e-9, atol=1e-12)
    bare = jt.simulate(TRUCK, sc, P, solve=solve, ts=ts, outputs=False)
    assert bare.regime is not None
    lift, low = jax.jit(jax.vmap(TRUCK.regime_flags, in_axes=(0, 0, None)))(bare.x, bare.u, P)
    t, x = np.asarray(ts), np.asarray(bare.x)
    lifted = np.asarray(lift)
    want = np.array([t[np.flatnonzero(lifted[:, i])[0]] if lifted[:, i].any() else np.inf
                     for i in range(len(STATIONS))])
    np.testing.assert_array_equal(np.asarray(bare.exits.lift_off), want)
    assert np.isfinite(want).any()  # the ramp lifts a wheel: the check has something to see
    assert bool(np.asarray(low).any()) == np.isfinite(float(bare.regime.low_speed))
    assert np.isinf(float(bare.regime.reversing)) and (x[:, I_VX] > 0).all()
    np.testing.assert_array_equal(np.asarray(regime_exits(bare, P, TRUCK).lift_off), want)
    # with fewer saves than steps (as with the stages as a loop, or the scalar form) nothing
    # is observed in the step: the flags come after, at the saved states
    sparse = jt.simulate(TRUCK, sc, P, solve=solve, ts=ts[::2], outputs=False)
    assert sparse.regime is None
    later = eqx.filter_jit(regime_exits)(sparse, P, TRUCK)
    np.testing.assert_array_equal(np.asarray(later.lift_off),
                                  np.ceil(want / 0.04 - 1e-9) * 0.04)
