"""Tyre-model benchmark: the linear tyre (the baseline), the Fiala brush tyre and the matched
Magic Formula tyre in the same run: XLA's cost of one `rhs` call (flops, transcendentals,
fusions), the paper's 5 s ramp-steer window, the 22 s increasing curve (closed loop), and a
vmapped batch of rollouts with perturbed trailer parameters, as ratios to the linear tyre.

    python benchmarks/bench_tyres.py [--float32] [--repeats 7] [--batch 100] [--out FILE.json]

Prints one JSON object (and writes it to --out). Trust ratios over absolute times.
"""

import argparse
import json
import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).parent))
ap = argparse.ArgumentParser()
ap.add_argument("--float32", action="store_true")
ap.add_argument("--repeats", type=int, default=7)
ap.add_argument("--batch", type=int, default=100)
ap.add_argument("--out", default=None)
import _harness  # noqa: E402 (before JAX starts)


_harness.add_host_arguments(ap)
args = ap.parse_args()
_harness.set_host_flags(args)


import jax


jax.config.update("jax_enable_x64", not args.float32)
import equinox as eqx
import jax.numpy as jnp
from _harness import compile_and_first, emit, interleaved, machine, xla_cost

import jaxtruck as jt


TYRES = {"linear": jt.LinearTyre(), "fiala": jt.FialaTyre(),
         "magic_formula": jt.MagicFormula.matched()}


def main():
    p = jt.TruckParams.nominal()
    sc, ic = jt.ramp_steer(), jt.get_scenario("increasing-curve")
    x0 = sc.initial_state(p)
    u0 = jnp.array([0.05, 0.01, 0.01], x0.dtype)
    names = ["trailer.m", "trailer.h", "trailer.Ixx", "trailer.Izz", "axles.trailer.C_alpha",
             "axles.trailer.sigma"]
    factors = 1 + 0.1 * jax.random.uniform(jax.random.PRNGKey(0), (args.batch, len(names)),
                                           minval=-1, maxval=1)
    batch = jax.vmap(lambda f: p.with_values(names, p.values(names) * f))(factors)
    cost, cases, steps = {}, {}, {}
    for name, tyre in TYRES.items():
        model = jt.TractorSemitrailer(tyre=tyre)
        cost[name] = xla_cost(lambda x, u, q, m=model: m.vector_field(0.0, x, u, q), x0, u0, p)
        cases[f"window_{name}"] = (
            lambda q, m=model: jt.simulate(m, sc, q, outputs=False, validate=False).x, (p,))
        cases[f"increasing_curve_{name}"] = (
            lambda q, m=model: jt.simulate(m, ic, q, outputs=False, validate=False).x, (p,))
        cases[f"vmap{args.batch}_{name}"] = (eqx.filter_jit(eqx.filter_vmap(
            lambda q, m=model: jt.simulate(m, sc, q, outputs=False, throw=False).x)), (batch,))
        steps[name] = {"window": int(jt.simulate(model, sc, p).num_steps),
                       "increasing_curve": int(jt.simulate(model, ic, p).num_steps)}
    first = {name: compile_and_first(fn, *a)[0] for name, (fn, a) in cases.items()}
    timing = interleaved(cases, repeats=args.repeats)
    med = {k: v["median_s"] for k, v in timing.items()}
    ratios = {name: {case: med[f"{case}_{name}"] / med[f"{case}_linear"]
                     for case in ("window", "increasing_curve", f"vmap{args.batch}")}
              for name in TYRES if name != "linear"}
    for name in ratios:
        ratios[name]["rhs_flops"] = cost[name]["flops"] / cost["linear"]["flops"]
        ratios[name]["rhs_transcendentals"] = (cost[name]["transcendentals"]
                                               / max(cost["linear"]["transcendentals"], 1))
    result = {"benchmark": "tyres", "machine": machine(), "rhs_cost": cost,
              "num_steps": steps, "compile_s": {k: v - med[k] for k, v in first.items()},
              "run_s": timing, "ratios_to_linear": ratios,
              "ensemble_throughput_rollouts_per_s": {
                  name: args.batch / med[f"vmap{args.batch}_{name}"] for name in TYRES},
              "targets": {"window_magic_formula_over_linear_max": 1.5}}
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    emit(result)


if __name__ == "__main__":
    main()
