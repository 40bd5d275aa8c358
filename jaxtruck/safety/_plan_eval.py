"""The robust planner evaluated against the paper's rule on true plants that neither knows
(`compare`): each plant (i) without adaptation, (ii) with the rule (`adapt`), (iii) with the
planner on speed only and (iv) with the planner on speed and lane offset; plants and the
supervisors' models are separate draws of the same distribution, and (ii)-(iv) share the
models."""

import dataclasses
import math
from collections.abc import Callable, Sequence

import equinox as eqx
import numpy as np

from .._errors import InputError
from ..model import TractorSemitrailer
from ..sim import Scenario, SolveConfig
from ..sim._config import solve_config
from ..uncertainty import AbstractDistribution, rollout
from ._adaptation import SpeedAdaptation, adapt
from ._evaluation import Outcome, draws, outcome
from ._indicators import INDICATORS, ROLLOVER, severity
from ._plan_run import PlannedRun, lane_margins, plan_run
from ._planning import PLAN_INDICATORS, RobustPlanner


METHODS = ("none", "rule", "plan-speed", "plan-speed-offset")
"""The compared methods: no adaptation, the paper's rule, the planner on speed only, the
planner on speed and lateral offset."""


class PlanningComparison(eqx.Module):
    """`compare`'s result: per method of `METHODS`, an `Outcome` (`outcomes`), the trailer's
    and the tractor's worst lane margin up to completion (`margin_s`, `margin_t` `(P,)` [m],
    < 0 outside the lane) and the mean speed over the route (`mean_speed` `(P,)` [m/s]); the
    planner's runs (`runs`: "plan-speed", "plan-speed-offset" -> `PlannedRun`), the plants'
    parameter `values` `(P, k)` of `names`, and the settings."""

    outcomes: dict[str, Outcome]
    margin_s: dict[str, np.ndarray]
    margin_t: dict[str, np.ndarray]
    mean_speed: dict[str, np.ndarray]
    runs: dict[str, PlannedRun]
    values: np.ndarray
    names: tuple[str, ...] = eqx.field(static=True)
    scenario: str = eqx.field(static=True)
    methods: tuple[str, ...] = eqx.field(static=True)

    def table(self) -> list[tuple[str, list[float]]]:
        """(quantity, one value per method) rows over the plants whose runs all solved."""
        ok = ~np.any([self.outcomes[m].failed for m in self.methods], axis=0)

        def pct(v):
            return 100.0 * float(np.mean(v[ok])) if ok.any() else math.nan

        def finite(f, v):  # NaN, without NumPy's warning, where no plant has a value
            return f(v) if np.isfinite(v).any() else math.nan

        def row(name, f):
            return name, [float(f(m)) for m in self.methods]

        o = self.outcomes
        return [
            row("plants (all runs solved)", lambda m: ok.sum()),
            row("plants exceeding the roll limit [%]", lambda m: pct(o[m].roll_exceeded)),
            row("plants exceeding the LTR limit [%]", lambda m: pct(o[m].exceeded[:, 2])),
            row("plants with the trailer outside its lane [%]",
                lambda m: pct(self.margin_s[m] < 0)),
            row("plants with the tractor outside its lane [%]",
                lambda m: pct(self.margin_t[m] < 0)),
            row("trailer's worst lane margin, min [m]", lambda m: np.min(self.margin_s[m][ok])),
            row("trailer's worst lane margin, mean [m]",
                lambda m: np.mean(self.margin_s[m][ok])),
            row("peak trailer roll, max [deg]",
                lambda m: math.degrees(np.max(o[m].peak_roll_s[ok]))),
            row("peak |LTR| / limit, max [-]", lambda m: np.max(o[m].peak[ok, 2])),
            row("plants that completed the route [%]",
                lambda m: pct(np.isfinite(o[m].t_complete))),
            row("time to complete, mean [s]",
                lambda m: finite(np.nanmean, o[m].t_complete[ok])),
            row("time to complete, max [s]",
                lambda m: finite(np.nanmax, o[m].t_complete[ok])),
            row("mean speed, mean [km/h]",
                lambda m: 3.6 * finite(np.nanmean, self.mean_speed[m][ok])),
            row("lowest speed, mean [km/h]", lambda m: 3.6 * np.mean(o[m].min_speed[ok])),
        ]

    def checks(self) -> dict[str, bool]:
        """The targets for the planner with speed and offset: no more plants exceeding any
        limit than with the rule, the trailer inside its lane on every plant, and a mean
        completion time no longer than the rule's."""
        rows = {name: dict(zip(self.methods, v)) for name, v in self.table()}
        best, rule = "plan-speed-offset", "rule"
        if best not in self.methods or rule not in self.methods:
            return {}
        keys = ("plants exceeding the roll limit [%]", "plants exceeding the LTR limit [%]",
                "plants with the trailer outside its lane [%]")
        return {
            "no more exceedances than the rule": all(rows[k][best] <= rows[k][rule]
                                                    for k in keys),
            "trailer inside its lane on every plant":
                rows["plants with the trailer outside its lane [%]"][best] == 0.0,
            "completes no later than the rule": rows["time to complete, mean [s]"][best]
                <= rows["time to complete, mean [s]"][rule],
        }

    def arrays(self) -> dict[str, np.ndarray]:
        """Named NumPy arrays of the `jaxtruck plan` npz layout (`io.PLAN`)."""
        rows, checks = self.table(), self.checks()
        out = {"methods": np.array(self.methods), "plant_values": self.values,
               "wrt": np.array(self.names), "indicators": np.array(INDICATORS),
               "plan_indicators": np.array(PLAN_INDICATORS),
               "table_names": np.array([r[0] for r in rows]),
               "table_values": np.array([r[1] for r in rows]),
               "check_names": np.array(list(checks), dtype=str),
               "check_passed": np.array(list(checks.values()), dtype=bool)}
        for m in self.methods:
            pre, o = m.replace("-", "_") + "_", self.outcomes[m]
            out.update({pre + "t_complete": o.t_complete, pre + "peak": o.peak,
                        pre + "margin_s": self.margin_s[m], pre + "margin_t": self.margin_t[m],
                        pre + "mean_speed": self.mean_speed[m], pre + "min_speed": o.min_speed,
                        pre + "failed": o.failed})
        for m, run in self.runs.items():
            pre = m.replace("-", "_") + "_"
            out.update({"t": run.t, "t_decision": run.t_decision,
                        pre + "speed_plan": run.speed_plan, pre + "offset_plan": run.offset_plan,
                        pre + "risk": run.risk, pre + "risk_start": run.risk_start,
                        pre + "safe": run.safe, pre + "vx": run.state("vx"),
                        pre + "target": run.target, pre + "offset": run.offset,
                        pre + "s_path": run.s, pre + "lane_margin_s": run.lane_margin[..., 1]})
        return out

    def summary(self) -> dict:
        """JSON-ready: the table ({row: {method: value}}) and the checks."""
        return {"table": {name: dict(zip(self.methods, v)) for name, v in self.table()},
                "checks": self.checks(), "methods": list(self.methods)}


