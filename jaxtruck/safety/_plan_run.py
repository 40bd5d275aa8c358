"""The robust planner in the loop (`plan_run`): true plants the planner does not know, each
driven by the plan that the planner re-optimises every decision period against its own models;
one `jax.lax.scan` over the decisions, vmapped over the plants and split over the devices, as
`adapt` runs the paper's rule."""

import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..model import ParameterError, TractorSemitrailer, TruckParams
from ..sim import PathFollower, Resumed, Scenario, SolveConfig, path_outputs, simulate
from ..sim._config import solve_config
from ..uncertainty._rollout import device_mesh, put_sharded, status_code, to_host
from ._adaptation import _batch_size, select_plants
from ._indicators import severity
from ._plan_search import Context, decide
from ._planning import RobustPlanner, check_period, top_speed


class PlannedRun(eqx.Module):
    """The result of `plan_run` (host arrays; a leading plant axis P).

    Along the run, at the scenario's save step: `t` `(T,)` [s], `x` `(P, T, n)` states, `z`
    `(P, T, 2)` controller states, `u` `(P, T, 3)` inputs, `target` `(P, T)` [m/s] the target
    speed, `offset` `(P, T)` [m] the planned lateral offset, `ratio` `(P, T, 4)` the plant's
    own `INDICATORS` ratios, `lane_margin` `(P, T, 2)` [m] each unit's lane margin, `s`
    `(P, T)` [m] arc length along the path.
    At each decision: `t_decision` `(K,)` [s]; `speed_plan`, `offset_plan` `(P, K, knots)`
    [m/s], [m] the plan kept; `risk`, `risk_start` `(P, K, 5)` the CVaR of each of
    `PLAN_INDICATORS` for the plan kept and for the plan it started from (the previous one
    moved on); `safe` `(P, K)` whether a safe plan was found; `excess` `(P, K)` the largest
    risk above the target; `step_status` `(P, K)` as `AdaptedRun`'s; `state_names`,
    `indicators` (the constraining ones) as used; `step` [s] the predictions' fixed step as
    used (after `RobustPlanner.fitted`; None: adaptive).
    """

    t: np.ndarray
    x: np.ndarray
    z: np.ndarray
    u: np.ndarray
    target: np.ndarray
    offset: np.ndarray
    ratio: np.ndarray
    lane_margin: np.ndarray
    s: np.ndarray
    t_decision: np.ndarray
    speed_plan: np.ndarray
    offset_plan: np.ndarray
    risk: np.ndarray
    risk_start: np.ndarray
    safe: np.ndarray
    excess: np.ndarray
    step_status: np.ndarray
    state_names: tuple[str, ...] = eqx.field(static=True)
    indicators: tuple[str, ...] = eqx.field(static=True)
    step: float | None = eqx.field(static=True, default=None)

    def state(self, name: str) -> np.ndarray:
        """`(P, T)` the state `name` along the run."""
        return self.x[..., self.state_names.index(name)]

    def select(self, plants) -> "PlannedRun":
        """The run of the plants `plants` (indices or a slice) only."""
        return select_plants(self, plants, ("t", "t_decision"))


def _plant(model, scenario, planner, nominal, models, p_true, route_end, v_max, v_ref,
           n_decisions, solve):
    """One true plant through `n_decisions` decisions (traceable)."""
    follower = scenario.controller
    x0 = scenario.initial_state(p_true)
    dtype = x0.dtype
    m = round(planner.interval / scenario.dt_save)
    t_step = jnp.linspace(0.0, planner.interval, m + 1, dtype=dtype)
    lane_width = scenario.path.lane_width

    def step(carry, k):
        x, z, theta, v0, d0 = carry
        t0 = k.astype(dtype) * planner.interval
        ctx = Context(model, scenario, x, z, t0, v0, d0, models, solve, route_end, v_max,
                      v_ref)
        # the first decision starts from a plan that holds; later ones from the last
        first = k == 0
        start = jnp.where(first, theta, planner.moved_on(theta))
        fallback = jnp.where(first, theta, planner.moved_on(theta, brake=1.0))
        dec = decide(planner, ctx, start, fallback=fallback)
        planned = dec.plan.controller(follower, t0)
        tr = simulate(model, scenario, p_true, solve=solve, x0=x, ts=t0 + t_step,
                      controller=Resumed(planned, z), throw=False, validate=False, outputs=True)
        assert tr.path is not None
        v_t, d_t = jax.vmap(planned.at)(tr.t[:-1])
        profile = jax.vmap(follower.speed)(tr.path.s[:-1])
        rec = dict(x=tr.x[:-1], z=tr.z[:-1], u=tr.u[:-1], target=jnp.minimum(profile, v_t),
                   offset=d_t, ratio=severity(tr, p_true, planner.limits, lane_width)[:-1],
                   lane_margin=tr.path.lane_margin[:-1], s=tr.path.s[:-1],
                   speed_plan=dec.plan.speed, offset_plan=dec.plan.offset,
                   risk=dec.risk.risk, risk_start=dec.risk_start.risk, safe=dec.safe,
                   excess=dec.excess, step_status=status_code(tr).astype(jnp.int32))
        return (tr.x[-1], tr.z[-1], dec.theta, dec.plan.speed[1], dec.plan.offset[1]), rec

    z0 = follower.init(x0, p_true)
    v0 = jnp.minimum(follower.target_speed(x0, nominal), v_max).astype(dtype)
    carry = (x0, z0, planner.theta_hold(dtype), v0, jnp.zeros((), dtype))
    _, rec = jax.lax.scan(step, carry, jnp.arange(n_decisions))
    flat = ("x", "z", "u", "target", "offset", "ratio", "lane_margin", "s")
    return {k: (v.reshape((-1,) + v.shape[2:]) if k in flat else v) for k, v in rec.items()}


