"""Sensitivity benchmark: forward sensitivities of the 5 s ramp-steer scenario to the paper's
six trailer parameters by jacfwd through the solver (ForwardMode), the paper's implicit-form
sensitivity ODE and central differences (12 extra solves, one batch), against one nominal
rollout at the same tolerances in the same run (the budget: at most 8x, stretch 4x).

    python benchmarks/bench_sensitivity.py [--float32] [--repeats 5]

Prints one JSON object: compile (first call) and run times apart, medians and minima of
interleaved repeats, and the ratios to the nominal rollout. Every sensitivity case computes the
states and the load-transfer ratios at the 501 saved points; the rollout is timed with states
only and with the model outputs (`simulate(..., outputs=True)`).
"""

import argparse
import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).parent))
ap = argparse.ArgumentParser()
ap.add_argument("--float32", action="store_true")
ap.add_argument("--repeats", type=int, default=5)
import _harness  # noqa: E402 (before JAX starts: importing jax does not start it)


_harness.add_host_arguments(ap)
args = ap.parse_args()
_harness.set_host_flags(args)


import jax


jax.config.update("jax_enable_x64", not args.float32)
from _harness import compile_and_first, emit, interleaved, machine

import jaxtruck as jt
from jaxtruck.uncertainty import PAPER_PARAMETERS, sensitivities


def main():
    p, sc, model = jt.TruckParams.nominal(), jt.ramp_steer(), jt.TractorSemitrailer()
    out = {"machine": machine(), "scenario": sc.name, "wrt": list(PAPER_PARAMETERS),
           "tolerances": {}}
    for tol in ((1e-6, 1e-8), (1e-8, 1e-10)):
        rtol, atol = tol
        cases = {
            "rollout_states": (lambda: simulate_(model, sc, p, rtol, atol, False).x, ()),
            "rollout_outputs": (lambda: simulate_(model, sc, p, rtol, atol, True).x, ()),
        }
        for m in ("jacfwd", "ode", "central"):
            cases[m] = (lambda m=m: sensitivities(
                sc, p, PAPER_PARAMETERS, method=m,
                solve=jt.SolveConfig(rtol=rtol, atol=atol)).raw, ())
        compile_s = {name: round(compile_and_first(fn)[0], 3) for name, (fn, _) in cases.items()}
        run = interleaved(cases, repeats=args.repeats)
        base = run["rollout_states"]["median_s"]
        out["tolerances"][f"rtol={rtol:g},atol={atol:g}"] = {
            "compile_s": compile_s, "run_s": run,
            "ratio_to_rollout_states": {k: round(v["median_s"] / base, 2) for k, v in run.items()},
            "steps": int(simulate_(model, sc, p, rtol, atol, False).num_steps)}
    emit(out)


def simulate_(model, sc, p, rtol, atol, outputs):
    return jt.simulate(model, sc, p, rtol=rtol, atol=atol, outputs=outputs)


if __name__ == "__main__":
    main()
