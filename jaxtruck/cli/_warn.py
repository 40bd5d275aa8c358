"""`jaxtruck warn`: rollover / lane-departure warning and speed adaptation on plants the
supervisor does not know (the paper's Fig 7)."""

import math
import time

import jax

from ..io import WARN
from ..safety import LANE_DEPARTURE, ROLLOVER, Level, Limits, SpeedAdaptation, evaluate
from ..uncertainty import Uniform
from . import _common as c, _plants as pl


def register(sub):
    p = sub.add_parser(
        "warn", help="rollover / lane-departure warning and speed adaptation on unknown plants",
        description="Draw --plants true vehicles and --samples disturbance models (separate "
                    "draws) from U(mu - eps mu, mu + eps mu) over the --wrt parameters; run "
                    "each plant through the scenario without and with the ensemble-based speed "
                    "adaptation (a decision every --interval s from closed-loop predictions over "
                    "--horizon s) and print the comparison and the checks. npz layout: "
                    + WARN.text())
    pl.add_unknown_plants(p, "the supervisor's sampled models")
    pl.add_limits(p)
    a = p.add_argument
    a("--indicators", default="auto", help="comma-separated indicators that act, of roll_t, "
      "roll_s, ltr, lane (default auto: roll_t,roll_s,ltr on increasing-curve, where the "
      "trailer's low-speed off-tracking leaves the lane at any speed; all four elsewhere)")
    a("--interval", type=float, default=1.0, help="time between decisions [s]")
    a("--horizon", type=float, default=5.0, help="prediction horizon [s]")
    c.add_devices(p, "plants")
    c.add_out(p, "WARN.npz", "DIR")
    c.add_solver(p, 1e-6, 1e-8)
    c.add_progress(p)
    p.set_defaults(func=run)


def run(args) -> int:
    c.check_args(args, files=("out",), dirs=("plot",))
    c.at_least(1, plants=args.plants, samples=args.samples)
    if not 0 < args.eps < 1:
        raise c.UsageError(f"--eps must lie in (0, 1) (a fraction), got {args.eps}")
    c.positive(interval=(args.interval, "s"), horizon=(args.horizon, "s"),
               roll_limit=(args.roll_limit, "deg"), ltr_limit=(args.ltr_limit, "-"))
    params, scenario = c.load_params(args), c.scenario(args)
    model = c.model(args, params)
    wrt = params.checked_names(c.names(args.wrt), "--wrt")
    if scenario.path is None:
        raise c.UsageError(f"warn needs a closed-loop scenario (a road or a route), got "
                           f"{args.scenario}")
    known = ROLLOVER + LANE_DEPARTURE
    indicators = (ROLLOVER + (() if scenario.name == "increasing-curve" else LANE_DEPARTURE)
                  if args.indicators == "auto" else c.names(args.indicators))
    unknown = [i for i in indicators if i not in known]
    if unknown or not indicators:
        raise c.UsageError(f"--indicators: unknown {unknown}; known: {', '.join(known)}")
    adaptation = SpeedAdaptation(limits=Limits.from_degrees(args.roll_limit, args.ltr_limit),
                                 indicators=indicators, interval=args.interval,
                                 horizon=args.horizon)
    print(f"{scenario.name}: {args.plants} true plants and {args.samples} disturbance models "
          f"from U(mu -+ {100 * args.eps:g} % mu) over {', '.join(wrt)}; decisions every "
          f"{args.interval:g} s over {args.horizon:g} s; indicators {', '.join(indicators)}; "
          f"on {jax.device_count()} device(s)")
    t0, say = time.perf_counter(), c.status(args)
    ev = evaluate(model, scenario, Uniform.relative(params, wrt, args.eps),
                  plants=args.plants, samples=args.samples, seed=args.seed,
                  adaptation=adaptation, solve=c.solve(args),
                  log=lambda stage: say(f"{stage} ({c.COMPILES})"))
    say.done()
    s = {**ev.summary(), "timings_s": {"evaluation": round(time.perf_counter() - t0, 3)}}
    width = max(len(name) for name in s["table"])
    print(f"\n{'':{width}}  {'without':>10}  {'with':>10}")
    for name, row in s["table"].items():
        print(f"{name:{width}}  {row['without']:10.3f}  {row['with']:10.3f}")
    print("\nchecks: " + "; ".join(f"{k}: {'pass' if v else 'FAIL'}"
                                   for k, v in s["checks"].items()))
    if w := s["first_warning"]:
        print(f"nominal plant: first {w['level']} at {w['t_s']:g} s: {w['message']}")
    print(f"timings [s]: {s['timings_s']}")
    arrays = ev.arrays(scenario.route_end)
    c.write_outputs(args, arrays, WARN,
                    lambda: _metadata(args, params, scenario, wrt, adaptation, s),
                    lambda: c.figures("warn_figures", arrays, scenario.name, eps=args.eps,
                                      plants=args.plants, roll_limit_deg=args.roll_limit))
    return 0


def _metadata(args, params, scenario, wrt, adaptation, summary) -> dict:
    return c.run_metadata(
        args, params, scenario, eps=args.eps, wrt=list(wrt), plants=args.plants,
        samples=args.samples, seed=args.seed, roll_limit_deg=args.roll_limit,
        roll_limit_rad=math.radians(args.roll_limit), ltr_limit=args.ltr_limit,
        indicators=list(adaptation.indicators), interval_s=args.interval,
        horizon_s=args.horizon, duration_s=scenario.duration, route_end_m=scenario.route_end,
        law=adaptation.LAW, adaptation=adaptation.settings(),
        distribution="independent U(mu - eps |mu|, mu + eps |mu|) per wrt parameter; plants "
                     "and models are separate draws of the seed",
        levels=[lv.name for lv in Level], table=summary["table"], checks=summary["checks"],
        timings_s=summary["timings_s"], **c.devices_metadata())
