"""Speed adaptation from the ensemble's predictions, and its evaluation against true plants
the supervisor does not know (the paper's section V-B-1, its Fig 7).

**The loop** (`adapt`): the true vehicle runs the scenario's path follower with a speed limit
(`controllers.SpeedLimited`). Every `interval` seconds (1 s) the supervisor predicts the next
`horizon` (5 s) from the vehicle's current state with the nominal model and N sampled models, in
closed loop under the current plan (the current speed-limit command), and takes S, the worst
indicator ratio (`warning.severity`) over the models, the horizon and the chosen `indicators`.
The law:

- S > `target` (0.9): lower the limit to v_now sqrt(target / S) (at least `min_speed`, at most
  v_now, the current target speed), and start the limit state at v_now, so that the target
  speed does not rise again before the next decision. The square root is the steady-state
  scaling of roll, load transfer and path-tracking error with the lateral acceleration
  v^2 kappa; it is a one-step estimate, and the next decision corrects it (receding horizon).
- S < `release` (0.75) while a limit is set: raise the limit by at most `raise_step` (1 m/s)
  per decision, and not beyond v_now sqrt(target / S); near the plan's top speed the limit is
  lifted.
- otherwise: hold.

Every decision's predictions are one vmapped batch, and the whole run (decisions, predictions
and the vehicle between them) is one `jax.lax.scan`, vmapped over the true plants and split
over the devices: compiled JAX, no Python loop per step. With `enabled=False` the same loop only
warns and never changes the plan.

**Evaluation** (`evaluate`): true plants drawn from the distribution (not known to the
supervisor, whose models are other draws), each run without adaptation (the scenario as it
is) and with it; `Evaluation.table()` compares peak roll, limit exceedances, roll oscillation,
lane departures and time lost, `Evaluation.checks()` the acceptance checks. A run with
adaptation "completes the scenario" when its path arc length reaches the one the same plant
reached without adaptation at the scenario's end; its metrics are taken up to that instant.

Choices (documented here): the rollover function (`warning.ROLLOVER`, roll and LTR) is the
default; the lane-departure function (`warning.LANE_DEPARTURE`) is chosen with `indicators`.
On the increasing curve the semitrailer's rear corner sweeps about 0.9 m outside a 3.5 m lane
at the 35 m radius at any speed (low-speed off-tracking: road and vehicle geometry, which a
lower speed makes worse), so the lane indicator does not act there by default. The
predictions run at rtol 1e-4, atol 1e-6 (`SpeedAdaptation.rtol`, `atol`): on the increasing
curve the limit commands agreed with those at 1e-6 / 1e-8 to 2e-4 m/s, at 60 % of the cost
(`benchmarks/bench_adaptation.py`).
"""

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec

from .._core import as_float as _f, is_concrete as _concrete
from .._errors import InputError
from ..model import ParameterError, TractorSemitrailer, TruckParams
from ..sim import PathFollower, Resumed, Scenario, SolveConfig, SpeedLimited, simulate
from ..sim._config import solve_config
from ..uncertainty._rollout import AXIS, device_mesh, put_sharded, status_code, to_host
from ._indicators import (
    ROLLOVER,
    Limits,
    Risk,
    ensemble_risk,
    indicator_indices,
    level,
    severity,
)


