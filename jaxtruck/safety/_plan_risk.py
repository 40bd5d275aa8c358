"""The risk of a plan as a user-facing result: its value (`plan_risk`) and its gradients with
respect to the plan and to the models' parameters (`risk_gradients`): what would make this
plan unsafe, and which uncertain parameter drives the risk."""

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .._errors import InputError
from ..model import TractorSemitrailer, TruckParams
from ..sim import PathFollower, Scenario, SolveConfig
from ..sim._config import solve_config
from ._adaptation import _batch_size
from ._planning import Plan, PlanRisk, RobustPlanner


class RiskGradients(NamedTuple):
    """`risk_gradients`' result: `risk` `(5,)` the CVaR of each of `PLAN_INDICATORS`;
    `wrt_plan` a `Plan` whose `speed` and `offset` are `(5, K)`: d risk_i / d knot [1/(m/s)],
    [1/m]; `wrt_params` a `TruckParams` of `(5,)` leaves: d risk_i / d parameter when the
    parameter moves by the same amount in every model (SI units: per kg, per m, ...);
    `wrt_models` the same per model, `(5, M)` leaves."""

    risk: jax.Array
    wrt_plan: Plan
    wrt_params: TruckParams
    wrt_models: TruckParams


def _setup(scenario, models, x0, z0, planner, solve):
    if not isinstance(scenario.controller, PathFollower) or scenario.path is None:
        raise InputError(f"the plan's risk needs a closed-loop scenario (a PathFollower on a "
                         f"path); {scenario.name!r} has {type(scenario.controller).__name__}")
    _batch_size(models, "models")
    nominal = jax.tree.map(lambda a: a[0], models)
    x0 = scenario.initial_state(nominal) if x0 is None else jnp.asarray(x0)
    z0 = scenario.controller.init(x0, nominal) if z0 is None else jnp.asarray(z0)
    planner = (RobustPlanner() if planner is None else planner).fitted(scenario, models)
    return x0, z0, planner, solve_config(solve, "plan_risk", {})


def plan_risk(model: TractorSemitrailer, scenario: Scenario, plan: Plan, models: TruckParams,
              *, x0=None, z0=None, t0: float = 0.0, planner: RobustPlanner | None = None,
              solve: SolveConfig | None = None) -> PlanRisk:
    """The `PlanRisk` of `plan` from state `x0` and controller state `z0` (default the
    scenario's start) at time `t0` [s], predicted with `models` (a batch, leading axis M;
    member 0 is taken as the nominal one), with the risk measure and tolerances of `planner`."""
    x0, z0, planner, solve = _setup(scenario, models, x0, z0, planner, solve)
    return _risk(planner, model, scenario, plan, x0, z0, jnp.asarray(t0, x0.dtype), models,
                 solve, jnp.asarray(scenario.route_end))


@eqx.filter_jit
def _risk(planner: RobustPlanner, *args) -> PlanRisk:
    return planner.risk(*args)


def risk_gradients(model: TractorSemitrailer, scenario: Scenario, plan: Plan,
                   models: TruckParams, *, x0=None, z0=None, t0: float = 0.0,
                   planner: RobustPlanner | None = None,
                   solve: SolveConfig | None = None) -> RiskGradients:
    """The risk of `plan` (as `plan_risk`) and its Jacobian, by reverse mode through the
    ensemble's closed-loop solves (one backward pass per indicator)."""
    x0, z0, planner, solve = _setup(scenario, models, x0, z0, planner, solve)
    dyn, static = eqx.partition(models, eqx.is_inexact_array)
    knots = jnp.stack([plan.speed, plan.offset])
    (d_knots, d_models), value = _jacobian(planner, model, scenario, knots, plan.spacing, dyn,
                                           static, x0, z0, jnp.asarray(t0, x0.dtype), solve,
                                           jnp.asarray(scenario.route_end))
    wrt_models = eqx.combine(d_models, static)
    wrt_params = eqx.combine(jax.tree.map(lambda a: jnp.sum(a, axis=1), d_models), static)
    return RiskGradients(risk=value, wrt_plan=Plan(d_knots[:, 0], d_knots[:, 1],
                                                   spacing=plan.spacing),
                         wrt_params=wrt_params, wrt_models=wrt_models)


@eqx.filter_jit
def _jacobian(planner, model, scenario, knots, spacing, dyn, static, x0, z0, t0, solve,
              route_end):
    # one module-level function, so that a second call with the same shapes compiles nothing
    def risk(knots, dyn):
        p = Plan(knots[0], knots[1], spacing=spacing)
        r = planner.risk(model, scenario, p, x0, z0, t0, eqx.combine(dyn, static), solve,
                         route_end).risk
        return r, r

    return jax.jacrev(risk, argnums=(0, 1), has_aux=True)(knots, dyn)
