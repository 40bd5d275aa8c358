"""The robust planner for one vehicle in real time (`OnlinePlanner`): each decision runs the
planner's compiled iterations one by one while they fit in the time budget, and when they do
not, it stops early, or keeps the last plan moved on, and says so."""

import time
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .._errors import InputError
from ..model import ParameterError, TractorSemitrailer, TruckParams
from ..sim import PathFollower, Scenario, SolveConfig
from ..sim._config import solve_config
from ._adaptation import _batch_size
from ._plan_search import Context, Decision, search_result, search_start, search_step
from ._planning import Plan, RobustPlanner, top_speed


class OnlineDecision(NamedTuple):
    """One real-time decision: the `plan` to drive, the `decision` it came from (None when no
    iteration fitted and the last plan was kept), the `iterations` run, `out_of_time`
    (fewer than the planner's iterations fitted in the budget), the `seconds` it took and a
    `message` that says what happened."""

    plan: Plan
    decision: Decision | None
    iterations: int
    out_of_time: bool
    seconds: float
    message: str


class OnlinePlanner:
    """`planner` for one vehicle on `scenario`, predicting with `models` (a batch, leading
    axis M; member 0 the nominal model), each decision within `budget` [s] (default the
    decision period). Call `warm_up(x, z)` once before driving (it compiles), then
    `decide(x, z, t0)` every period: it runs iterations while the last one's measured time
    still fits in what is left of the budget."""

    def __init__(self, model: TractorSemitrailer, scenario: Scenario, models: TruckParams, *,
                 planner: RobustPlanner | None = None, budget: float | None = None,
                 solve: SolveConfig | None = None):
        if not isinstance(scenario.controller, PathFollower) or scenario.path is None:
            raise InputError(f"OnlinePlanner needs a closed-loop scenario (a PathFollower on "
                             f"a path); {scenario.name!r} has "
                             f"{type(scenario.controller).__name__}")
        _batch_size(models, "models")
        self.planner = (RobustPlanner() if planner is None else planner).fitted(scenario, models)
        self.budget = self.planner.interval if budget is None else float(budget)
        if not self.budget >= 0:
            raise ParameterError(f"OnlinePlanner budget = {budget} [s] must be >= 0")
        self.model, self.scenario, self.models = model, scenario, models
        self.solve = solve_config(solve, "OnlinePlanner", {})
        self.v_max = top_speed(scenario)
        self.v_ref = self.v_max if self.planner.v_ref is None else self.planner.v_ref
        self._start = eqx.filter_jit(search_start)
        self._step = eqx.filter_jit(search_step)
        self._result = eqx.filter_jit(search_result)
        self.iteration_seconds = 0.0  # the last iteration's measured time
        self._theta = None
        self._last: Plan | None = None

    def reset(self) -> None:
        """Forget the last plan: the next decision starts from a plan that holds the speed
        (as at the start of a run)."""
        self._theta, self._last = None, None

    def _context(self, x, z, t0, v0, d0) -> Context:
        dtype = jnp.asarray(x).dtype
        return Context(self.model, self.scenario, jnp.asarray(x), jnp.asarray(z),
                       jnp.asarray(t0, dtype), jnp.asarray(v0, dtype), jnp.asarray(d0, dtype),
                       self.models, self.solve, jnp.asarray(self.scenario.route_end, dtype),
                       jnp.asarray(self.v_max, dtype), self.v_ref)

    def _now(self, x):
        """(theta, fallback theta, v0, d0): the warm start, the fallback and the plan in
        force now."""
        if self._last is None:
            follower = self.scenario.controller
            assert isinstance(follower, PathFollower)
            nominal = jax.tree.map(lambda a: a[0], self.models)
            v0 = jnp.minimum(follower.target_speed(jnp.asarray(x), nominal), self.v_max)
            hold = self.planner.theta_hold(jnp.asarray(x).dtype)
            return hold, hold, v0, 0.0
        return (self.planner.moved_on(self._theta),
                self.planner.moved_on(self._theta, brake=1.0), self._last.speed[1],
                self._last.offset[1])

    def warm_up(self, x, z) -> float:
        """Compile the iterations for states like `x`, `z`; returns the seconds it took."""
        t = time.perf_counter()
        theta, fallback, v0, d0 = self._now(x)
        ctx = self._context(x, z, 0.0, v0, d0)
        jax.block_until_ready(self._result(self.planner, ctx, self._step(
            self.planner, ctx, self._start(self.planner, ctx, theta, fallback))).theta)
        return time.perf_counter() - t

    def decide(self, x, z, t0) -> OnlineDecision:
        """The plan to drive from state `x`, controller state `z` at time `t0` [s]."""
        t_begin = time.perf_counter()
        theta, fallback, v0, d0 = self._now(x)
        ctx = self._context(x, z, t0, v0, d0)
        left = lambda: self.budget - (time.perf_counter() - t_begin)  # noqa: E731
        wanted = self.planner.iterations
        if self.iteration_seconds > left() and self._last is not None:
            plan = self.planner.plan(fallback, ctx.v0, ctx.d0, ctx.v_max)
            self._theta, self._last = fallback, plan
            return OnlineDecision(plan, None, 0, True, time.perf_counter() - t_begin,
                                  f"out of time: no iteration fits in {self.budget:g} s "
                                  f"(one takes {self.iteration_seconds:.3g} s); kept the "
                                  f"last plan, moved on, with its fail-safe braking")
        search = self._start(self.planner, ctx, theta, fallback)
        search = self._run(self._step, ctx, search)  # the first iteration always runs
        while int(search.n) < wanted and self.iteration_seconds <= left():
            search = self._run(self._step, ctx, search)
        dec = self._result(self.planner, ctx, search)
        self._theta, self._last = dec.theta, dec.plan
        n = int(search.n)
        short = n < wanted
        safe = ("a safe plan" if bool(dec.safe)
                else "no safe plan (kept the lowest penalised objective)")
        msg = (f"{n} of {wanted} iterations in {time.perf_counter() - t_begin:.3g} s"
               + (f" (out of time: the budget is {self.budget:g} s)" if short else "")
               + f"; {safe}")
        return OnlineDecision(dec.plan, dec, n, short, time.perf_counter() - t_begin, msg)

    def _run(self, f, ctx, *args):
        t = time.perf_counter()
        out = f(self.planner, ctx, *args)
        jax.block_until_ready(out.theta)
        self.iteration_seconds = time.perf_counter() - t
        return out