class SpeedAdaptation(eqx.Module):
    """The supervisor's settings (see the module docstring for the law).

    - `limits`: the indicator limits; `indicators`: the ones that act (default `ROLLOVER`);
    - `interval` [s]: time between decisions (1 s); `horizon` [s]: prediction length (5 s);
      `dt` [s]: save step of the predictions (0.1 s);
    - `target` [-]: the worst predicted ratio the law aims at (0.9); `release` [-]: the limit
      is raised only when the worst predicted ratio is below it (0.75; hysteresis);
      `caution` [-], `critical` [-]: the `level` thresholds;
    - `min_speed` [m/s]: the lowest limit the law sets (5 m/s); `raise_step` [m/s]: the most
      the limit rises per decision (1 m/s);
    - `tau` [s], `decel_max`, `accel_max` [m/s^2]: the speed-limit lag of `SpeedLimited`;
    - `rtol`, `atol`: the predictions' solver tolerances (the true vehicle uses `adapt`'s).
    """

    limits: Limits = eqx.field(default_factory=Limits)
    indicators: tuple[str, ...] = eqx.field(static=True, default=ROLLOVER)
    interval: float = eqx.field(static=True, default=1.0)
    horizon: float = eqx.field(static=True, default=5.0)
    dt: float = eqx.field(static=True, default=0.1)
    target: jax.Array = eqx.field(converter=_f, default=0.9)
    release: jax.Array = eqx.field(converter=_f, default=0.75)
    caution: jax.Array = eqx.field(converter=_f, default=0.9)
    critical: jax.Array = eqx.field(converter=_f, default=0.5)
    min_speed: jax.Array = eqx.field(converter=_f, default=5.0)
    raise_step: jax.Array = eqx.field(converter=_f, default=1.0)
    tau: jax.Array = eqx.field(converter=_f, default=1.0)
    decel_max: jax.Array = eqx.field(converter=_f, default=1.5)
    accel_max: jax.Array = eqx.field(converter=_f, default=0.5)
    rtol: float = eqx.field(static=True, default=1e-4)
    atol: float = eqx.field(static=True, default=1e-6)

    LAW: ClassVar[str] = ("S > target: limit = v sqrt(target / S) (>= min_speed); S < release: "
                          "raise by <= raise_step per decision; S the worst predicted ratio")

    def settings(self) -> dict[str, float]:
        """The law's numbers by name (target, release, caution, critical, min_speed,
        raise_step, tau, decel_max, accel_max, rtol, atol)."""
        return {k: float(getattr(self, k)) for k in (
            "target", "release", "caution", "critical", "min_speed", "raise_step", "tau",
            "decel_max", "accel_max", "rtol", "atol")}

    def __check_init__(self):
        indicator_indices(self.indicators)
        for name in ("interval", "horizon", "dt"):
            if not getattr(self, name) > 0:
                raise ParameterError(f"SpeedAdaptation.{name} = {getattr(self, name)} [s] "
                                     f"must be > 0")
        for name, v in (("horizon", self.horizon), ("interval", self.interval)):
            if abs(round(v / self.dt) * self.dt - v) > 1e-9:
                raise ParameterError(f"SpeedAdaptation.{name} = {v} [s] must be a multiple of "
                                     f"dt = {self.dt} [s]")
        checks = (("target", "-", lambda v: 0 < v), ("release", "-", lambda v: 0 < v),
                  ("caution", "-", lambda v: 0 < v), ("critical", "-", lambda v: 0 < v <= 1),
                  ("min_speed", "m/s", lambda v: v > 0), ("raise_step", "m/s", lambda v: v >= 0),
                  ("tau", "s", lambda v: v > 0), ("decel_max", "m/s^2", lambda v: v > 0),
                  ("accel_max", "m/s^2", lambda v: v > 0))
        for name, unit, ok in checks:
            v = getattr(self, name)
            if _concrete(v) and not ok(float(v)):
                raise ParameterError(f"SpeedAdaptation.{name} = {float(v)} [{unit}] is out of "
                                     f"range")
        if _concrete(self.release) and _concrete(self.target) and not (
                float(self.release) < float(self.target)):
            raise ParameterError("SpeedAdaptation.release [-] must be below target [-] "
                                 "(hysteresis)")

    def controller(self, follower: PathFollower, limit) -> SpeedLimited:
        return SpeedLimited(follower, limit, tau=self.tau, decel_max=self.decel_max,
                            accel_max=self.accel_max)

    def decide(self, worst, v_now, command, v_free, enabled):
        """(new limit command [m/s], whether the limit state restarts at `v_now`) from the
        worst predicted ratio `worst` (S), the current target speed `v_now` [m/s], the current
        `command` [m/s] and the no-limit value `v_free` [m/s]."""
        scale = jnp.sqrt(self.target / jnp.maximum(worst, 1e-6))
        lower = enabled & (worst > self.target)
        up = enabled & (worst < self.release) & (command < v_free)
        c_lower = jnp.clip(v_now * scale, jnp.minimum(self.min_speed, v_now), v_now)
        c_up = jnp.maximum(command, jnp.minimum(command + self.raise_step, v_now * scale))
        c_up = jnp.where(c_up >= v_free - 1.0, v_free, c_up)  # at the top speed: lifted
        return jnp.where(lower, c_lower, jnp.where(up, c_up, command)), lower


