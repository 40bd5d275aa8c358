"""The RK4 scan's stages as a loop (`SolveConfig(scan_stages=True)`, one traced call of the
vector field per step) against the four calls written out (`scan_stages=False`): compile time
and run time, in the same process, of

- the paper's 5 s ramp-steer window (100 RK4 steps of 0.05 s, open loop) over N sampled
  trucks (`uncertainty.rollout`, `--devices` host devices), for each N of `--sizes`;
- the six sensitivities of one such rollout (`jax.jacfwd` to the paper's six parameters);
- the learning environment: `--env-trucks` randomised trucks, 10 steps of 0.1 s (ten RK4
  steps each, closed loop), forward and the reverse-mode gradient of the summed reward with
  respect to every action;

and, with the stages written out, the step loop's `unroll` (`SolveConfig(unroll=u)`, RK4
steps per iteration of the `lax.scan`) for each u of `--unroll` on the window at each N.

    python benchmarks/bench_stages.py [--sizes 1e2,1e3,1e4] [--env-trucks 64] [--repeats 5]
                                      [--unroll 1,2,4,8] [--devices 2] [--out FILE.json]

Prints one JSON object (and writes it to --out): per case and setting the compile time (the
first call) and the run time (median and minimum of `--repeats`, the settings interleaved),
and the largest difference of the states between the settings.
"""

import argparse
import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).parent))
ap = argparse.ArgumentParser()
ap.add_argument("--sizes", default="1e2,1e3,1e4")
ap.add_argument("--env-trucks", type=int, default=64)
ap.add_argument("--repeats", type=int, default=5)
ap.add_argument("--unroll", default="1,2,4,8", help="the step loop's unroll values to compare "
                "on the window (the first is the baseline of the ratios; empty: skip)")
ap.add_argument("--devices", type=int, default=2)
ap.add_argument("--out", default=None)
import _harness  # noqa: E402 (before JAX starts)


_harness.add_host_arguments(ap)
args = ap.parse_args()
_harness.set_host_flags(args, args.devices)


import jax


jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
from _harness import emit, machine

import jaxtruck as jt
from jaxtruck.env import TruckEnv
from jaxtruck.uncertainty import PAPER_PARAMETERS, Uniform, rollout


P = jt.TruckParams.nominal()
SCEN = jt.ramp_steer()
TS = jnp.linspace(0.0, 5.0, 101)
SETTINGS = {"loop": True, "unrolled": False}


def solve(scan, unroll=1):
    return jt.SolveConfig(solver=jt.RK4(), dt0=0.05, fixed_steps=100, scan_stages=scan,
                          unroll=unroll)


def compare(make, inputs, states=lambda out: out):
    """Compile each setting's function, time both interleaved; the settings' row, with the
    loop's compile and run time over the written-out stages'."""
    row = _harness.compare({n: make(scan) for n, scan in SETTINGS.items()}, inputs,
                           args.repeats, states)
    unrolled = row["unrolled"]["over_first"]  # (over the loop, the first setting)
    row["max_state_difference"] = row["unrolled"]["max_state_difference"]
    row["loop_over_unrolled"] = {"compile": 1.0 / unrolled["compile"],
                                 "run": 1.0 / unrolled["run"]}
    r = row["loop_over_unrolled"]
    print(f"[bench_stages] compile x{r['compile']:.2f}, run x{r['run']:.2f} "
          f"(loop / unrolled)", file=sys.stderr)
    return row


def window(n):
    batch = Uniform.relative(P, PAPER_PARAMETERS, 0.15).sample(jax.random.key(0), n)
    make = lambda scan: (lambda b: rollout(jt.TractorSemitrailer(), SCEN, b, ts=TS,
                                           solve=solve(scan)).trajectory.x)
    return compare(make, (batch,))


def unroll_sweep(n, values):
    """The window over N samples for each `unroll` (stages written out): compile time, run
    time interleaved, and each run's ratios to the first value's. JAX's caches are cleared
    first, so every value compiles afresh (the window case above compiled unroll 1, and a
    smaller N the chunks of a larger)."""
    jax.clear_caches()
    batch = Uniform.relative(P, PAPER_PARAMETERS, 0.15).sample(jax.random.key(0), n)
    makes = {str(u): (lambda b, u=u: rollout(jt.TractorSemitrailer(), SCEN, b, ts=TS,
                                             solve=solve(False, u)).trajectory.x)
             for u in values}
    row = _harness.compare(makes, (batch,), args.repeats)
    for u in values:
        r = row[str(u)]["over_first"]
        print(f"[bench_stages] N = {n}, unroll {u}: compile x{r['compile']:.2f}, "
              f"run x{r['run']:.2f} (over unroll {values[0]})", file=sys.stderr)
    return row


def sensitivities():
    names = list(PAPER_PARAMETERS)
    theta = jnp.asarray(P.values(names))

    def make(scan):
        def x_of(th):
            p = P.with_values(names, th)
            return jt.simulate(jt.TractorSemitrailer(), SCEN, p, ts=TS, solve=solve(scan),
                               outputs=False, validate=False).x
        return jax.jit(jax.jacfwd(x_of))
    return compare(make, (theta,))


def environment(n):
    base = TruckEnv("increasing-curve")
    key = jax.random.key(0)
    dist = Uniform.relative(base.default_params.truck, PAPER_PARAMETERS, 0.15)

    def make(scan, grad):
        env = TruckEnv("increasing-curve", randomise=dist,
                       solve=base.solve.replace(scan_stages=scan))
        p = env.default_params

        def run(actions, states):
            def body(st, a):
                _, st, r, _, _ = jax.vmap(env.step, in_axes=(None, 0, 0, None))(key, st, a, p)
                return st, r
            return jax.lax.scan(body, states, actions)[1].sum()
        return jax.jit(jax.grad(run) if grad else run)

    _, states = jax.jit(jax.vmap(base.reset, in_axes=(0, None)))(
        jax.random.split(key, n), TruckEnv("increasing-curve", randomise=dist).default_params)
    actions = 0.1 * jnp.ones((10, n, 2))
    return {"forward": compare(lambda s: make(s, False), (actions, states)),
            "gradient": compare(lambda s: make(s, True), (actions, states))}


def main():
    rows = {"window": {}}
    sizes = [int(float(v)) for v in args.sizes.split(",")]
    for n in sizes:
        print(f"[bench_stages] window, N = {n}", file=sys.stderr)
        rows["window"][str(n)] = window(n)
    print("[bench_stages] six sensitivities", file=sys.stderr)
    rows["sensitivities"] = sensitivities()
    print(f"[bench_stages] environment, {args.env_trucks} trucks", file=sys.stderr)
    rows["environment"] = environment(args.env_trucks)
    unroll = [int(v) for v in args.unroll.split(",") if v.strip()]
    if unroll:
        rows["unroll"] = {}
        for n in sizes:
            print(f"[bench_stages] unroll {unroll}, window, N = {n}", file=sys.stderr)
            rows["unroll"][str(n)] = unroll_sweep(n, unroll)
    emit({"machine": machine(), "devices": args.devices, "env_trucks": args.env_trucks,
          "unroll": unroll, "cases": rows}, args.out)


if __name__ == "__main__":
    main()
