"""Beyond the paper: the robust planner against the paper's rule, on the increasing curve at
eps 15 % (the stage `planning` of `jaxtruck paper`; `jaxtruck plan` with its defaults)."""

from ..model import PAPER_PARAMETERS, ROLL_LIMIT_DEG, TractorSemitrailer, TruckParams
from ..safety import Limits, RobustPlanner, SpeedAdaptation, compare
from ..sim import SolveConfig, get_scenario
from ..uncertainty import Uniform
from ._sizes import EPS, Sizes, Study, timed


@timed
def planning_study(params: TruckParams, sizes: Sizes, *, seed: int = 0,
                   model: TractorSemitrailer | None = None) -> Study:
    """`sizes.plan_methods` of `safety.METHODS` (no adaptation, the paper's rule, the planner
    on speed only, the planner on speed and lane offset) on `sizes.plan_plants` true plants that
    none of them knows, with `sizes.plan_samples` models (other draws of U(mu -+ 15 % mu)
    over the paper's six parameters), roll limit 4 deg and LTR limit 0.8, `sizes.plan_iterations`
    Adam steps a decision: the comparison table and the planner's targets (`safety.compare`)."""
    sc = get_scenario("increasing-curve")
    limits = Limits.from_degrees(ROLL_LIMIT_DEG, 0.8)
    planner = RobustPlanner(limits=limits, iterations=sizes.plan_iterations)
    dist = Uniform.relative(params, PAPER_PARAMETERS, EPS[-1])
    cmp = compare(model or TractorSemitrailer(), sc, dist, plants=sizes.plan_plants,
                  samples=sizes.plan_samples, seed=seed, planner=planner,
                  adaptation=SpeedAdaptation(limits=limits), methods=sizes.plan_methods,
                  solve=SolveConfig(rtol=1e-6, atol=1e-8))
    measured = {"plants": sizes.plan_plants, "samples": sizes.plan_samples, "eps": EPS[-1],
                "iterations": sizes.plan_iterations, **cmp.summary()}
    return Study("planning", cmp.arrays(), measured)
