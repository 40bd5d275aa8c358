"""Robust planning: every decision period the plan (a speed profile and a lateral offset of the
tractor's reference path, over the prediction horizon) is optimised by gradient through the
closed-loop predictions of the nominal model and N sampled models.

**The plan** (`Plan`): `K` knots 1 s apart over the horizon (6 over 5 s), linear between
them, of the target speed v [m/s] and of the reference path's lateral offset d [m] (> 0 left;
`sim.Planned` drives the path follower with it). The first knot is where the plan in force is
now (so the target is continuous); the others come from unconstrained numbers theta: the
speed through accelerations a_k = lo_k + (accel_max - lo_k) sigmoid(theta_k), lo_k =
-decel_max or less braking where that would go below `min_speed` (so every plan keeps within
the bounds, and a plan at the lowest speed still has a gradient towards a faster one), the
speed at most the scenario's top speed; the offset as offset_max tanh(theta_k).

**The fail-safe tail**: each prediction runs `tail` seconds (3 s) past the horizon with the
plan's last speed braking at `decel_max` (not below `min_speed`) and its last offset held, and
the risk of the rollover indicators counts that tail (`tail_indicators`). So a plan is safe
only if the truck can still slow down for what comes after the horizon: without it the plan
is safe over its 5 s and the next decision, seeing a tighter curve, may find no plan that
slows in time. The lane ratios count over the horizon only: braking is the fail-safe for
rollover, not for the lane, and with the tail counted the planner paid for the tail's own
lane ratio with speed (on the increasing curve the nominal truck fell to `min_speed`).

**The risk** (`plan_risk`): for each model, each indicator's ratio to its limit (`PLAN_INDICATORS`:
tractor and semitrailer roll, LTR, and each unit's lane ratio 1 - m / m0, m the distance of the
unit's outermost outline corner to the lane edge and m0 its value centred) is reduced over the
horizon to a smooth maximum (log-sum-exp at sharpness `beta`, above the maximum by at most
log(T) / beta: 0.055 at the defaults, T = 81 samples of 8 s), and over the models to the
conditional value at risk CVaR at level `alpha` (0.9: the mean of the worst 10 % of the
models, the boundary model weighted by its fraction). A model whose solve fails counts as
ratio `failed_ratio` (2, an exceedance) without a gradient. Only the road of the manoeuvre
counts (as for the rule).
The predictions run in fixed RK4 steps of `step` (`RobustPlanner.prediction_solve`), no
longer than RK4's stability allows for the tyres' slip relaxation at the scenario's top
speed (`RobustPlanner.fitted`), or with `step` None in the plants' adaptive solver.

**The objective** (`RobustPlanner.objective`): minus the progress of the nominal model (arc
length gained over the horizon, over `v_ref` times the horizon), plus a comfort term (mean
squared acceleration over `accel_ref`^2 and offset rate over `offset_rate_ref`^2, weight
`comfort`), a small pull of the offset to the lane centre (`centring`), plus the quadratic
penalty `penalty` sum_i max(0, risk_i - target)^2 over the `indicators` that constrain.
Adam (Optax) takes `iterations` steps from the previous decision's plan moved on by one
period (`RobustPlanner.moved_on`). The candidates are the iterates and the fallback: the
previous plan followed by the first second of its fail-safe tail, safe if that plan was and
the models are right. The plan kept is the best one (lowest objective) among the candidates
whose risk is at most `target` on every constraining indicator (a safe plan), else the one
of lowest penalised objective (when no plan is safe, the penalty trades the excess against
progress rather than stopping the truck).
"""

import dataclasses
import math
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .._core import as_float as _f, is_concrete as _concrete
from ..model import ParameterError, TractorSemitrailer, TruckParams
from ..sim import (
    RK4,
    PathFollower,
    Planned,
    Resumed,
    Scenario,
    SolveConfig,
    Trajectory,
    simulate,
)
from ._indicators import Limits, severity, unit_lane_ratios


PLAN_INDICATORS = ("roll_t", "roll_s", "ltr", "lane_t", "lane_s")
"""The planner's indicators, in the order of the last axis of `plan_ratios` and of
`PlanRisk.risk`: both units' roll, LTR, and the tractor's and the semitrailer's lane ratio."""


def plan_ratios(traj: Trajectory, params: TruckParams, limits: Limits,
                lane_width) -> jax.Array:
    """`(T, 5)` the ratio of each of `PLAN_INDICATORS` to its limit along one closed-loop
    trajectory (`simulate(..., outputs=True)`): `severity`'s roll and LTR columns, then each
    unit's lane ratio (`unit_lane_ratios`)."""
    assert traj.outputs is not None and traj.path is not None
    return jnp.concatenate([severity(traj, params, limits)[..., :3],
                            unit_lane_ratios(traj, params, lane_width)], axis=-1)


