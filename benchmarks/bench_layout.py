"""The layout of the batch axis in the RK4 scan's carry: samples first (`(B, n)`, what
`jax.vmap` of one truck's scan carries, and so what `uncertainty.rollout` runs) against
samples last (`(n, B)`: each state a contiguous row of the batch, the vector field vmapped
with `in_axes=1, out_axes=1` so that every intermediate is a `(B,)` row), in the same process.

The workload is the paper's 5 s ramp-steer window (100 RK4 steps of 0.05 s, open loop, every
step saved) over N sampled trucks, for each form of the vector field (`--forms
arrays,scalar`) and each N of `--sizes`. Both layouts run the same chunks (`--chunk-size`
samples of a device's share a compiled batch, a `lax.map` over them) on `--devices` host
devices (`jax.shard_map` of the samples, as `rollout` splits them). `rollout` itself (chunks
of 512 over all devices), and beside it samples first with its states copied to the host
(what `rollout` returns), are the other settings, for reference.

    python benchmarks/bench_layout.py [--sizes 1e2,1e3,1e4,1e5] [--forms arrays,scalar]
                                      [--chunk-size 500] [--repeats 3] [--devices 2]
                                      [--out FILE.json]

Prints one JSON object (and writes it to --out): per form and N, each setting's compile time
(its first call), run time (median and minimum of `--repeats`, the settings interleaved), the
ratios to samples first and the largest state difference to it.
"""

import argparse
import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).parent))
ap = argparse.ArgumentParser()
ap.add_argument("--sizes", default="1e2,1e3,1e4,1e5")
ap.add_argument("--forms", default="arrays,scalar")
ap.add_argument("--chunk-size", type=int, default=500)
ap.add_argument("--repeats", type=int, default=3)
ap.add_argument("--devices", type=int, default=2)
ap.add_argument("--out", default=None)
import _harness  # noqa: E402 (before JAX starts)


_harness.add_host_arguments(ap)
args = ap.parse_args()
_harness.set_host_flags(args, args.devices)


import jax


jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np
from _harness import emit, machine
from jax.sharding import Mesh, NamedSharding, PartitionSpec

import jaxtruck as jt
from jaxtruck.sim import ClosedLoop, rk4_scan
from jaxtruck.uncertainty import PAPER_PARAMETERS, Uniform, rollout


P = jt.TruckParams.nominal()
SCEN = jt.ramp_steer()
TS = jnp.linspace(0.0, 5.0, 101)
DT, STEPS = 0.05, 100
SOLVE = jt.SolveConfig(solver=jt.RK4(), dt0=DT, fixed_steps=STEPS)
MESH = Mesh(np.array(jax.devices()[:args.devices]), ("samples",))


def chunks(batch, size):
    """`(n_chunks, size, ...)` the batch's leaves (each device's share)."""
    return jax.tree.map(lambda a: a.reshape((-1, size) + a.shape[1:]), batch)


def kernel(model, last: bool, size: int):
    """The window over a batch (leading axis B) in chunks of `size`: `(B, 101, ny)` states
    (samples first) or `(101, ny, B)` (samples last)."""
    system = ClosedLoop(model, SCEN.controller, len(model.state_names(P)))
    y0_of = lambda p: system.initial(SCEN.initial_state(p), p)

    def first(chunk):
        return jax.vmap(lambda p: rk4_scan(system.field, y0_of(p), 0.0, DT, STEPS, p))(chunk)

    def last_(chunk):
        field = jax.vmap(system.field, in_axes=(None, 1, 0), out_axes=1)
        return rk4_scan(field, jax.vmap(y0_of, out_axes=1)(chunk), 0.0, DT, STEPS, chunk)

    def local(batch):
        out = jax.lax.map(last_ if last else first, chunks(batch, size))
        if last:  # (chunks, 101, ny, size) -> (101, ny, B)
            return jnp.moveaxis(out, 0, -2).reshape(out.shape[1:3] + (-1,))
        return out.reshape((-1,) + out.shape[2:])

    spec = PartitionSpec("samples")
    out = PartitionSpec(None, None, "samples") if last else spec
    return jax.jit(jax.shard_map(local, mesh=MESH, in_specs=spec, out_specs=out))


def window(form, n):
    per_device = n // args.devices
    size = min(args.chunk_size, per_device)
    if n % args.devices or per_device % size:
        raise SystemExit(f"--sizes: N = {n} must split into {args.devices} devices x whole "
                         f"chunks of {size} (--chunk-size)")
    model = jt.TractorSemitrailer(form=form)
    batch = Uniform.relative(P, PAPER_PARAMETERS, 0.15).sample(jax.random.key(0), n)
    batch = jax.device_put(batch, NamedSharding(MESH, PartitionSpec("samples")))
    nx = len(model.state_names(P))
    first = kernel(model, False, size)
    makes = {"samples first": first,
             "samples last": kernel(model, True, size),
             # what rollout returns is on the host: the same kernel with that copy
             "samples first, to host": lambda b: np.asarray(first(b)),
             "rollout": lambda b: rollout(model, SCEN, b, ts=TS, solve=SOLVE,
                                          chunk_size=512).trajectory.x}
    # every setting's states as (B, 101, n): the vehicle's, samples first
    states = lambda o: (jnp.moveaxis(o, -1, 0) if o.shape[:1] == (101,) and o.shape[-1] == n
                        else o)[..., :nx]
    row = _harness.compare(makes, (batch,), args.repeats, states)
    for name, r in row.items():
        print(f"[bench_layout] {form}, N = {n}, {name}: compile {r['compile_s']:.1f} s, "
              f"run {1e3 * r['median_s']:.1f} ms (x{r['over_first']['run']:.2f})",
              file=sys.stderr)
    row["chunk_size"] = size
    return row


def main():
    sizes = [int(float(v)) for v in args.sizes.split(",")]
    cases = {f: {str(n): window(f, n) for n in sizes} for f in args.forms.split(",")}
    emit({"machine": machine(), "devices": args.devices, "sizes": sizes,
          "chunk_size": args.chunk_size, "cases": cases}, args.out)


if __name__ == "__main__":
    main()
