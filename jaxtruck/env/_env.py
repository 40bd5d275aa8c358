"""The functional environment (`TruckEnv`): path following with speed choice on a closed-loop
scenario, as pure functions over pytrees in the shape of gymnax's API,

    obs, state = env.reset(key, params)
    obs, state, reward, done, info = env.step(key, state, action, params)

that `jax.jit`, `jax.vmap` (over trucks and over parameter sets) and differentiate. A step
holds the action for `dt` seconds and integrates the same closed loop as `simulate` (by
calling it): fixed-step RK4 by default, any `SolveConfig` on request.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp

from .._core import as_float as _f
from .._errors import InputError
from .._types import AnyArray, Float
from ..model import I_VX, SL_ANGLES, ParameterError, TractorSemitrailer, TruckParams
from ..model._tyre_choice import tyre_model
from ..safety import Limits, lane_ratios
from ..sim import (
    RK4,
    AbstractController,
    PathFollower,
    Resumed,
    Scenario,
    SolveConfig,
    get_scenario,
    path_outputs,
    simulate,
)
from ..uncertainty import AbstractDistribution


ACTION_NAMES = ("steer_rate", "accel")
"""The action vector, each entry in [-1, 1] (clipped): `steer_rate` times `Bounds.steer_rate`
[rad/s] is added to the road-wheel angle's rate; `accel` times `Bounds.accel` (> 0) or
`Bounds.decel` (< 0) [m/s^2] is the rate of the speed offset added to the target speed."""

PREVIEW = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0)
"""[m] the distances ahead of the tractor along the path at which the observation previews
the path's curvature (default)."""


def obs_names(preview=PREVIEW) -> tuple[str, ...]:
    """The observation vector's entries (SI units, see `OBS_UNITS`) for curvature previews at
    the distances `preview` [m]."""
    return ("lateral_t", "lateral_s", "heading_error", "articulation", "vx", "vy",
            "yaw_rate_t", "yaw_rate_s", "roll_t", "roll_s", "roll_rate_t", "roll_rate_s",
            "ltr_t", "ltr_s", "lane_margin_t", "lane_margin_s", "delta", "speed_offset",
            "target_speed", "progress") + tuple(f"curvature_{d:g}m" for d in preview)


OBS_NAMES = obs_names()
"""The observation entries with the default preview."""

OBS_UNITS = {"lateral_t": "m", "lateral_s": "m", "heading_error": "rad",
             "articulation": "rad", "vx": "m/s", "vy": "m/s", "yaw_rate_t": "rad/s",
             "yaw_rate_s": "rad/s", "roll_t": "rad", "roll_s": "rad", "roll_rate_t": "rad/s",
             "roll_rate_s": "rad/s", "ltr_t": "-", "ltr_s": "-", "lane_margin_t": "m",
             "lane_margin_s": "m", "delta": "rad", "speed_offset": "m/s",
             "target_speed": "m/s", "progress": "-", "curvature": "1/m"}
"""The unit of each observation entry (`curvature` for every `curvature_<d>m`)."""


class Bounds(eqx.Module):
    """What a full action (+-1) commands: `steer_rate` [rad/s] added to the road-wheel angle's
    rate (default 0.25), `accel` / `decel` [m/s^2] the rate of rise / fall of the speed offset
    (defaults 0.5 / 1.5, the planner's); the road-wheel angle stays within the pure pursuit's
    `delta_max`."""

    steer_rate: jax.Array = eqx.field(converter=_f, default=0.25)
    accel: jax.Array = eqx.field(converter=_f, default=0.5)
    decel: jax.Array = eqx.field(converter=_f, default=1.5)


