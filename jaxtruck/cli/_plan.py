"""`jaxtruck plan`: the robust planner (speed and lane offset optimised by gradient through
the ensemble) against the paper's speed rule on plants that neither knows."""

import dataclasses
import time

import jax

from ..io import PLAN, save_json
from ..safety import METHODS, Limits, RobustPlanner, SpeedAdaptation, compare
from ..uncertainty import Uniform
from . import _common as c, _plants as pl


def register(sub):
    p = sub.add_parser(
        "plan", help="robust planning by gradient through the ensemble, against the rule",
        description="Draw --plants true vehicles and --samples models (separate draws) from "
                    "U(mu - eps mu, mu + eps mu) over the --wrt parameters; run each plant "
                    "through the scenario without adaptation, with the paper's speed rule, "
                    "and with the robust planner (every --interval s, Adam on a plan of speed "
                    "and lane offset over --horizon s against the CVaR of the models' "
                    "predicted roll, LTR and lane ratios); print the comparison and the "
                    "targets. npz layout: " + PLAN.text())
    pl.add_unknown_plants(p, "the supervisors' sampled models", 20)
    a = p.add_argument
    a("--methods", default=",".join(METHODS), help="comma-separated methods to compare, of "
      + ", ".join(METHODS) + " (none always runs: it sets the route's end)")
    a("--iterations", type=int, default=8, help="Adam steps per decision")
    a("--offset-max", type=float, default=1.0, help="largest lateral offset either way [m]")
    a("--prediction-step", type=float, default=0.05, help="the predictions' fixed RK4 step "
      "[s], a divisor of 0.1; 0: the adaptive solver at rtol 1e-4, atol 1e-6")
    pl.add_limits(p)
    c.add_devices(p, "plants")
    c.add_out(p, "PLAN.npz", "DIR")
    a("--summary", metavar="FILE.json", help="write the settings, the table and the targets")
    c.add_solver(p, 1e-6, 1e-8)
    c.add_progress(p)
    p.set_defaults(func=run)


def run(args) -> int:
    c.check_args(args, files=("out", "summary"), dirs=("plot",))
    c.at_least(1, plants=args.plants, samples=args.samples)
    c.at_least(1, iterations=args.iterations)
    if not args.prediction_step >= 0:
        raise c.UsageError(f"--prediction-step must be >= 0 [s], got {args.prediction_step}")
    if not 0 < args.eps < 1:
        raise c.UsageError(f"--eps must lie in (0, 1) (a fraction), got {args.eps}")
    c.positive(offset_max=(args.offset_max, "m"), roll_limit=(args.roll_limit, "deg"),
               ltr_limit=(args.ltr_limit, "-"))
    methods = c.names(args.methods)
    if unknown := [m for m in methods if m not in METHODS]:
        raise c.UsageError(f"--methods: unknown {unknown}; known: {', '.join(METHODS)}")
    params, scenario = c.load_params(args), c.scenario(args)
    model = c.model(args, params)
    wrt = params.checked_names(c.names(args.wrt), "--wrt")
    if scenario.path is None:
        raise c.UsageError(f"plan needs a closed-loop scenario (a road or a route), got "
                           f"{args.scenario}")
    limits = Limits.from_degrees(args.roll_limit, args.ltr_limit)
    planner = RobustPlanner(limits=limits, iterations=args.iterations,
                            offset_max=args.offset_max, step=args.prediction_step or None)
    rule = SpeedAdaptation(limits=limits)
    print(f"{scenario.name}: {args.plants} true plants and {args.samples} models from "
          f"U(mu -+ {100 * args.eps:g} % mu) over {', '.join(wrt)}; methods "
          f"{', '.join(methods)}; on {jax.device_count()} device(s)")
    t0, say = time.perf_counter(), c.status(args)
    cmp = compare(model, scenario, Uniform.relative(params, wrt, args.eps), plants=args.plants,
                  samples=args.samples, seed=args.seed, planner=planner, adaptation=rule,
                  methods=methods, solve=c.solve(args),
                  log=lambda stage: say(f"{stage} ({c.COMPILES})"))
    say.done()
    s = {**cmp.summary(), "timings_s": {"comparison": round(time.perf_counter() - t0, 3)}}
    width = max(len(name) for name in s["table"])
    print(f"\n{'':{width}}" + "".join(f"  {m:>17}" for m in cmp.methods))
    for name, row in s["table"].items():
        print(f"{name:{width}}" + "".join(f"  {row[m]:17.3f}" for m in cmp.methods))
    if s["checks"]:
        print("\ntargets: " + "; ".join(f"{k}: {'met' if v else 'NOT met'}"
                                        for k, v in s["checks"].items()))
    print(f"timings [s]: {s['timings_s']}")
    settings = {f.name: _plain(getattr(planner, f.name)) for f in dataclasses.fields(planner)
                if f.name != "limits"}
    # the step the predictions used, after the shortening for RK4 stability at the top speed
    settings["step_used"] = next((r.step for r in cmp.runs.values()), settings["step"])
    arrays = cmp.arrays()
    meta = lambda: c.run_metadata(  # noqa: E731
        args, params, scenario, eps=args.eps, wrt=list(wrt), plants=args.plants,
        samples=args.samples, seed=args.seed, methods=list(cmp.methods), planner=settings,
        rule=rule.settings(), distribution="independent U(mu - eps |mu|, mu + eps |mu|) per "
        "wrt parameter; plants and models are separate draws of the seed",
        table=s["table"], checks=s["checks"], timings_s=s["timings_s"], **c.devices_metadata())
    c.write_outputs(args, arrays, PLAN, meta, lambda: c.figures(
        "plan_figures", arrays, scenario.name, eps=args.eps, plants=args.plants))
    if args.summary:
        save_json(args.summary, {**meta(), "machine": pl.machine_metadata(args)})
        print(f"wrote {args.summary}")
    return 0


def _plain(v):
    return list(v) if isinstance(v, tuple) else v if v is None or isinstance(
        v, (bool, int, float, str)) else float(v)
