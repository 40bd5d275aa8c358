"""Robust-planner benchmark: the compute time of one decision against the 1 s period.

    python benchmarks/bench_planning.py [--models 20,50,100] [--repeats 3] [--float32]
        [--out FILE]

For each N of `--models` (sampled models beside the nominal one; eps = 15 %, the paper's six
parameters), `safety.OnlinePlanner` at the default settings (8 Adam steps, 5 s horizon, 3 s
fail-safe tail) decides from the nominal closed loop's state 12 s into the increasing curve
(IC), on one device, float64, with the default fixed-step predictions (RK4, 0.05 s) and, as
the baseline in the same run, the adaptive ones (Tsit5 at rtol 1e-4, `step=None`). Reported
per N and form: compile (the first `warm_up`) apart from run time; the time of one iteration
(one forward prediction of the N + 1 models and its reverse-mode gradient) and of one forward
risk evaluation (`plan_risk`) as medians of the repeats; the decision time (8 iterations)
and its ratio to the 1 s period (below 1: the planner keeps up with the vehicle); the
iterations that fit in the 1 s budget; and the fixed-step iteration over the adaptive one.
Prints one JSON object (and writes it to `--out`).
"""

import argparse
import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path


ap = argparse.ArgumentParser()
ap.add_argument("--models", default="20,50,100")
ap.add_argument("--repeats", type=int, default=3)
ap.add_argument("--float32", action="store_true")
ap.add_argument("--out", default=None)
sys.path.insert(0, str(Path(__file__).parent))
import _harness  # noqa: E402 (before JAX starts: importing jax does not start it)


_harness.add_host_arguments(ap)
args = ap.parse_args()
_harness.set_host_flags(args)


import jax


jax.config.update("jax_enable_x64", not args.float32)
import jax.numpy as jnp
from _harness import emit, machine

import jaxtruck as jt
from jaxtruck.safety import OnlinePlanner, RobustPlanner, plan_risk
from jaxtruck.uncertainty import PAPER_PARAMETERS, Uniform


def _case(model, sc, bank, x, z, t0, planner):
    """Compile and run times of one decision of `planner` from `x`, `z` at `t0`."""
    online = OnlinePlanner(model, sc, bank, planner=planner, budget=1e9)
    compile_s = online.warm_up(x, z)
    t = time.perf_counter()
    first = plan_risk(model, sc, online.decide(x, z, t0).plan, bank, x0=x, z0=z, t0=t0,
                      planner=planner)
    jax.block_until_ready(first.risk)
    risk_compile_s = time.perf_counter() - t
    decisions, iterations, forward = [], [], []
    for _ in range(args.repeats):
        online.reset()  # every repeat decides from the same start
        d = online.decide(x, z, t0)
        decisions.append(d.seconds)
        iterations.append(online.iteration_seconds)
        t = time.perf_counter()
        jax.block_until_ready(plan_risk(model, sc, d.plan, bank, x0=x, z0=z, t0=t0,
                                        planner=planner).risk)
        forward.append(time.perf_counter() - t)
    it, dec = statistics.median(iterations), statistics.median(decisions)
    return {"step_s": online.planner.step, "compile_s": compile_s,
            "risk_compile_and_first_s": risk_compile_s, "iteration_median_s": it,
            "forward_risk_median_s": statistics.median(forward),
            "gradient_over_forward": it / statistics.median(forward),
            "decision_median_s": dec, "decision_min_s": min(decisions),
            "iterations": planner.iterations, "realtime_ratio": dec / planner.interval,
            "iterations_in_1s": int(planner.interval // it)}


def main():
    p = jt.TruckParams.nominal()
    sc = jt.increasing_curve()
    model = jt.TractorSemitrailer()
    run = jt.simulate(model, sc, p)
    k = round(12.0 / sc.dt_save)
    x, z, t0 = run.x[k], run.z[k], float(run.t[k])
    dist = Uniform.relative(p, PAPER_PARAMETERS, 0.15)
    planner = RobustPlanner()
    cases = {}
    for n in (int(v) for v in args.models.split(",")):
        models = dist.sample(jax.random.key(1), n)
        bank = jax.tree.map(lambda a, b: jnp.concatenate([jnp.asarray(a)[None], b]), p, models)
        case = _case(model, sc, bank, x, z, t0, planner)
        base = _case(model, sc, bank, x, z, t0, dataclasses.replace(planner, step=None))
        cases[str(n)] = {"models": n + 1, **case, "adaptive": base,
                         "iteration_vs_adaptive": case["iteration_median_s"]
                         / base["iteration_median_s"]}
    out = {"benchmark": "planning", "machine": machine(), "scenario": sc.name, "state_at_s": t0,
           "settings": {"iterations": planner.iterations, "horizon_s": planner.horizon,
                        "tail_s": planner.tail, "interval_s": planner.interval,
                        "step_s": planner.step, "rtol": planner.rtol, "atol": planner.atol},
           "cases": cases}
    emit(out)
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