class Rewards(eqx.Module):
    """The reward of one step (all weights are differentiable parameters):

        r = progress * ds / (v_ref dt) - roll * h(max roll ratio) - ltr * h(max |LTR| ratio)
            - lane * h(max lane ratio) - lift * (lifted wheels) - action * |a|^2
            - failure * [the step failed]

    with ds [m] the tractor's progress along the path, v_ref [m/s] the scenario's entry
    speed (so about 1 a step at that speed), the ratios those of `safety.severity` (roll /
    roll limit, |LTR| / LTR limit, 1 - lane margin / centred margin) and h(r) = max(r - soft,
    0)^2 a hinge that starts at `soft` (default 0.8) of each limit. The lift-off count is
    not differentiable (it is a flag per wheel); LTR's term is, and grows before lift-off."""

    progress: jax.Array = eqx.field(converter=_f, default=1.0)
    roll: jax.Array = eqx.field(converter=_f, default=10.0)
    ltr: jax.Array = eqx.field(converter=_f, default=10.0)
    lane: jax.Array = eqx.field(converter=_f, default=1.0)
    lift: jax.Array = eqx.field(converter=_f, default=1.0)
    action: jax.Array = eqx.field(converter=_f, default=0.01)
    failure: jax.Array = eqx.field(converter=_f, default=100.0)
    soft: jax.Array = eqx.field(converter=_f, default=0.8)


class EnvParams(eqx.Module):
    """The environment's parameters (a pytree: vmap over sets, differentiate): the truck's
    `truck` (a `TruckParams`; an episode's truck is this one, moved by the randomisation's
    draw), the reward's weights `rewards`, the indicators' `limits` and the action `bounds`."""

    truck: TruckParams
    rewards: Rewards = eqx.field(default_factory=Rewards)
    limits: Limits = eqx.field(default_factory=Limits)
    bounds: Bounds = eqx.field(default_factory=Bounds)


class EnvState(eqx.Module):
    """An episode's state: the flat vehicle state `x`, the controller state `z` (road-wheel
    angle [rad], PI integral [m], speed offset [m/s]), the time `t` [s], the step count
    `steps`, the tractor's arc length `s` [m], the episode's truck `truck`, and whether the
    episode has ended (`done`)."""

    x: Float[AnyArray, " n"]
    z: Float[AnyArray, " 3"]
    t: AnyArray
    steps: AnyArray
    s: AnyArray
    truck: TruckParams
    done: AnyArray


class Assisted(AbstractController):
    """The controller a step holds: the scenario's path follower (pure pursuit and PI slip
    control to the speed profile) with the action's corrections, or with `assist=False` the
    action alone (no steering of its own, the PI slip control to the entry speed plus the
    offset). Controller state (delta, PI integral, speed offset). With a zero action and
    `assist=True` it is the `PathFollower` exactly."""

    follower: PathFollower
    action: Float[AnyArray, " 2"]
    bounds: Bounds
    v_entry: AnyArray
    assist: bool = eqx.field(static=True, default=True)

    def init(self, x0, params):
        return jnp.zeros(3, x0.dtype)

    def __call__(self, t, x, z, params):
        u, rates, _ = self.drive(x, z, params)
        return u, rates

    def drive(self, x, z, params):
        """(inputs, controller-state rates, the follower's target speed [m/s] at the
        reference point): the call's outputs and the target, from one path projection."""
        f, b = self.follower, self.bounds
        delta, integral, dv = z[0], z[1], z[2]
        a = jnp.clip(self.action, -1.0, 1.0).astype(x.dtype)
        px, py, wheelbase = f.reference_point(x, params)
        delta_cmd, s, _ = f.pursuit.command(f.path, px, py, x[SL_ANGLES][2], x[I_VX], wheelbase)
        target = f.speed(s)
        if self.assist:
            rate, base = f.pursuit.actuator(delta, delta_cmd), target
        else:
            rate, base = jnp.zeros_like(delta), self.v_entry.astype(x.dtype)
        rate = rate + b.steer_rate * a[0]
        dmax = f.pursuit.delta_max
        rate = jnp.where(((delta >= dmax) & (rate > 0)) | ((delta <= -dmax) & (rate < 0)),
                         0.0, rate)
        kappa, dI = f.pi(jnp.maximum(base + dv, 0.0) - x[I_VX], integral)
        ddv = jnp.where(a[1] > 0, b.accel, b.decel) * a[1]
        u = jnp.stack([delta, kappa, kappa]).astype(x.dtype)
        return u, jnp.stack([rate, dI, ddv]).astype(x.dtype), target