class AdaptedRun(eqx.Module):
    """The result of `adapt` (host arrays; a leading plant axis P).

    Along the run, at the scenario's save step: `t` `(T,)` [s], `x` `(P, T, n)` states, `z`
    `(P, T, 3)` controller states (delta [rad], PI integral [m], speed limit [m/s]), `u`
    `(P, T, 3)` inputs, `target` `(P, T)` [m/s] the target speed (min(profile, limit)),
    `ratio` `(P, T, 4)` the plant's own indicator ratios, `s` `(P, T)` [m] arc length along
    the path.
    At each decision: `t_decision` `(K,)` [s], `level` `(P, K)` (`Level` values), `risk` a
    `Risk` of `(P, K, ...)` arrays, `command` `(P, K)` [m/s] the limit commanded (v_free: none),
    `roll_s_lower`, `roll_s_upper`, `roll_s_nominal` `(P, K, Tp)` [rad] the predicted trailer
    roll (min, max over the models, nominal model) at `t_prediction` `(Tp,)` [s] after the
    decision (NaN beyond the route's end, `Scenario.route_end`, which the risk ignores).
    `step_status` `(P, K)` 0 where the plant's solve over the interval after the decision
    succeeded (else `ensemble.STATUS` codes; NaN states follow a failure); `v_free`
    `(P,)` [m/s] the no-limit command; `state_names`, `indicators` as used.
    """

    t: np.ndarray
    x: np.ndarray
    z: np.ndarray
    u: np.ndarray
    target: np.ndarray
    ratio: np.ndarray
    s: np.ndarray
    t_decision: np.ndarray
    level: np.ndarray
    risk: Risk
    command: np.ndarray
    roll_s_lower: np.ndarray
    roll_s_upper: np.ndarray
    roll_s_nominal: np.ndarray
    t_prediction: np.ndarray
    step_status: np.ndarray
    v_free: np.ndarray
    state_names: tuple[str, ...] = eqx.field(static=True)
    indicators: tuple[str, ...] = eqx.field(static=True)

    def state(self, name: str) -> np.ndarray:
        """`(P, T)` the state `name` along the run."""
        return self.x[..., self.state_names.index(name)]

    def select(self, plants) -> "AdaptedRun":
        """The run of the plants `plants` (indices or a slice) only."""
        return select_plants(self, plants, ("t", "t_decision", "t_prediction"))


def select_plants(run, plants, shared):
    """`run` (a module of arrays with a leading plant axis, but the fields `shared`) with the
    plants `plants` (indices or a slice) only."""
    per_plant = [f.name for f in dataclasses.fields(run)
                 if f.name not in shared and not f.metadata.get("static", False)]
    return eqx.tree_at(lambda r: [getattr(r, n) for n in per_plant], run,
                       [jax.tree.map(lambda a: np.asarray(a)[plants], getattr(run, n))
                        for n in per_plant])


def _finite(a):
    return jnp.where(jnp.isfinite(a), a, jnp.nan)