def _measures(t, x, ratio, s, margins, s_end, names, failed=None):
    out = outcome(t, x, ratio, s, s_end, names, failed=failed)
    inside = t[None] <= np.nan_to_num(out.t_complete, nan=np.inf)[:, None] + 1e-12
    worst = np.where(inside[..., None], margins, np.inf).min(axis=1)
    mean_speed = (s_end - np.asarray(s)[:, 0]) / out.t_complete
    return out, worst[:, 1], worst[:, 0], mean_speed


def compare(model: TractorSemitrailer, scenario: Scenario, distribution: AbstractDistribution,
            *, plants: int = 50, samples: int = 20, seed: int = 0,
            planner: RobustPlanner | None = None, adaptation: SpeedAdaptation | None = None,
            methods: Sequence[str] = METHODS, devices: Sequence | None = None,
            solve: SolveConfig | None = None,
            log: Callable[[str], None] | None = None) -> PlanningComparison:
    """Draw `plants` true vehicles and `samples` models (other draws) from `distribution`
    (seeded by `seed`) and run each plant through `scenario` by each of `methods` (see
    `METHODS`; "none" always runs, it sets where the route ends). `planner` sets the planner
    with offset (its indicators; the speed-only planner constrains the rollover indicators),
    `adaptation` the rule; `solve` the true plants' `SolveConfig`."""
    solve = solve_config(solve, "compare", {})
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise InputError(f"compare: unknown methods {unknown}; known: {', '.join(METHODS)}")
    if scenario.path is None:
        raise InputError(f"compare needs a closed-loop scenario; {scenario.name!r} has no path")
    methods = tuple(m for m in METHODS if m in methods or m == "none")
    planner = RobustPlanner() if planner is None else planner
    adaptation = SpeedAdaptation() if adaptation is None else adaptation
    values, true, models = draws(distribution, plants, samples, seed)
    nominal = distribution.params
    names = model.state_names(nominal)
    say = log if log is not None else (lambda _: None)
    say(f"{plants} plants without adaptation")
    base = rollout(model, scenario, true, outputs=True, devices=devices, solve=solve)
    tr = base.trajectory
    width = scenario.path.lane_width
    ratio = eqx.filter_vmap(lambda tr, p: severity(tr, p, adaptation.limits, width))(tr, true)
    s_end = np.asarray(tr.path.s)[:, -1]
    results = {"none": _measures(np.asarray(tr.t[0]), tr.x, ratio, tr.path.s,
                                 np.asarray(tr.path.lane_margin), s_end, names,
                                 failed=np.asarray(base.status) != 0)}
    runs = {}
    if "rule" in methods:
        say(f"{plants} plants with the rule ({samples} models)")
        r = adapt(model, scenario, true, models, nominal=nominal, adaptation=adaptation,
                  devices=devices, solve=solve)
        failed = np.any(r.step_status != 0, axis=1)
        results["rule"] = _measures(r.t, r.x, r.ratio, r.s,
                                    lane_margins(scenario, r.x, true), s_end, names, failed)
    speed_only = dataclasses.replace(planner, plan_offset=False, indicators=ROLLOVER)
    for m, pl in (("plan-speed", speed_only), ("plan-speed-offset", planner)):
        if m not in methods:
            continue
        say(f"{plants} plants with the planner, {m} ({samples} models, {pl.iterations} "
            f"steps a decision)")
        run = plan_run(model, scenario, true, models, nominal=nominal, planner=pl,
                       devices=devices, solve=solve)
        runs[m] = run
        results[m] = _measures(run.t, run.x, run.ratio, run.s, run.lane_margin,
                               s_end, names, np.any(run.step_status != 0, axis=1))
    return PlanningComparison(
        outcomes={m: v[0] for m, v in results.items()},
        margin_s={m: v[1] for m, v in results.items()},
        margin_t={m: v[2] for m, v in results.items()},
        mean_speed={m: v[3] for m, v in results.items()}, runs=runs,
        values=np.asarray(values), names=distribution.names, scenario=scenario.name,
        methods=methods)
