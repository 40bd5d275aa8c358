"""Model-core benchmark: XLA cost of one `rhs` call, one 5 s ramp-steer rollout, and a vmapped
batch of 100 rollouts with perturbed trailer parameters, against a baseline in the same run;
and the closed-loop increasing-curve and overtake rollouts (22 s, pure pursuit + PI).

Baseline: the same model stated by Kane's method with automatic differentiation
(`TractorSemitrailer.mass_and_forcing_ad`, dense 8x8 solve), i.e. a straightforward port.

    python benchmarks/bench_model.py [--float32] [--repeats 7]

Prints one JSON object. Run it on an otherwise idle machine; trust ratios over absolute times.
"""

import argparse
import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).parent))
ap = argparse.ArgumentParser()
ap.add_argument("--float32", action="store_true")
ap.add_argument("--repeats", type=int, default=7)
ap.add_argument("--batch", type=int, default=100)
import _harness  # noqa: E402 (before JAX starts: importing jax does not start it)


_harness.add_host_arguments(ap)
args = ap.parse_args()
_harness.set_host_flags(args)


import jax


jax.config.update("jax_enable_x64", not args.float32)
import equinox as eqx
import jax.numpy as jnp
from _harness import compile_and_first, emit, interleaved, machine, xla_cost

import jaxtruck as jt
from jaxtruck.model import SL_RATES


class ADModel(eqx.Module):
    """The baseline: the Kane-by-AD statement of the model used directly as the vector field."""

    inner: jt.TractorSemitrailer = jt.TractorSemitrailer()

    def state_names(self, params):
        return self.inner.state_names(params)

    def vector_field(self, t, x, u, params):
        M, f = self.inner.mass_and_forcing_ad(x, u, params)
        ud = jnp.linalg.solve(M, f)
        prod = self.inner.vector_field(t, x, u, params)  # positions, angles, slips: kinematic
        return prod.at[jnp.array([0, 1, *range(SL_RATES.start, SL_RATES.stop)])].set(ud)

    def outputs(self, x, u, params):
        return self.inner.outputs(x, u, params)


def main():
    p = jt.TruckParams.nominal()
    sc = jt.ramp_steer()
    x0 = sc.initial_state(p)
    u0 = jnp.array([0.05, 0.01, 0.01], x0.dtype)

    # XLA's own count for one rhs call
    cost = {}
    for name, fn in (("production", jt.rhs),
                     ("baseline_ad", lambda x, u, q: ADModel().vector_field(0.0, x, u, q))):
        cost[name] = xla_cost(fn, x0, u0, p)

    # perturbed trailer parameters: the paper's six, U(mu -+ 10 % mu)
    names = ["trailer.m", "trailer.h", "trailer.Ixx", "trailer.Izz", "axles.trailer.C_alpha",
             "axles.trailer.sigma"]
    key = jax.random.PRNGKey(0)
    factors = 1 + 0.1 * jax.random.uniform(key, (args.batch, len(names)), minval=-1, maxval=1)

    def perturbed(f):
        q = p
        for i, n in enumerate(names):
            q = q.set(n, q.get(n) * f[i])
        return q

    batch = jax.vmap(perturbed)(factors)

    def single(model, outputs):
        return lambda q: jt.simulate(model, sc, q, outputs=outputs, validate=False).x

    def vmapped(model, outputs):
        return eqx.filter_jit(eqx.filter_vmap(
            lambda q: jt.simulate(model, sc, q, outputs=outputs, throw=False).x))

    prod, base = jt.TractorSemitrailer(), ADModel()
    cases = {
        "single": (single(prod, True), (p,)),
        "single_states_only": (single(prod, False), (p,)),
        "single_baseline_ad": (single(base, False), (p,)),
        f"vmap{args.batch}_states_only": (vmapped(prod, False), (batch,)),
        f"vmap{args.batch}": (vmapped(prod, True), (batch,)),
        f"vmap{args.batch}_baseline_ad": (vmapped(base, False), (batch,)),
    }
    for name in ("increasing-curve", "overtake"):  # the paper's closed-loop scenarios, 22 s
        csc = jt.get_scenario(name)
        cases[f"closed_loop_{name}"] = (
            lambda q, csc=csc: jt.simulate(prod, csc, q, validate=False).x, (p,))
        cases[f"closed_loop_{name}_states_only"] = (
            lambda q, csc=csc: jt.simulate(prod, csc, q, outputs=False, validate=False).x, (p,))
    first = {name: compile_and_first(fn, *a)[0] for name, (fn, a) in cases.items()}
    timing = interleaved(cases, repeats=args.repeats)
    steps = int(jt.simulate(prod, sc, p).num_steps)
    closed_steps = {n: int(jt.simulate(prod, jt.get_scenario(n), p).num_steps)
                    for n in ("increasing-curve", "overtake")}
    result = {
        "benchmark": "model_core", "machine": machine(), "rhs_cost": cost,
        "scenario": {"name": sc.name, "duration_s": sc.duration, "saved_points":
                     len(sc.save_times()), "solver": "Tsit5 PID rtol 1e-6 atol 1e-8",
                     "num_steps": steps, "closed_loop_num_steps": closed_steps},
        "compile_s": {k: v - timing[k]["median_s"] for k, v in first.items()},
        "run_s": timing,
        "ratios_baseline_over_production": {
            "single": timing["single_baseline_ad"]["median_s"]
            / timing["single_states_only"]["median_s"],
            f"vmap{args.batch}": timing[f"vmap{args.batch}_baseline_ad"]["median_s"]
            / timing[f"vmap{args.batch}_states_only"]["median_s"],
        },
        "targets": {"single_s_max": 0.010, "vmap100_s_max": 0.100},
    }
    emit(result)


if __name__ == "__main__":
    main()