def _plant(model, scenario, adaptation, nominal, models, p_true, enabled, route_end, n_decisions,
           solve):
    """One true plant through `n_decisions` decisions (traceable)."""
    follower = scenario.controller
    lane_width = scenario.path.lane_width
    x0 = scenario.initial_state(p_true)
    dtype = x0.dtype
    v_free = jnp.max(follower.speed.v).astype(dtype) + 1.0
    m = round(adaptation.interval / scenario.dt_save)
    n_pred = round(adaptation.horizon / adaptation.dt)
    t_pred = jnp.linspace(0.0, adaptation.horizon, n_pred + 1, dtype=dtype)
    t_step = jnp.linspace(0.0, adaptation.interval, m + 1, dtype=dtype)
    i_roll = model.state_names(nominal).index("roll_s")
    solve_pred = solve.replace(rtol=adaptation.rtol, atol=adaptation.atol)

    def predict_one(p, x, z, command, t0):
        ctrl = Resumed(adaptation.controller(follower, command), z)
        tr = simulate(model, scenario, p, solve=solve_pred, x0=x, ts=t0 + t_pred,
                      controller=ctrl, throw=False, validate=False, outputs=True)
        assert tr.path is not None  # a closed-loop scenario (checked by adapt)
        ratio = severity(tr, p, adaptation.limits, lane_width)
        # only the road of the manoeuvre counts: beyond its end the path runs out (the
        # look-ahead clamps, the nearest point may jump back), so every sample from the first
        # one past the end is left out
        on_route = jnp.cumprod(tr.path.s <= route_end).astype(bool)
        ratio = jnp.where(on_route[:, None], ratio, 0.0)
        return ratio, tr.success, jnp.where(on_route, tr.x[:, i_roll], jnp.nan)

    def step(carry, k):
        x, z, command = carry
        t0 = k.astype(dtype) * adaptation.interval
        ratio, ok, roll = jax.vmap(predict_one, in_axes=(0, None, None, None, None))(
            models, x, z, command, t0)
        risk = ensemble_risk(ratio, t_pred, ok, adaptation.indicators)
        lvl = level(risk, caution=adaptation.caution, critical=adaptation.critical)
        v_now = jnp.minimum(follower.target_speed(x, nominal), z[2])
        new, restart = adaptation.decide(risk.worst_selected, v_now, command, v_free, enabled)
        z = z.at[2].set(jnp.where(restart, v_now, z[2]))
        ctrl = Resumed(adaptation.controller(follower, new), z)
        tr = simulate(model, scenario, p_true, solve=solve, x0=x, ts=t0 + t_step,
                      controller=ctrl, throw=False, validate=False, outputs=True)
        assert tr.path is not None
        plan = jax.vmap(lambda xi: follower.target_speed(xi, p_true))(tr.x[:-1])
        rec: dict[str, Any] = dict(x=tr.x[:-1], z=tr.z[:-1], u=tr.u[:-1],
            target=jnp.minimum(plan, tr.z[:-1, 2]),
            ratio=severity(tr, p_true, adaptation.limits, lane_width)[:-1],
            s=tr.path.s[:-1], level=lvl, risk=risk, command=new,
            roll_s_lower=_finite(jnp.min(jnp.where(ok[:, None], roll, jnp.inf), 0)),
            roll_s_upper=_finite(jnp.max(jnp.where(ok[:, None], roll, -jnp.inf), 0)),
            roll_s_nominal=roll[0], step_status=status_code(tr).astype(jnp.int32))
        return (tr.x[-1], tr.z[-1], new), rec

    z0 = jnp.concatenate([follower.init(x0, p_true), v_free[None]])
    _, rec = jax.lax.scan(step, (x0, z0, v_free), jnp.arange(n_decisions))
    flat = {k: rec[k].reshape((-1,) + rec[k].shape[2:])
            for k in ("x", "z", "u", "target", "ratio", "s")}
    return {**rec, **flat, "v_free": v_free}


@eqx.filter_jit
def _adapt_batch(mesh, model, scenario, adaptation, nominal, models, plants, enabled,
                 route_end, n_decisions, solve):
    dyn, static = eqx.partition((model, scenario, adaptation, nominal, models), eqx.is_array)

    def local(dyn, plants, enabled, route_end):
        model, scenario, adaptation, nominal, models = eqx.combine(dyn, static)
        return jax.vmap(lambda p, on: _plant(model, scenario, adaptation, nominal, models, p,
                                             on, route_end, n_decisions, solve))(plants, enabled)

    if mesh is None:
        return local(dyn, plants, enabled, route_end)
    spec, rep = PartitionSpec(AXIS), PartitionSpec()
    return jax.shard_map(local, mesh=mesh, in_specs=(rep, spec, spec, rep), out_specs=spec,
                         check_vma=False)(dyn, plants, enabled, route_end)


def _batch_size(params: TruckParams, what: str) -> int:
    leaves = jax.tree.leaves(params)
    n = int(leaves[0].shape[0]) if leaves and jnp.ndim(leaves[0]) else 0
    if n == 0 or any(jnp.ndim(a) == 0 or a.shape[0] != n for a in leaves):
        raise InputError(f"adapt: every leaf of {what} needs the same leading axis of size >= 1 "
                         f"(e.g. a distribution's sample(key, n))")
    return n