class Plan(eqx.Module):
    """A plan over the horizon: `speed` `(K,)` [m/s] and `offset` `(K,)` [m] (> 0 left) at
    knots `spacing` [s] apart from the decision (see the module docstring)."""

    speed: jax.Array
    offset: jax.Array
    spacing: float = eqx.field(static=True, default=1.0)

    def controller(self, follower: PathFollower, t0) -> Planned:
        """The path follower driven by this plan from time `t0` [s]."""
        return Planned(follower, self.speed, self.offset, t0, spacing=self.spacing)


class PlanRisk(NamedTuple):
    """The risk of one plan (`plan_risk`): `risk` `(5,)` the CVaR of each of
    `PLAN_INDICATORS`; `peak` `(M, 5)` each model's smooth peak ratio; `progress` [m] the
    nominal model's arc length gained over the horizon; `ok` `(M,)` the models that solved."""

    risk: jax.Array
    peak: jax.Array
    progress: jax.Array
    ok: jax.Array


def cvar(values, alpha):
    """The conditional value at risk at level `alpha` of the equally likely `values` `(M,)`:
    the mean of the worst fraction 1 - alpha of them (the boundary one weighted by its part)."""
    m = values.shape[0]
    k = max((1.0 - alpha) * m, 1.0)
    worst = -jnp.sort(-values)
    w = jnp.clip(k - jnp.arange(m), 0.0, 1.0)
    return jnp.sum(w * worst) / k


def _smooth_max(r, beta):
    top = jax.lax.stop_gradient(jnp.max(r, axis=0))
    return top + jnp.log(jnp.sum(jnp.exp(beta * (r - top)), axis=0)) / beta


