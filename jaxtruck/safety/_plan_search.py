"""One decision of the robust planner: the Adam search over the plan's theta, and the
candidate kept (see `_planning`'s module docstring)."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from ..model import TractorSemitrailer, TruckParams
from ..sim import Scenario, SolveConfig
from ._planning import Plan, PlanRisk, RobustPlanner


class Decision(NamedTuple):
    """The result of one decision: `theta` (to warm-start the next), the `plan` kept, its
    `risk` (a `PlanRisk`), `risk_start` that of the plan it started from, `objective`,
    `excess` (its largest risk above target; 0 when the plan is safe), `safe`, and
    `iterations` run."""

    theta: jax.Array
    plan: Plan
    risk: PlanRisk
    risk_start: PlanRisk
    objective: jax.Array
    excess: jax.Array
    safe: jax.Array
    iterations: jax.Array


class Context(NamedTuple):
    """What one decision optimises against: the vehicle's state `x`, controller state `z` at
    time `t0` [s], the plan in force now (`v0` [m/s], `d0` [m]), the model bank `models`
    (member 0 nominal), the solve, the route's end [m], the top speed `v_max` [m/s] and the
    progress scale `v_ref` [m/s]."""

    model: TractorSemitrailer
    scenario: Scenario
    x: jax.Array
    z: jax.Array
    t0: jax.Array
    v0: jax.Array
    d0: jax.Array
    models: TruckParams
    solve: SolveConfig
    route_end: jax.Array
    v_max: jax.Array
    v_ref: float


class Search(NamedTuple):
    """The state of one decision's search: the next iterate `theta`, Adam's `state`, the best
    candidate so far (`best`: theta, `PlanRisk`, objective, excess), the starting plan's risk
    `start`, and the iterations run `n`."""

    theta: jax.Array
    state: optax.OptState
    best: tuple
    start: PlanRisk
    n: jax.Array


def _evaluate(planner: RobustPlanner, ctx: Context, theta):
    plan = planner.plan(theta, ctx.v0, ctx.d0, ctx.v_max)
    pr = planner.risk(ctx.model, ctx.scenario, plan, ctx.x, ctx.z, ctx.t0, ctx.models,
                      ctx.solve, ctx.route_end)
    cost, excess = planner.objective(plan, pr, ctx.v_ref)
    return cost, (pr, excess)


def _gradient_step(planner, ctx, theta, state):
    (cost, (pr, excess)), g = jax.value_and_grad(
        lambda th: _evaluate(planner, ctx, th), has_aux=True)(theta)
    upd, state = optax.adam(planner.learning_rate).update(jnp.nan_to_num(g), state, theta)
    return optax.apply_updates(theta, upd), state, (theta, pr, cost, excess)


def _better(cand, best):
    # a safe candidate beats an unsafe one; otherwise the lower (penalised) objective wins
    c_safe, b_safe = cand[3] <= 0.0, best[3] <= 0.0
    return jnp.where(c_safe == b_safe, cand[2] < best[2], c_safe)


def search_start(planner: RobustPlanner, ctx: Context, theta0, fallback=None) -> Search:
    """The search before its first iteration: Adam's state at `theta0`, and the `fallback`
    plan's theta (default `theta0`) evaluated as the first candidate, not stepped from; its
    risk is the start's. Traceable."""
    fallback = theta0 if fallback is None else fallback
    cost, (pr, excess) = _evaluate(planner, ctx, fallback)
    return Search(jnp.asarray(theta0), optax.adam(planner.learning_rate).init(theta0),
                  (fallback, pr, cost, excess), pr, jnp.asarray(0))


def search_step(planner: RobustPlanner, ctx: Context, search: Search) -> Search:
    """One iteration: a gradient step from the current iterate, which becomes a candidate
    (the first replaces the fallback unless the fallback is better). Every iteration is the
    same function, so a decision traces and compiles one gradient."""
    theta, state, cand = _gradient_step(planner, ctx, search.theta, search.state)
    take = jnp.where(search.n == 0, ~_better(search.best, cand), _better(cand, search.best))
    best = jax.tree.map(lambda a, b: jnp.where(take, a, b), cand, search.best)
    return Search(jnp.asarray(theta), state, best, search.start, search.n + 1)


def search_result(planner: RobustPlanner, ctx: Context, search: Search) -> Decision:
    """The `Decision` of a search: the best candidate's plan."""
    theta, pr, cost, excess = search.best
    return Decision(theta=theta, plan=planner.plan(theta, ctx.v0, ctx.d0, ctx.v_max), risk=pr,
                    risk_start=search.start, objective=cost, excess=excess,
                    safe=excess <= 0.0, iterations=search.n)


def decide(planner: RobustPlanner, ctx: Context, theta0, iterations: int | None = None,
           fallback=None) -> Decision:
    """One decision (traceable): `iterations` (default `planner.iterations`, at least 1)
    gradient evaluations from `theta0`, keeping the best safe candidate, the `fallback`
    theta among them when given (see the module docstring)."""
    n_iter = max(planner.iterations if iterations is None else iterations, 1)
    search = search_start(planner, ctx, theta0, fallback)
    search, _ = jax.lax.scan(lambda s, _: (search_step(planner, ctx, s), None), search, None,
                             length=n_iter)
    return search_result(planner, ctx, search)