def adapt(model: TractorSemitrailer, scenario: Scenario, plants: TruckParams,
          models: TruckParams, *, nominal: TruckParams,
          adaptation: SpeedAdaptation | None = None, duration: float | None = None,
          enabled=True, devices: Sequence | None = None, solve: SolveConfig | None = None,
          **legacy) -> AdaptedRun:
    """Run each true plant of `plants` (a batch, leading axis P) through `scenario` with the
    ensemble-based speed adaptation (see the module docstring).

    **Arguments:**
    - `scenario`: a closed-loop scenario (its driver a `PathFollower`);
    - `plants`: the true vehicles (unknown to the supervisor);
    - `models`: the supervisor's disturbance models (a batch, leading axis N); `nominal`: its
      nominal parameters, prepended to `models` as member 0 (and used for the plan's
      reference point);
    - `adaptation`: the settings (default `SpeedAdaptation()`);
    - `duration` [s]: run length, default 1.25 times the scenario's (so a slower run can still
      complete the route), rounded up to a whole number of decisions;
    - `enabled`: False only warns (the baseline, same predictions, speed plan unchanged); one
      for all plants or one per plant `(P,)`;
    - `devices`: the plants are split over these (default all visible);
    - `solve`: the `SolveConfig` of the true plants (the predictions use it with
      `adaptation.rtol`, `adaptation.atol`).
    """
    solve = solve_config(solve, "adapt", legacy)
    adaptation = SpeedAdaptation() if adaptation is None else adaptation
    if not isinstance(scenario.controller, PathFollower) or scenario.path is None:
        raise InputError(f"adapt needs a closed-loop scenario (a PathFollower on a path); "
                         f"{scenario.name!r} has {type(scenario.controller).__name__}")
    m = adaptation.interval / scenario.dt_save
    if abs(round(m) - m) > 1e-9:
        raise ParameterError(f"SpeedAdaptation.interval = {adaptation.interval} [s] must be a "
                             f"multiple of the scenario's dt_save = {scenario.dt_save} [s]")
    n_plants = _batch_size(plants, "plants")
    _batch_size(models, "models")
    duration = 1.25 * scenario.duration if duration is None else duration
    if not duration > 0:
        raise ParameterError(f"adapt: duration = {duration} [s] must be > 0")
    n_decisions = math.ceil(duration / adaptation.interval - 1e-9)
    bank = jax.tree.map(lambda a, b: jnp.concatenate([jnp.asarray(a)[None], b]),
                        nominal, models)
    mesh = device_mesh(devices)
    n_dev = 1 if mesh is None else mesh.size
    idx = np.minimum(np.arange(-(-n_plants // n_dev) * n_dev), n_plants - 1)
    enabled = np.broadcast_to(np.asarray(enabled, bool), (n_plants,))
    batch, enabled = put_sharded(jax.tree.map(lambda a: np.asarray(a)[idx],
                                              (plants, enabled)), mesh)
    out = to_host(_adapt_batch(mesh, model, scenario, adaptation, nominal, bank, batch,
                               enabled, jnp.asarray(scenario.route_end),
                               n_decisions, solve))
    out = jax.tree.map(lambda a: np.asarray(a)[:n_plants], out)
    t_dec = np.arange(n_decisions) * adaptation.interval
    n_t = out["x"].shape[1]
    return AdaptedRun(
        t=np.arange(n_t) * scenario.dt_save, x=out["x"], z=out["z"], u=out["u"],
        target=out["target"], ratio=out["ratio"], s=out["s"], t_decision=t_dec,
        level=out["level"], risk=out["risk"], command=out["command"],
        roll_s_lower=out["roll_s_lower"], roll_s_upper=out["roll_s_upper"],
        roll_s_nominal=out["roll_s_nominal"],
        t_prediction=np.linspace(0.0, adaptation.horizon,
                                 round(adaptation.horizon / adaptation.dt) + 1),
        step_status=out["step_status"], v_free=out["v_free"],
        state_names=model.state_names(nominal), indicators=adaptation.indicators)
