"""Speed-adaptation benchmark: the adapted increasing-curve run of one plant, ensemble
prediction inside the loop, against the unadapted run.

    python benchmarks/bench_adaptation.py [--samples 100] [--repeats 5] [--float32]

Cases (eps = 15 %, the paper's six parameters; the nominal plant; one device, since one plant
is one lane of the plant axis that `adapt` splits over devices):
- `unadapted`: `simulate` of the scenario (22.4 s), the same solver settings;
- `adapted`: `adaptation.adapt`: 28 decisions (1 s apart, the default 1.25 x the scenario so a
  slower run can finish), each predicting 5 s with the nominal and `--samples` models in
  closed loop, then the plant over 1 s;
- `adapted_rtol1e-6`: the same with the predictions at the plant's tolerance (rtol 1e-6,
  atol 1e-8) instead of the default 1e-4 / 1e-6, and the largest difference of the limit
  commands between the two.

Reported: compile (first call) apart from run time (median and minimum of interleaved repeats),
the cost of one decision (run time / decisions), and the real-time ratio: compute time over
simulated time (decisions x 1 s); below 1 the supervisor keeps up with the vehicle at 1 s
re-planning. Prints one JSON object.
"""

import argparse
import sys
from pathlib import Path


ap = argparse.ArgumentParser()
ap.add_argument("--samples", type=int, default=100)
ap.add_argument("--repeats", type=int, default=5)
ap.add_argument("--float32", action="store_true")
sys.path.insert(0, str(Path(__file__).parent))
import _harness  # noqa: E402 (before JAX starts: importing jax does not start it)


_harness.add_host_arguments(ap)
args = ap.parse_args()
_harness.set_host_flags(args)


import jax


jax.config.update("jax_enable_x64", not args.float32)
import jax.numpy as jnp
import numpy as np
from _harness import compile_and_first, emit, interleaved, machine

import jaxtruck as jt
from jaxtruck.safety import SpeedAdaptation, adapt
from jaxtruck.uncertainty import PAPER_PARAMETERS, Uniform


def main():
    p = jt.TruckParams.nominal()
    sc = jt.increasing_curve()
    model = jt.TractorSemitrailer()
    dist = Uniform.relative(p, PAPER_PARAMETERS, 0.15)
    plants = jax.tree.map(lambda a: jnp.asarray(a)[None], p)
    models = dist.sample(jax.random.key(1), args.samples)
    dev = jax.devices()[:1]
    tight = SpeedAdaptation(rtol=1e-6, atol=1e-8)

    def unadapted():
        return jt.simulate(model, sc, p).x

    def adapted(adaptation=None):
        return adapt(model, sc, plants, models, nominal=p, adaptation=adaptation, devices=dev)

    compile_s = {}
    compile_s["unadapted"], _ = compile_and_first(unadapted)
    compile_s["adapted"], run = compile_and_first(adapted)
    compile_s["adapted_rtol1e-6"], run_tight = compile_and_first(adapted, tight)
    times = interleaved({"unadapted": (unadapted, ()), "adapted": (lambda: adapted().x, ()),
                         "adapted_rtol1e-6": (lambda: adapted(tight).x, ())},
                        repeats=args.repeats)
    n_dec = len(run.t_decision)
    simulated = n_dec * 1.0
    cases = {}
    for name, t in times.items():
        sim = sc.duration if name == "unadapted" else simulated
        cases[name] = {**t, "compile_and_first_s": compile_s[name], "simulated_s": sim,
                       "realtime_ratio": t["median_s"] / sim}
        if name != "unadapted":
            cases[name]["per_decision_s"] = t["median_s"] / n_dec
            cases[name]["vs_unadapted"] = t["median_s"] / times["unadapted"]["median_s"]
    emit({"benchmark": "adaptation", "machine": machine(), "samples": args.samples,
          "decisions": n_dec, "interval_s": 1.0, "horizon_s": 5.0,
          "plant_tolerance": {"rtol": 1e-6, "atol": 1e-8},
          "prediction_tolerance": {"rtol": 1e-4, "atol": 1e-6},
          "max_command_difference_rtol1e-4_vs_1e-6_mps": float(
              np.max(np.abs(run.command - run_tight.command))),
          "min_command_mps": float(run.command.min()), "cases": cases})


if __name__ == "__main__":
    main()