def _scenario(scenario) -> Scenario:
    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    if not isinstance(sc, Scenario) or sc.path is None or not isinstance(sc.controller,
                                                                          PathFollower):
        raise InputError(f"TruckEnv needs a closed-loop scenario (a PathFollower on a path), "
                         f"got {getattr(sc, 'name', sc)!r}")
    return sc


_B = ("vx", "vy", "x_t", "y_t", "x_s", "y_s", "roll_rate_t", "pitch_rate_t", "yaw_rate_t",
      "roll_rate_s", "pitch_rate_s", "yaw_rate_s", "roll_t", "pitch_t", "yaw_t", "roll_s",
      "pitch_s", "yaw_s")  # the first states of every axle layout (`model.state_names`)
_I = {n: i for i, n in enumerate(_B)}


def _tree_where(c, a, b):
    return jax.tree.map(lambda u, v: jnp.where(c, u, v), a, b)


class TruckEnv(eqx.Module):
    """Path following with speed choice on a closed-loop `scenario` (a name of `SCENARIOS`
    with a path, or a `Scenario` such as `route(x, y)`): the truck starts in straight running
    at the scenario's entry speed and an episode ends when the tractor reaches the route's
    end (complete), after `max_steps` steps (truncated) or when the step fails (a non-finite
    state, a roll angle beyond `roll_failure` [rad], a unit a whole lane width outside its
    lane, or a speed below `v_stall` [m/s]).

    - Actions (`ACTION_NAMES`, `(2,)` in [-1, 1]) held for `dt` [s] (default 0.1): with
      `assist=True` (default) corrections to the scenario's path follower; with `False` the
      steering rate and the speed offset alone. Zero actions with `assist=True` drive the
      scenario's own closed loop.
    - Observation: `obs_names(preview)` in SI units (`OBS_UNITS`).
    - Reward: `Rewards`. Physics: the model `model` (default the linear tyre; `tyres` names
      another, as `jaxtruck --tyres` does), integrated by `simulate` with `solve` (default
      fixed-step RK4 of `dt_sim` = 0.01 s, its stages as a loop: `SolveConfig.scan_stages`).
      With `randomise` (a distribution, e.g.
      `Uniform.relative(...)` or a fit's `FitResult.distribution()`) each `reset` draws the
      episode's truck: `params.truck` moved by the draw's offset from the distribution's
      nominal values (so the draw is the distribution's own when `params.truck` is its
      `params`, and differentiable in `params.truck`).
    """

    scenario: Scenario
    model: TractorSemitrailer
    solve: SolveConfig
    randomise: AbstractDistribution | None
    dt: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    preview: tuple[float, ...] = eqx.field(static=True)
    assist: bool = eqx.field(static=True)
    roll_failure: float = eqx.field(static=True)
    v_stall: float = eqx.field(static=True)
    route_end: float = eqx.field(static=True)

    def __init__(self, scenario: str | Scenario = "increasing-curve", *, model=None,
                 tyres=None, dt=0.1, dt_sim=0.01, solve=None, randomise=None, preview=PREVIEW,
                 assist=True, max_steps=None, roll_failure=math.radians(12.0), v_stall=1.0):
        self.scenario = _scenario(scenario)
        if model is not None and tyres is not None:
            raise InputError("TruckEnv: give model or tyres, not both")
        self.model = (TractorSemitrailer(tyre=tyre_model(tyres)) if tyres is not None
                      else TractorSemitrailer() if model is None else model)
        for name, v, unit in (("dt", dt, "s"), ("dt_sim", dt_sim, "s"),
                              ("roll_failure", roll_failure, "rad"), ("v_stall", v_stall, "m/s")):
            if not (isinstance(v, (int, float)) and v > 0):
                raise ParameterError(f"TruckEnv: {name} = {v!r} [{unit}] must be a number > 0")
        n_sub = round(dt / dt_sim)
        if solve is None and not (n_sub >= 1 and abs(n_sub * dt_sim - dt) < 1e-9 * dt):
            raise ParameterError(f"TruckEnv: dt = {dt} [s] must be a whole number of dt_sim = "
                                 f"{dt_sim} [s] steps")
        # the stages as a loop: the gradient of a step compiles in less than half the time,
        # for a few per cent more run time (`benchmarks/bench_stages.py`)
        self.solve = (SolveConfig(solver=RK4(), dt0=dt / n_sub, fixed_steps=n_sub,
                                  scan_stages=True) if solve is None else solve)
        if randomise is not None and not isinstance(randomise, AbstractDistribution):
            raise InputError(f"TruckEnv: randomise must be a distribution, got {randomise!r}")
        self.randomise = randomise
        self.dt, self.preview, self.assist = float(dt), tuple(map(float, preview)), bool(assist)
        self.max_steps = (math.ceil(1.5 * self.scenario.duration / dt - 1e-9)
                          if max_steps is None else int(max_steps))
        if self.max_steps < 1:
            raise ParameterError(f"TruckEnv: max_steps = {max_steps} must be >= 1")
        self.roll_failure, self.v_stall = float(roll_failure), float(v_stall)
        self.route_end = float(self.scenario.route_end)  # type: ignore[arg-type]

    # hashed and compared by identity, as gymnax's environments are, so that
    # `jax.jit(env.step)` works (the environment's arrays are then constants of the trace)
    def __hash__(self):
        return id(self)

    def __eq__(self, other):
        return self is other

    @property
    def obs_names(self) -> tuple[str, ...]:
        return obs_names(self.preview)

    @property
    def num_actions(self) -> int:
        return len(ACTION_NAMES)

    @property
    def default_params(self) -> EnvParams:
        """`EnvParams` of the nominal truck (the randomisation's `params` with one)."""
        truck = TruckParams.nominal() if self.randomise is None else self.randomise.params
        return EnvParams(truck=truck)

    def _controller(self, action, params: EnvParams) -> Assisted:
        follower = self.scenario.controller
        assert isinstance(follower, PathFollower)
        return Assisted(follower, jnp.asarray(action), params.bounds, self.scenario.speed,
                        self.assist)

    def _measure(self, x, z, truck, params: EnvParams):
        """(observation, indicator ratios `(4,)`, lifted wheels, lane margins `(2,)`, s)."""
        path = self.scenario.path
        assert path is not None
        u, _, target = self._controller(jnp.zeros(2, x.dtype), params).drive(x, z, truck)
        out = self.model.outputs(x, u, truck)
        po = path_outputs(path, x, truck)
        # the heading here and the curvature at the preview distances, one traced lookup
        _, _, heading, kappa = jax.vmap(path.frame)(
            po.s + jnp.asarray((0.0,) + tuple(self.preview), x.dtype))
        d = x[_I["yaw_t"]] - heading[0]
        err = jnp.arctan2(jnp.sin(d), jnp.cos(d))
        ahead = kappa[1:]
        obs = jnp.concatenate([
            po.lateral, jnp.stack([err, x[_I["yaw_t"]] - x[_I["yaw_s"]]]),
            x[jnp.array([_I[n] for n in ("vx", "vy", "yaw_rate_t", "yaw_rate_s", "roll_t",
                                        "roll_s", "roll_rate_t", "roll_rate_s")])],
            out.LTR, po.lane_margin,
            jnp.stack([z[0], z[2], target,
                       po.s / self.route_end]), ahead]).astype(x.dtype)
        lim = params.limits
        lane = lane_ratios(po.lane_margin, truck, path.lane_width)
        roll = jnp.abs(x[jnp.array([_I["roll_t"], _I["roll_s"]])])
        ratios = jnp.concatenate([roll / lim.roll, jnp.max(jnp.abs(out.LTR))[None] / lim.ltr,
                                  jnp.max(lane)[None]])
        return obs, ratios, jnp.sum(out.lift_off), po.lane_margin, po.s

    def reset(self, key, params: EnvParams):
        """(observation, `EnvState`) at the start of an episode; `key` draws the truck when
        the environment randomises."""
        truck = params.truck
        if self.randomise is not None:
            d = self.randomise
            draw = d.sample_values(key, 1)[0]
            truck = truck.with_values(d.names, truck.values(d.names) + (draw - d.nominal))
        x = jnp.asarray(self.scenario.initial_state(truck))
        z = jnp.zeros(3, x.dtype)
        obs, _, _, _, s = self._measure(x, z, truck, params)
        zero = jnp.zeros((), x.dtype)
        return obs, EnvState(x=x, z=z, t=zero, steps=jnp.zeros((), jnp.int32), s=s,
                             truck=truck, done=jnp.zeros((), bool))

    def step(self, key, state: EnvState, action, params: EnvParams):
        """(observation, state, reward, done, info) after holding `action` for `dt`. A state
        already done stays as it is (reward 0): reset it, or use `AutoReset`. `info`:
        `terminated`, `truncated`, `complete`, `failed` (bools), `ratios` `(4,)` (the
        indicators of `safety.INDICATORS` after the step), `lift_off` (lifted wheels)."""
        del key  # (the dynamics are deterministic; kept for the API)
        truck, dtype = state.truck, state.x.dtype
        action = jnp.asarray(action, dtype)
        ctrl = self._controller(action, params)
        ts = jnp.stack([state.t, state.t + self.dt]).astype(dtype)
        tr = simulate(self.model, self.scenario, truck, solve=self.solve, x0=state.x, ts=ts,
                      controller=Resumed(ctrl, state.z), throw=False, validate=False,
                      outputs=False)
        ok = tr.success & jnp.all(jnp.isfinite(tr.z))
        x, z = jnp.where(ok, tr.x[-1], state.x), jnp.where(ok, tr.z[-1], state.z)
        obs, ratios, lifted, margin, s = self._measure(x, z, truck, params)
        w, lim = params.rewards, params.limits
        failed = (~ok | ~jnp.all(jnp.isfinite(ratios))
                  | (jnp.max(ratios[:2]) * lim.roll > self.roll_failure)
                  | (jnp.min(margin) < -self.scenario.path.lane_width)  # type: ignore[union-attr]
                  | (x[I_VX] < self.v_stall))
        complete = s >= self.route_end
        steps = state.steps + 1
        terminated = failed | complete
        truncated = (steps >= self.max_steps) & ~terminated
        hinge = jnp.maximum(ratios - w.soft, 0.0) ** 2
        v_ref = self.scenario.speed
        reward = (w.progress * (s - state.s) / (v_ref * self.dt)
                  - w.roll * jnp.max(hinge[:2]) - w.ltr * hinge[2] - w.lane * hinge[3]
                  - w.lift * lifted - w.action * jnp.sum(jnp.clip(action, -1, 1) ** 2))
        # a failed step (e.g. a non-physical truck) earns the failure's penalty alone
        reward = jnp.where(jnp.isfinite(reward), reward, 0.0) - w.failure * failed
        obs = jnp.where(jnp.isfinite(obs), obs, 0.0)
        new = EnvState(x=x, z=z, t=state.t + self.dt, steps=steps, s=s, truck=truck,
                       done=terminated | truncated)
        was = state.done
        new = _tree_where(was, state, new)
        info = {"terminated": terminated & ~was, "truncated": truncated & ~was,
                "complete": complete & ~was, "failed": failed & ~was, "ratios": ratios,
                "lift_off": lifted}
        return (obs, new, jnp.where(was, 0.0, reward).astype(dtype), new.done, info)


class AutoReset(eqx.Module):
    """`env` with an automatic reset: a step that ends an episode returns the next episode's
    first observation and state (drawn with the step's key), the reward and `done` of the
    step that ended it, and that step's own observation in `info["final_obs"]`. The reset
    does not depend on the state before it, so gradients of the earlier steps pass."""

    env: TruckEnv

    def reset(self, key, params: EnvParams):
        return self.env.reset(key, params)

    def step(self, key, state: EnvState, action, params: EnvParams):
        k_step, k_reset = jax.random.split(key)
        obs, new, reward, done, info = self.env.step(k_step, state, action, params)
        obs_r, state_r = self.env.reset(k_reset, params)
        info = dict(info, final_obs=obs)
        return (jnp.where(done, obs_r, obs), _tree_where(done, state_r, new), reward, done,
                info)

    @property
    def default_params(self) -> EnvParams:
        return self.env.default_params

    @property
    def obs_names(self) -> tuple[str, ...]:
        return self.env.obs_names

    @property
    def num_actions(self) -> int:
        return self.env.num_actions