class RobustPlanner(eqx.Module):
    """The planner's settings (see the module docstring).

    - `limits`, `indicators` (the constraining ones of `PLAN_INDICATORS`; default rollover and
      the semitrailer's lane); `tail_indicators`: the ones the fail-safe tail counts;
      `plan_offset`: optimise the lateral offset (else speed only);
    - `interval` [s] (1): decision period, also the knot spacing; `horizon` [s] (5);
      `tail` [s] (3): the fail-safe tail predicted after the horizon; `dt` [s] (0.1): save
      step of the predictions;
    - `target` [-] (0.9): the risk the plan must keep under; `alpha` [-] (0.9): CVaR level;
      `beta` [-] (80): smooth-maximum sharpness; `failed_ratio` [-] (2);
    - `decel_max`, `accel_max` [m/s^2] (1.5, 0.5); `min_speed` [m/s] (5);
      `offset_max` [m] (1.0): the largest offset either way;
    - `v_ref` [m/s] (the scenario's top speed when None), `accel_ref` [m/s^2] (0.5),
      `offset_rate_ref` [m/s] (0.5), `comfort` (0.05), `centring` (0.01), `penalty` (1000);
    - `iterations` (8) Adam steps per decision at `learning_rate` (0.3, in theta);
    - `step` [s] (0.05): the predictions' longest fixed RK4 step (`rk4_scan`; a divisor of
      `dt`; `fitted` shortens it where RK4 would be unstable at the scenario's top speed);
      None: the true plants' adaptive solver at `rtol`, `atol` [-, state units] (1e-4,
      1e-6). On the increasing curve the fixed steps' iteration costs 0.57-0.72 of the
      adaptive one's, for the same plan (the guide's planning page);
    - `switches`: None, or (set by `shared`) `indicators` and `plan_offset` as an array.
    """

    limits: Limits = eqx.field(default_factory=Limits)
    indicators: tuple[str, ...] = eqx.field(static=True,
                                            default=("roll_t", "roll_s", "ltr", "lane_s"))
    tail_indicators: tuple[str, ...] = eqx.field(static=True,
                                                 default=("roll_t", "roll_s", "ltr"))
    plan_offset: bool = eqx.field(static=True, default=True)
    interval: float = eqx.field(static=True, default=1.0)
    horizon: float = eqx.field(static=True, default=5.0)
    tail: float = eqx.field(static=True, default=3.0)
    dt: float = eqx.field(static=True, default=0.1)
    target: jax.Array = eqx.field(converter=_f, default=0.9)
    alpha: float = eqx.field(static=True, default=0.9)
    beta: float = eqx.field(static=True, default=80.0)
    failed_ratio: float = eqx.field(static=True, default=2.0)
    decel_max: jax.Array = eqx.field(converter=_f, default=1.5)
    accel_max: jax.Array = eqx.field(converter=_f, default=0.5)
    min_speed: jax.Array = eqx.field(converter=_f, default=5.0)
    offset_max: jax.Array = eqx.field(converter=_f, default=1.0)
    v_ref: float | None = eqx.field(static=True, default=None)
    accel_ref: float = eqx.field(static=True, default=0.5)
    offset_rate_ref: float = eqx.field(static=True, default=0.5)
    comfort: float = eqx.field(static=True, default=0.05)
    centring: float = eqx.field(static=True, default=0.01)
    penalty: float = eqx.field(static=True, default=1000.0)
    iterations: int = eqx.field(static=True, default=8)
    learning_rate: float = eqx.field(static=True, default=0.3)
    step: float | None = eqx.field(static=True, default=0.05)
    rtol: float = eqx.field(static=True, default=1e-4)
    atol: float = eqx.field(static=True, default=1e-6)
    switches: jax.Array | None = None

    def __check_init__(self):
        unknown = [i for i in self.indicators if i not in PLAN_INDICATORS]
        if unknown or not self.indicators:
            raise ParameterError(f"RobustPlanner.indicators must be a non-empty selection of "
                                 f"{PLAN_INDICATORS}, got {self.indicators}")
        if self.switches is not None and (self.indicators != PLAN_INDICATORS
                                          or not self.plan_offset):
            raise ParameterError("RobustPlanner.switches holds the indicators and the offset "
                                 "(set by shared()): change them on the planner before "
                                 "shared(), not after")
        if [i for i in self.tail_indicators if i not in PLAN_INDICATORS]:
            raise ParameterError(f"RobustPlanner.tail_indicators must be a selection of "
                                 f"{PLAN_INDICATORS}, got {self.tail_indicators}")
        for name, unit in (("interval", "s"), ("horizon", "s"), ("dt", "s"), ("beta", "-"),
                           ("accel_ref", "m/s^2"), ("offset_rate_ref", "m/s"),
                           ("learning_rate", "-")):
            if not getattr(self, name) > 0:
                raise ParameterError(f"RobustPlanner.{name} = {getattr(self, name)} [{unit}] "
                                     f"must be > 0")
        k = self.horizon / self.interval
        if abs(round(k) - k) > 1e-9 or round(k) < 1:
            raise ParameterError(f"RobustPlanner.horizon = {self.horizon} [s] must be a whole "
                                 f"number (>= 1) of intervals of {self.interval} [s]")
        if not self.tail >= 0 or abs(round(self.tail / self.dt) * self.dt - self.tail) > 1e-9:
            raise ParameterError(f"RobustPlanner.tail = {self.tail} [s] must be >= 0 and a "
                                 f"multiple of dt = {self.dt} [s]")
        if self.step is not None and (not self.step > 0 or abs(
                round(self.dt / self.step) * self.step - self.dt) > 1e-9):
            raise ParameterError(f"RobustPlanner.step = {self.step} [s] must be > 0 and divide "
                                 f"dt = {self.dt} [s] (or None: the adaptive solver)")
        if abs(round(self.interval / self.dt) * self.dt - self.interval) > 1e-9:
            raise ParameterError(f"RobustPlanner.interval = {self.interval} [s] must be a "
                                 f"multiple of dt = {self.dt} [s]")
        if not 0.0 <= self.alpha < 1.0:
            raise ParameterError(f"RobustPlanner.alpha = {self.alpha} [-] must lie in [0, 1)")
        if self.iterations < 1:
            raise ParameterError(f"RobustPlanner.iterations = {self.iterations} must be >= 1")
        for name, unit in (("target", "-"), ("decel_max", "m/s^2"), ("accel_max", "m/s^2"),
                           ("min_speed", "m/s"), ("offset_max", "m")):
            v = getattr(self, name)
            if _concrete(v) and not float(v) > 0:
                raise ParameterError(f"RobustPlanner.{name} = {float(v)} [{unit}] must be > 0")

    @property
    def knots(self) -> int:
        return round(self.horizon / self.interval) + 1

    def selected(self) -> jax.Array:
        """`(5,)` 1.0 for the constraining indicators, else 0.0."""
        if self.switches is not None:
            return self.switches[:-1]
        return jnp.array([float(i in self.indicators) for i in PLAN_INDICATORS])

    def shared(self) -> "RobustPlanner":
        """The same planner with its `indicators` and `plan_offset` held as an array
        (`switches`) rather than in the compiled structure: planners that differ only in
        those share one compilation (`plan_run` compiles its loop for this form), and each
        decides as before."""
        if self.switches is not None:
            return self
        return dataclasses.replace(self, indicators=PLAN_INDICATORS, plan_offset=True,
                                   switches=jnp.append(self.selected(),
                                                       float(self.plan_offset)))

    # -- the plan from theta ----------------------------------------------------------------
    def theta_hold(self, dtype: Any = float) -> jax.Array:
        """`(2, K - 1)` the theta of a plan that holds speed and offset."""
        share = self.decel_max / (self.decel_max + self.accel_max)
        return jnp.stack([jnp.full(self.knots - 1, jnp.log(share / (1 - share))),
                          jnp.zeros(self.knots - 1)]).astype(dtype)

    def moved_on(self, theta, brake: float = 0.9) -> jax.Array:
        """`theta` one period on, its new last knot braking at `brake` times `decel_max`
        (holding the speed without a tail), its offset held. With `brake` = 1 (to round-off)
        it is the plan just kept followed by the first second of its fail-safe tail: the
        fallback candidate, safe if that plan was and the models are right. The search
        starts from `brake` = 0.9, where the sigmoid is not saturated (from the tail's full
        braking a few Adam steps cannot bring that knot back)."""
        share = (1.0 - brake) * self.decel_max / (self.decel_max + self.accel_max)
        share = jnp.maximum(share, 1e-6)
        last = jnp.log(share / (1 - share)) if self.tail > 0 else theta[0, -1]
        return jnp.concatenate([theta[:, 1:], jnp.stack([last, theta[1, -1]])[:, None]],
                               axis=1)

    def plan(self, theta, v0, d0, v_max) -> Plan:
        """The `Plan` of `theta` `(2, K - 1)` from the speed `v0` [m/s] and offset `d0` [m]
        in force now, the speed at most `v_max` [m/s]."""
        floor = jnp.minimum(self.min_speed, v0)

        def up(v, th):
            # the braking bound shrinks to what reaches the floor: no flat, gradient-free
            # stretch of theta below it (a plain clip there left a plan at the floor stuck)
            lo = jnp.maximum(-self.decel_max, (floor - v) / self.interval)
            v = jnp.minimum(v + (lo + (self.accel_max - lo) * jax.nn.sigmoid(th))
                            * self.interval, v_max)
            return v, v

        _, v = jax.lax.scan(up, v0, theta[0])
        gain = (float(self.plan_offset) if self.switches is None
                else self.switches[-1].astype(theta.dtype))
        d = self.offset_max * jnp.tanh(theta[1]) * gain
        return Plan(jnp.concatenate([jnp.reshape(v0, (1,)), v]),
                    jnp.concatenate([jnp.reshape(d0, (1,)), d]), spacing=self.interval)

    # -- risk and objective -----------------------------------------------------------------
    def predict(self, model: TractorSemitrailer, scenario: Scenario, plan: Plan, x, z, t0,
                params: TruckParams, solve: SolveConfig, route_end):
        """One model's prediction under `plan` from state `x`, controller state `z` at `t0`
        [s]: (ratios `(T, 5)`, arc length `(T,)` [m], success)."""
        assert isinstance(scenario.controller, PathFollower) and scenario.path is not None
        length = self.horizon + self.tail
        n = round(length / self.dt)
        ts = t0 + jnp.linspace(0.0, length, n + 1, dtype=x.dtype)
        ctrl = Resumed(self.with_tail(plan).controller(scenario.controller, t0), z)
        tr = simulate(model, scenario, params, solve=self.prediction_solve(solve), x0=x, ts=ts,
                      controller=ctrl, throw=False, validate=False, outputs=True)
        assert tr.path is not None
        ratio = plan_ratios(tr, params, self.limits, scenario.path.lane_width)
        on_route = jnp.cumprod(tr.path.s <= route_end).astype(bool)
        counted = on_route[:, None] & ((ts <= t0 + self.horizon + 0.5 * self.dt)[:, None]
                                       | self._in_tail()[None, :])
        return jnp.where(counted, ratio, 0.0), tr.path.s, tr.success

    def prediction_solve(self, solve: SolveConfig) -> SolveConfig:
        """The predictions' `SolveConfig`: fixed RK4 steps of `step` over the horizon and the
        tail (`scan_stages`), or `solve` at the planner's tolerances when `step` is None."""
        if self.step is None:
            return solve.replace(rtol=self.rtol, atol=self.atol)
        # the stages as a loop: the field and its derivative are compiled once, not four times
        return solve.replace(solver=RK4(), dt0=self.step, scan_stages=True,
                             fixed_steps=round((self.horizon + self.tail) / self.step))

    def fitted(self, scenario: Scenario, models: TruckParams) -> "RobustPlanner":
        """This planner with `step` shortened, where needed, to the longest divisor of `dt`
        at which RK4 stays stable for the tyres' slip relaxation at the scenario's top speed:
        the relaxation's rate v / sigma times the step at most 2.5, inside RK4's real-axis
        bound 2.79 (at 45 km/h with sigma = 0.3 m the rate is 42 1/s, the fastest mode of
        the closed loop). Unchanged with `step` None, or when the scenario's speed or the
        models' `sigma` are traced."""
        sigma = models.axles.sigma
        v = top_speed(scenario)
        if self.step is None or not _concrete(sigma) or not v > 0:
            return self
        n = math.ceil(self.dt / min(self.step, 2.5 * float(jnp.min(sigma)) / v) - 1e-9)
        return self if n == round(self.dt / self.step) else dataclasses.replace(
            self, step=self.dt / n)

    def _in_tail(self) -> jax.Array:
        return jnp.array([i in self.tail_indicators for i in PLAN_INDICATORS])

    def with_tail(self, plan: Plan) -> Plan:
        """`plan` followed by the fail-safe tail: braking at `decel_max` from its last speed
        (not below `min_speed`) with its last offset held, for `tail` [s]."""
        k = math.ceil(self.tail / self.interval - 1e-9)
        if k == 0:
            return plan
        last = plan.speed[-1]
        brake = jnp.maximum(last - self.decel_max * self.interval * jnp.arange(1, k + 1),
                            jnp.minimum(self.min_speed, last))
        return Plan(jnp.concatenate([plan.speed, brake]),
                    jnp.concatenate([plan.offset, jnp.full(k, plan.offset[-1])]),
                    spacing=plan.spacing)

    def risk(self, model, scenario, plan, x, z, t0, models: TruckParams,
             solve: SolveConfig, route_end) -> PlanRisk:
        """The `PlanRisk` of `plan` over the bank `models` (member 0 the nominal model)."""
        ratio, s, ok = jax.vmap(self.predict, in_axes=(None, None, None, None, None, None, 0,
                                                       None, None))(
            model, scenario, plan, x, z, t0, models, solve, route_end)
        peak = _smooth_max(jnp.nan_to_num(jnp.moveaxis(ratio, 1, 0), nan=0.0), self.beta)
        peak = jnp.where(ok[:, None], peak, self.failed_ratio)
        risk = jax.vmap(lambda r: cvar(r, self.alpha), in_axes=1)(peak)
        progress = jnp.nan_to_num(s[0, round(self.horizon / self.dt)] - s[0, 0])
        return PlanRisk(risk=risk, peak=peak, progress=progress, ok=jnp.asarray(ok))

    def objective(self, plan: Plan, pr: PlanRisk, v_ref) -> tuple[jax.Array, jax.Array]:
        """(objective, the largest excess of a constraining risk over `target`)."""
        excess = jnp.maximum(pr.risk - self.target, 0.0) * self.selected().astype(pr.risk.dtype)
        acc = jnp.diff(plan.speed) / self.interval / self.accel_ref
        rate = jnp.diff(plan.offset) / self.interval / self.offset_rate_ref
        cost = (-pr.progress / (v_ref * self.horizon)
                + self.comfort * (jnp.mean(acc**2) + jnp.mean(rate**2))
                + self.centring * jnp.mean((plan.offset / self.offset_max) ** 2)
                + self.penalty * jnp.sum(excess**2))
        return cost, jnp.max(excess)


def check_period(planner: RobustPlanner, scenario: Scenario) -> None:
    """The decision period must be a whole number of the scenario's save steps."""
    m = planner.interval / scenario.dt_save
    if abs(round(m) - m) > 1e-9:
        raise ParameterError(f"RobustPlanner.interval = {planner.interval} [s] must be a "
                             f"multiple of the scenario's dt_save = {scenario.dt_save} [s]")


def top_speed(scenario: Scenario) -> float:
    """The scenario's highest target speed [m/s] (its driver's speed profile)."""
    assert isinstance(scenario.controller, PathFollower)
    return float(jnp.max(scenario.controller.speed.v)) if _concrete(
        scenario.controller.speed.v) else math.nan
