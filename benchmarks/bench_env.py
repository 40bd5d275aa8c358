"""Learning-environment throughput: batched `jaxtruck.env.TruckEnv` steps per second on the
increasing curve, for N = 1, 64, 1 024, 16 384 trucks (randomised trailers), without
gradients (a jitted, vmapped scan of `--steps` steps) and with them (the reverse-mode gradient
of the batch's summed reward over the same steps with respect to every action, in passes of
at most `--grad-chunk` trucks), the batch split over `--devices` host devices.

    python benchmarks/bench_env.py [--sizes 1,64,1024,16384] [--steps 10] [--repeats 3]
                                   [--devices 2] [--float32] [--out FILE.json]

Prints one JSON object (and writes it to --out): per size, compile and run time apart, truck
steps per second (N x steps / run time) and the gradient's cost as a ratio to the forward run.
"""

import argparse
import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).parent))
ap = argparse.ArgumentParser()
ap.add_argument("--sizes", default="1,64,1024,16384")
ap.add_argument("--steps", type=int, default=10)
ap.add_argument("--repeats", type=int, default=3)
ap.add_argument("--devices", type=int, default=2)
ap.add_argument("--grad-chunk", type=int, default=1024,
                help="trucks per reverse-mode pass (larger batches run as a loop of chunks, "
                     "so that the saved intermediates fit in memory)")
ap.add_argument("--float32", action="store_true")
ap.add_argument("--out", default=None)
import _harness  # noqa: E402 (before JAX starts)


_harness.add_host_arguments(ap)
args = ap.parse_args()
_harness.set_host_flags(args, args.devices)


import jax


jax.config.update("jax_enable_x64", not args.float32)
import jax.numpy as jnp
from _harness import compile_and_first, emit, interleaved, machine

from jaxtruck.env import TruckEnv
from jaxtruck.uncertainty import PAPER_PARAMETERS, Uniform, device_mesh, put_sharded


def main():
    base = TruckEnv("increasing-curve")
    p = base.default_params
    env = TruckEnv("increasing-curve", randomise=Uniform.relative(p.truck, PAPER_PARAMETERS,
                                                                   0.15))
    key = jax.random.key(0)

    def run(states, actions):  # actions (steps, N, 2)
        def body(st, a):
            _, st, r, _, _ = jax.vmap(env.step, in_axes=(None, 0, 0, None))(key, st, a, p)
            return st, r
        return jax.lax.scan(body, states, actions)

    forward = jax.jit(lambda s, a: run(s, a)[1])
    grad_one = jax.grad(lambda a, s: run(s, a)[1].sum())

    @jax.jit
    def gradient(actions, states):
        n = actions.shape[1]
        if n <= args.grad_chunk:
            return grad_one(actions, states)
        k = n // args.grad_chunk  # (the sizes are multiples of the chunk)
        split = lambda a: a.reshape((k, args.grad_chunk) + a.shape[1:])
        g = jax.lax.map(lambda c: grad_one(jnp.swapaxes(c[0], 0, 1), c[1]),
                        (split(jnp.swapaxes(actions, 0, 1)), jax.tree.map(split, states)))
        return jnp.moveaxis(g, 0, 1).reshape((g.shape[1], n) + g.shape[3:])
    rows = {}
    for n in (int(float(v)) for v in args.sizes.split(",")):
        mesh = device_mesh() if n % jax.device_count() == 0 else None
        _, states = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(jax.random.split(key, n), p)
        states = put_sharded(states, mesh)
        actions = 0.1 * jnp.ones((args.steps, n, 2))
        c_f, _ = compile_and_first(forward, states, actions)
        c_g, _ = compile_and_first(gradient, actions, states)
        t = interleaved({"forward": (forward, (states, actions)),
                         "gradient": (gradient, (actions, states))}, repeats=args.repeats)
        f, g = t["forward"]["median_s"], t["gradient"]["median_s"]
        rows[str(n)] = {"trucks": n, "steps": args.steps, "devices": 1 if mesh is None
                        else mesh.size, "compile_s": {"forward": c_f, "gradient": c_g},
                        "forward": t["forward"], "gradient": t["gradient"],
                        "steps_per_s": n * args.steps / f,
                        "steps_per_s_with_gradient": n * args.steps / g,
                        "grad_chunk": min(n, args.grad_chunk),
                        "gradient_over_forward": g / f}
        print(f"[bench_env] N = {n}: {n * args.steps / f:.0f} steps/s, with gradient "
              f"{n * args.steps / g:.0f} ({g / f:.1f}x)", file=sys.stderr)
    result = {"machine": machine(), "env": {"scenario": "increasing-curve", "dt": env.dt,
                                             "substeps": env.solve.fixed_steps,
                                             "randomised": list(PAPER_PARAMETERS)},
              "sizes": rows}
    emit(result, args.out)


if __name__ == "__main__":
    main()