@eqx.filter_jit
def _plan_batch(mesh, model, scenario, planner, nominal, models, plants, route_end, v_max,
                v_ref, n_decisions, solve):
    dyn, static = eqx.partition((model, scenario, planner, nominal, models), eqx.is_array)

    def local(dyn, plants, route_end):
        model, scenario, planner, nominal, models = eqx.combine(dyn, static)
        return jax.vmap(lambda p: _plant(model, scenario, planner, nominal, models, p,
                                         route_end, v_max, v_ref, n_decisions, solve))(plants)

    # the plants arrive sharded over the devices and the compiler splits the vmapped batch
    # along them (a shard_map of the planner's reverse-mode solves fails in Diffrax's
    # closure conversion)
    return local(dyn, plants, route_end)


def plan_run(model: TractorSemitrailer, scenario: Scenario, plants: TruckParams,
             models: TruckParams, *, nominal: TruckParams,
             planner: RobustPlanner | None = None, duration: float | None = None,
             devices: Sequence | None = None, solve: SolveConfig | None = None
             ) -> PlannedRun:
    """Run each true plant of `plants` (a batch, leading axis P) through `scenario` driven by
    the robust planner (see `RobustPlanner`), whose models are `nominal` (member 0) and
    `models` (a batch, leading axis N). `duration` [s]: default 1.25 times the scenario's,
    rounded up to whole decisions; `devices`: the plants are split over these; `solve`: the
    true plants' `SolveConfig` (the predictions use `RobustPlanner.prediction_solve`)."""
    solve = solve_config(solve, "plan_run", {})
    planner = RobustPlanner() if planner is None else planner
    if not isinstance(scenario.controller, PathFollower) or scenario.path is None:
        raise InputError(f"plan_run needs a closed-loop scenario (a PathFollower on a path); "
                         f"{scenario.name!r} has {type(scenario.controller).__name__}")
    check_period(planner, scenario)
    n_plants = _batch_size(plants, "plants")
    _batch_size(models, "models")
    duration = 1.25 * scenario.duration if duration is None else duration
    if not duration > 0:
        raise ParameterError(f"plan_run: duration = {duration} [s] must be > 0")
    n_decisions = math.ceil(duration / planner.interval - 1e-9)
    v_max = top_speed(scenario)
    v_ref = v_max if planner.v_ref is None else planner.v_ref
    bank = jax.tree.map(lambda a, b: jnp.concatenate([jnp.asarray(a)[None], b]),
                        nominal, models)
    planner = planner.fitted(scenario, bank)
    mesh = device_mesh(devices)
    n_dev = 1 if mesh is None else mesh.size
    idx = np.minimum(np.arange(-(-n_plants // n_dev) * n_dev), n_plants - 1)
    batch = put_sharded(jax.tree.map(lambda a: np.asarray(a)[idx], plants), mesh)
    # planners that differ only in their indicators or in planning the offset (the speed-only
    # and the full planner of a comparison) share one compilation
    out = to_host(_plan_batch(mesh, model, scenario, planner.shared(), nominal, bank, batch,
                              jnp.asarray(scenario.route_end), jnp.asarray(v_max), v_ref,
                              n_decisions, solve))
    out = jax.tree.map(lambda a: np.asarray(a)[:n_plants], out)
    n_t = out["x"].shape[1]
    return PlannedRun(t=np.arange(n_t) * scenario.dt_save,
                      t_decision=np.arange(n_decisions) * planner.interval,
                      state_names=model.state_names(nominal), indicators=planner.indicators,
                      step=planner.step, **out)


def lane_margins(scenario: Scenario, x, params: TruckParams) -> np.ndarray:
    """`(P, T, 2)` [m] each unit's lane margin along runs `x` `(P, T, n)` of plants `params`
    (a batch), from the states (for runs that did not record it)."""
    assert scenario.path is not None
    return np.asarray(_lane_margins(scenario.path, jnp.asarray(x), params))


@eqx.filter_jit
def _lane_margins(path, x, params):
    one = lambda xi, p: path_outputs(path, xi, p).lane_margin
    return jax.vmap(jax.vmap(one, in_axes=(0, None)))(x, params)

