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
lane departures and time lost, `Evaluation.checks()` the issue's acceptance checks. A run with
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

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec

from .controllers import PathFollower, Resumed, SpeedLimited
from .distributions import AbstractDistribution
from .ensemble import AXIS, device_mesh, put_sharded, rollout, status_code, to_host
from .model import TractorSemitrailer
from .params import ParameterError, TruckParams
from .scenarios import Scenario
from .simulate import simulate
from .warning import (
    INDICATORS,
    ROLLOVER,
    Level,
    Limits,
    Risk,
    ensemble_risk,
    exceedance_events,
    indicator_indices,
    level,
    oscillations,
    severity,
)


def _f(x):
    return jnp.asarray(x, dtype=jnp.result_type(float))


def _concrete(x):
    return not isinstance(x, jax.core.Tracer)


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
        shared = ("t", "t_decision", "t_prediction")
        per_plant = [f.name for f in dataclasses.fields(self)
                     if f.name not in shared and not f.metadata.get("static", False)]
        return eqx.tree_at(lambda r: [getattr(r, n) for n in per_plant], self,
                           [jax.tree.map(lambda a: np.asarray(a)[plants], getattr(self, n))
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
    kw = dict(throw=False, validate=False, outputs=True, **solve)
    kw_pred = {**kw, "rtol": adaptation.rtol, "atol": adaptation.atol}

    def predict_one(p, x, z, command, t0):
        ctrl = Resumed(adaptation.controller(follower, command), z)
        tr = simulate(model, scenario, p, x0=x, ts=t0 + t_pred, controller=ctrl, **kw_pred)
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
        tr = simulate(model, scenario, p_true, x0=x, ts=t0 + t_step, controller=ctrl, **kw)
        plan = jax.vmap(lambda xi: follower.target_speed(xi, p_true))(tr.x[:-1])
        rec = dict(x=tr.x[:-1], z=tr.z[:-1], u=tr.u[:-1],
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
        raise ValueError(f"adapt: every leaf of {what} needs the same leading axis of size >= 1 "
                         f"(e.g. a distribution's sample(key, n))")
    return n


def adapt(model: TractorSemitrailer, scenario: Scenario, plants: TruckParams,
          models: TruckParams, *, nominal: TruckParams,
          adaptation: SpeedAdaptation | None = None, duration: float | None = None,
          enabled=True, devices: Sequence | None = None, **solve) -> AdaptedRun:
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
    - `solve`: `simulate` keywords (`rtol`, `atol`, `solver`, `max_steps`, ...).
    """
    adaptation = SpeedAdaptation() if adaptation is None else adaptation
    if not isinstance(scenario.controller, PathFollower) or scenario.path is None:
        raise ValueError(f"adapt needs a closed-loop scenario (a PathFollower on a path); "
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


# ------------------------------------------------------------------ evaluation
class Outcome(eqx.Module):
    """What happened to each of P true plants in one run, up to `t_complete`:

    - `t_complete` `(P,)` [s]: when the run reached the route's end (NaN if it did not);
    - `peak` `(P, 4)`: the largest ratio of each indicator (`warning.INDICATORS`);
    - `peak_roll_s` `(P,)` [rad]: the largest trailer roll magnitude;
    - `oscillations` `(P,)`: sign changes of the trailer roll rate above the threshold;
    - `lane_events` `(P,)`: lane-departure events (the lane ratio rising above 1);
    - `min_speed` `(P,)` [m/s]: the lowest longitudinal speed;
    - `failed` `(P,)`: the plant's solve failed before `t_complete`.
    """

    t_complete: np.ndarray
    peak: np.ndarray
    peak_roll_s: np.ndarray
    oscillations: np.ndarray
    lane_events: np.ndarray
    min_speed: np.ndarray
    failed: np.ndarray

    @property
    def exceeded(self) -> np.ndarray:
        """`(P, 4)` whether each indicator went above its limit."""
        return self.peak > 1.0

    @property
    def roll_exceeded(self) -> np.ndarray:
        """`(P,)` whether the tractor's or the semitrailer's roll went above the limit."""
        return self.exceeded[:, 0] | self.exceeded[:, 1]


def outcome(t, x, ratio, s, s_end, state_names, *, failed=None,
            oscillation_threshold: float = 0.02) -> Outcome:
    """The `Outcome` of runs `x` `(P, T, n)` at times `t` `(T,)` with indicator ratios `ratio`
    `(P, T, 4)` and path arc lengths `s` `(P, T)` [m], complete when `s` reaches `s_end` `(P,)`
    [m]; `oscillation_threshold` [rad/s] for the roll-rate sign changes."""
    t, x, ratio, s = (np.asarray(a) for a in (t, x, ratio, s))
    s_end = np.asarray(s_end)
    reached = s >= s_end[:, None]
    i = np.argmax(reached, axis=1)
    done = reached.any(axis=1)
    j = np.maximum(i - 1, 0)
    rows = np.arange(len(i))
    ds = s[rows, i] - s[rows, j]
    frac = np.where(ds > 0, (s_end - s[rows, j]) / np.where(ds > 0, ds, 1.0), 1.0)
    t_complete = np.where(done, t[j] + frac * (t[i] - t[j]), np.nan)
    inside = t[None] <= np.where(done, t_complete, np.inf)[:, None] + 1e-12
    masked = np.where(inside[..., None], np.nan_to_num(ratio, nan=-np.inf), -np.inf)
    roll_s = np.abs(x[..., state_names.index("roll_s")])
    rate = np.where(inside, x[..., state_names.index("roll_rate_s")], 0.0)
    osc = jax.vmap(oscillations, in_axes=(0, None))(jnp.asarray(rate), oscillation_threshold)
    lane = np.where(inside, np.nan_to_num(ratio[..., INDICATORS.index("lane")], nan=0.0), 0.0)
    events = jax.vmap(exceedance_events)(jnp.asarray(lane))
    failed = np.zeros(len(i), bool) if failed is None else np.asarray(failed)
    return Outcome(t_complete=t_complete, peak=masked.max(axis=1),
                   peak_roll_s=np.where(inside, roll_s, -np.inf).max(axis=1),
                   oscillations=np.asarray(osc), lane_events=np.asarray(events),
                   min_speed=np.where(inside, x[..., 0], np.inf).min(axis=1), failed=failed)


class Evaluation(eqx.Module):
    """The comparison of `evaluate`: the same true plants without (`baseline`) and with
    (`adapted`) speed adaptation, as `Outcome`s, and the adapted loop's `run`; the nominal
    plant through the same loop with adaptation and warning only (`nominal_with`,
    `nominal_without`, one-plant `AdaptedRun`s, the paper's Fig 7 against Fig 5). Also the
    baseline runs' `t`, `roll_s` `(P, T)` [rad] and `vx` `(P, T)` [m/s] (for the figures), the
    plants' parameter `values` `(P, k)` of `names`, and the settings used."""

    baseline: Outcome
    adapted: Outcome
    run: AdaptedRun
    nominal_with: AdaptedRun
    nominal_without: AdaptedRun
    baseline_t: np.ndarray
    baseline_roll_s: np.ndarray
    baseline_vx: np.ndarray
    values: np.ndarray
    names: tuple[str, ...] = eqx.field(static=True)
    scenario: str = eqx.field(static=True)
    duration: float = eqx.field(static=True)
    limits: tuple[float, float] = eqx.field(static=True)  # (roll [rad], LTR [-])
    oscillation_threshold: float = eqx.field(static=True)

    @property
    def ok(self) -> np.ndarray:
        """`(P,)` plants whose runs both solved (the statistics use only these)."""
        return ~self.baseline.failed & ~self.adapted.failed

    @property
    def time_lost(self) -> np.ndarray:
        """`(P,)` [s] how much later the adapted run completed the route."""
        return self.adapted.t_complete - self.baseline.t_complete

    @property
    def warned(self) -> np.ndarray:
        """`(P,)` whether the supervisor raised WARNING or CRITICAL before completing."""
        before = self.run.t_decision[None] <= np.nan_to_num(self.adapted.t_complete,
                                                            nan=np.inf)[:, None]
        return ((self.run.level >= int(Level.WARNING)) & before).any(axis=1)

    def table(self) -> list[tuple[str, float, float]]:
        """(quantity, without adaptation, with adaptation) rows over the plants that solved
        (NaN where a quantity does not apply)."""
        ok = self.ok
        b, a = self.baseline, self.adapted
        deg = math.degrees(1.0)

        def pct(v):
            return 100.0 * float(np.mean(v[ok])) if ok.any() else np.nan

        def both(f):
            return f(b), f(a)

        lost = self.time_lost[ok] / self.duration * 100
        rows = [
            ("plants (both runs solved)", float(ok.sum()), float(ok.sum())),
            ("peak trailer roll, mean [deg]", *both(lambda o: deg * np.mean(o.peak_roll_s[ok]))),
            ("peak trailer roll, max [deg]", *both(lambda o: deg * np.max(o.peak_roll_s[ok]))),
            ("plants exceeding the roll limit [%]", *both(lambda o: pct(o.roll_exceeded))),
            ("plants exceeding the LTR limit [%]", *both(lambda o: pct(o.exceeded[:, 2]))),
            ("peak |LTR| / limit, mean [-]", *both(lambda o: np.mean(o.peak[ok, 2]))),
            (f"roll-rate sign changes above {deg * self.oscillation_threshold:.3g} deg/s, "
             f"mean [-]", *both(lambda o: np.mean(o.oscillations[ok]))),
            ("plants with a lane departure [%]", *both(lambda o: pct(o.lane_events > 0))),
            ("lane-departure events, total [-]", *both(lambda o: float(o.lane_events[ok].sum()))),
            ("lowest speed, mean [km/h]", *both(lambda o: 3.6 * np.mean(o.min_speed[ok]))),
            ("time to complete, mean [s]", *both(lambda o: np.mean(o.t_complete[ok]))),
            ("time lost, mean [%]", 0.0, float(np.mean(lost)) if lost.size else np.nan),
            ("time lost, max [%]", 0.0, float(np.max(lost)) if lost.size else np.nan),
            ("plants warned (WARNING or above) [%]", np.nan, pct(self.warned)),
        ]
        return [(n, float(x), float(y)) for n, x, y in rows]

    def checks(self, max_delay: float = 0.2, tol: float = 1e-6) -> dict[str, bool]:
        """The acceptance checks: no plant exceeds the roll limit with adaptation that did not
        without; the fraction exceeding it drops (or stays 0 when none did); the target speed
        never rises in an interval after a WARNING or CRITICAL decision (`tol` [m/s]); every
        adapted run completes the route within `max_delay` of the unadapted time; no solve
        failed."""
        ok = self.ok
        b, a = self.baseline.roll_exceeded[ok], self.adapted.roll_exceeded[ok]
        lost = self.time_lost[ok] / self.duration
        return {
            "no new roll exceedance": bool(not np.any(a & ~b)),
            "fewer roll exceedances": bool(a.mean() < b.mean() or (b.sum() == 0 and a.sum() == 0)),
            "speed not raised while warning": bool(not np.any(self.raised_while_warning(tol))),
            "completes within the delay": bool(np.all(np.isfinite(lost))
                                               and np.all(lost <= max_delay)),
            "no failed solve": bool(ok.all()),
        }

    def arrays(self, route_end: float) -> dict[str, np.ndarray]:
        """Named NumPy arrays of the `jaxtruck warn` npz layout (`WARN_LAYOUT`); `route_end`
        [m] the scenario's (`Scenario.route_end`), for the nominal plant's `t_end`."""
        ev, rows, checks = self, self.table(), self.checks()
        arrays = {"t_decision": ev.run.t_decision, "t_prediction": ev.run.t_prediction,
                  "plant_values": ev.values, "wrt": np.array(ev.names),
                  "indicators": np.array(INDICATORS),
                  "level": ev.run.level, "command": ev.run.command, "v_free": ev.run.v_free,
                  "exceedance": ev.run.risk.exceedance, "worst": ev.run.risk.worst_selected,
                  "without_t": ev.baseline_t, "with_t": ev.run.t,
                  "table_names": np.array([r[0] for r in rows]),
                  "table_without": np.array([r[1] for r in rows]),
                  "table_with": np.array([r[2] for r in rows]),
                  "check_names": np.array(list(checks)),
                  "check_passed": np.array(list(checks.values())),
                  "active_indicators": np.array(ev.run.indicators)}
        base_x = {"roll_s": ev.baseline_roll_s, "vx": ev.baseline_vx}
        for name in ("roll_t", "roll_s", "roll_rate_s", "vx"):
            arrays[f"with_{name}"] = ev.run.state(name)
            if name in base_x:
                arrays[f"without_{name}"] = base_x[name]
        arrays["with_target"], arrays["with_s_path"] = ev.run.target, ev.run.s
        for i, name in enumerate(INDICATORS):
            arrays[f"ratio_{name}"] = ev.run.ratio[..., i]
        for prefix, o in (("without_", ev.baseline), ("with_", ev.adapted)):
            for field in ("t_complete", "peak", "peak_roll_s", "oscillations", "lane_events",
                          "min_speed", "failed"):
                arrays[prefix + field] = getattr(o, field)
        for flag, run in (("without", ev.nominal_without), ("with", ev.nominal_with)):
            pre = f"nominal_{flag}_"
            arrays.update({pre + "t": run.t, pre + "roll_s": run.state("roll_s")[0],
                           pre + "vx": run.state("vx")[0], pre + "target": run.target[0],
                           pre + "level": run.level[0],
                           pre + "roll_s_lower": run.roll_s_lower[0],
                           pre + "roll_s_upper": run.roll_s_upper[0],
                           pre + "roll_s_nominal": run.roll_s_nominal[0],
                           pre + "t_end": time_at(run.t, run.s[0], route_end)})
        return arrays

    def raised_while_warning(self, tol: float = 1e-6) -> np.ndarray:
        """`(P, K)` True where the target speed rose by more than `tol` [m/s] during the
        interval after a WARNING or CRITICAL decision (its end sample included)."""
        run = self.run
        P, K = run.level.shape
        m = run.t.shape[0] // K
        v = run.target
        nxt = np.concatenate([v[:, m::m], v[:, -1:]], axis=1)  # the sample after each interval
        seg = np.concatenate([v.reshape(P, K, m), nxt[:, :, None]], axis=2)
        rise = np.max(np.diff(seg, axis=2), axis=2) > tol
        return rise & (run.level >= int(Level.WARNING))


def time_at(t, s, s_end) -> float:
    """The first time [s] at which the arc length `s` [m] reaches `s_end` [m] (the last time
    if never)."""
    hit = np.flatnonzero(np.asarray(s) >= s_end)
    return float(np.asarray(t)[hit[0]] if hit.size else np.asarray(t)[-1])


# the npz layout of `Evaluation.arrays` (and `jaxtruck warn --out`)
WARN_LAYOUT = (
    "Per plant p (P,) and along a run: without_t (T0,) [s] and with_t (T1,) [s]; "
    "without_<name>, with_<name> (P, T) for roll_t, roll_s, roll_rate_s, vx (states), target "
    "[m/s] and s_path [m] (with_ only); ratio_<indicator> (P, T1) the adapted plants' indicator "
    "ratios; decisions: t_decision (K,), level (P, K) (0 none, 1 caution, 2 warning, 3 "
    "critical), command (P, K) [m/s] the speed limit (v_free (P,): none), exceedance (P, K) the "
    "predicted probability, worst (P, K) the worst predicted ratio; outcomes, prefixes "
    "without_/with_: t_complete, peak (P, 4) ratios of the indicators, peak_roll_s [rad], "
    "oscillations, lane_events, min_speed [m/s], failed; plant_values (P, k) of wrt; "
    "table_names, table_without, table_with; check_names, check_passed; the nominal plant "
    "(Fig 7), prefixes nominal_without_/nominal_with_: t, roll_s, vx, target, level, "
    "roll_s_lower, roll_s_upper, roll_s_nominal (K, Tp) predicted at t_prediction (Tp,), t_end "
    "[s] when it reached the route's end; active_indicators: those the supervisor acted on.")


def evaluate(model: TractorSemitrailer, scenario: Scenario,
             distribution: AbstractDistribution, *, plants: int = 50, samples: int = 100,
             seed: int = 0, adaptation: SpeedAdaptation | None = None,
             oscillation_threshold: float = 0.02, devices: Sequence | None = None,
             **solve) -> Evaluation:
    """Draw `plants` true vehicles and `samples` disturbance models (other draws, the
    supervisor's) from `distribution` (seeded by `seed`) and run each plant through `scenario`
    without and with speed adaptation (`adapt`); see `Evaluation`.
    `oscillation_threshold` [rad/s]: roll-rate magnitude for counting sign changes (0.02 rad/s
    = 1.1 deg/s). `solve`: `simulate` keywords for the true plants."""
    for name, v in (("plants", plants), ("samples", samples)):
        if v < 1:
            raise ValueError(f"evaluate: {name} must be >= 1, got {v}")
    adaptation = SpeedAdaptation() if adaptation is None else adaptation
    key_plants, key_models = jax.random.split(jax.random.key(seed))
    values = distribution.sample_values(key_plants, plants)
    true = jax.vmap(distribution.params_of)(values)
    models = distribution.sample(key_models, samples)
    nominal = distribution.params
    base = rollout(model, scenario, true, outputs=True, devices=devices, **solve)
    tr = base.trajectory
    lane_width = scenario.path.lane_width
    base_ratio = eqx.filter_vmap(lambda tr, p: severity(tr, p, adaptation.limits, lane_width))(
        tr, true)
    names = model.state_names(nominal)
    base_out = outcome(tr.t[0], tr.x, base_ratio, tr.path.s, np.asarray(tr.path.s)[:, -1],
                       names, failed=np.asarray(base.status) != 0,
                       oscillation_threshold=oscillation_threshold)
    # the nominal plant rides along, with and without adaptation (Fig 7): two more lanes of
    # the same compiled batch
    both = jax.tree.map(lambda a, b: np.concatenate([np.asarray(a), np.stack([b, b])]), true,
                        jax.tree.map(np.asarray, nominal))
    on = np.r_[np.ones(plants, bool), True, False]
    full = adapt(model, scenario, both, models, nominal=nominal, adaptation=adaptation,
                 enabled=on, devices=devices, **solve)

    run, nominal_with, nominal_without = (full.select(slice(0, plants)),
                                          full.select(slice(plants, plants + 1)),
                                          full.select(slice(plants + 1, plants + 2)))
    adapted = outcome(run.t, run.x, run.ratio, run.s, np.asarray(tr.path.s)[:, -1], names,
                      oscillation_threshold=oscillation_threshold)
    # a failure counts when it comes before the route is complete
    t_fail = np.where(run.step_status != 0, run.t_decision[None], np.inf).min(axis=1)
    failed = t_fail <= np.nan_to_num(adapted.t_complete, nan=np.inf)
    adapted = eqx.tree_at(lambda o: o.failed, adapted, failed)
    return Evaluation(baseline=base_out, adapted=adapted, run=run, nominal_with=nominal_with,
                      nominal_without=nominal_without, baseline_t=np.asarray(tr.t[0]),
                      baseline_roll_s=np.asarray(tr.x[..., names.index("roll_s")]),
                      baseline_vx=np.asarray(tr.x[..., 0]), values=np.asarray(values),
                      names=distribution.names, scenario=scenario.name,
                      duration=float(scenario.duration),
                      limits=(float(adaptation.limits.roll), float(adaptation.limits.ltr)),
                      oscillation_threshold=float(oscillation_threshold))
