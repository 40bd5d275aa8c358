"""The vector field's two forms (`TractorSemitrailer(form=...)`, the same equations to
round-off) against each other, in the same process: `"arrays"` (the default: arrays over
the two bodies and the tyre stations) and `"scalar"` (written out per body and per station).

Cases, each form of each tyre (`--tyres linear,mf`; mf: the Magic Formula matched to the
paper's stiffnesses):

- `per_call`: XLA's count for one `rhs` call, alone and in a vmapped batch of 100: flops,
  transcendentals and fused kernels (`fusion` instructions of the compiled module);
- `window`: the paper's 5 s ramp-steer window over N sampled trucks (`uncertainty.rollout`,
  `--devices` host devices), RK4 dt 0.05 in the `lax.scan` with the stages written out and
  as a loop (`scan_stages`), for each N of `--sizes`; and Tsit5 at rtol 1e-6 for the first N;
- `sensitivities`: one rollout (Tsit5 1e-6) and its six sensitivities by `jax.jacfwd`;
- `gradient`: the reverse-mode gradient of a least-squares loss of one rollout to the six
  (the shape of the estimation's loss).

    python benchmarks/bench_form.py [--sizes 1e2,1e3,1e4] [--tyres linear,mf] [--repeats 5]
                                    [--devices 2] [--chunk-size 512] [--out FILE.json]

Prints one JSON object (and writes it to --out): per case and form the compile time (first
call), the run time (median and minimum of `--repeats`, the forms interleaved), the ratios
scalar / arrays and the largest state difference between the forms.
"""

import argparse
import sys
from pathlib import Path


sys.path.insert(0, str(Path(__file__).parent))
ap = argparse.ArgumentParser()
ap.add_argument("--sizes", default="1e2,1e3,1e4")
ap.add_argument("--tyres", default="linear,mf")
ap.add_argument("--repeats", type=int, default=5)
ap.add_argument("--devices", type=int, default=2)
ap.add_argument("--chunk-size", type=int, default=512,
                help="samples per compiled batch of the window's rollout (default 512)")
ap.add_argument("--out", default=None)
import _harness  # noqa: E402 (before JAX starts)


_harness.add_host_arguments(ap)
args = ap.parse_args()
_harness.set_host_flags(args, args.devices)


import jax


jax.config.update("jax_enable_x64", True)
import diffrax as dfx
import jax.numpy as jnp
from _harness import compare, emit, machine, xla_cost

import jaxtruck as jt
from jaxtruck.uncertainty import PAPER_PARAMETERS, Uniform, rollout


P = jt.TruckParams.nominal()
SCEN = jt.ramp_steer()
TS = jnp.linspace(0.0, 5.0, 101)
FORMS = ("arrays", "scalar")
TYRES = {"linear": jt.LinearTyre, "mf": jt.MagicFormula.matched}


def rk4(scan):
    return jt.SolveConfig(solver=jt.RK4(), dt0=0.05, fixed_steps=100, scan_stages=scan)


def forms(tyre, make):
    """`make(model)` for the model of each form: the settings of `compare`."""
    return {f: make(jt.TractorSemitrailer(tyre=TYRES[tyre](), form=f)) for f in FORMS}


def summary(row, what):
    r = row["scalar"]["over_first"]
    print(f"[bench_form] {what}: scalar / arrays compile x{r['compile']:.2f}, "
          f"run x{r['run']:.2f}", file=sys.stderr)
    return row


def per_call(tyre):
    x = SCEN.initial_state(P)
    u = jnp.array([0.05, 0.01, 0.01], x.dtype)
    out = {}
    for f in FORMS:
        m = jt.TractorSemitrailer(tyre=TYRES[tyre](), form=f)
        fn = lambda x, u, q, m=m: m.vector_field(0.0, x, u, q)
        out[f] = {"single": xla_cost(fn, x, u, P),
                  "batch_100": xla_cost(jax.vmap(fn, (0, None, None)), jnp.tile(x, (100, 1)),
                                        u, P)}
    return out


def window(tyre, n, kinds):
    batch = Uniform.relative(P, PAPER_PARAMETERS, 0.15).sample(jax.random.key(0), n)
    rows = {}
    for kind in kinds:
        solve = {"rk4-scan": rk4(False), "rk4-scan-loop": rk4(True),
                 "tsit5": jt.SolveConfig(rtol=1e-6, atol=1e-8)}[kind]
        make = lambda m, solve=solve: (lambda b: rollout(
            m, SCEN, b, ts=TS, solve=solve, chunk_size=args.chunk_size).trajectory.x)
        rows[kind] = summary(compare(forms(tyre, make), (batch,), args.repeats),
                             f"{tyre}, window N = {n}, {kind}")
    return rows


def sensitivities(tyre):
    names = list(PAPER_PARAMETERS)
    theta = jnp.asarray(P.values(names))

    def x_of(m, th, **kw):
        return jt.simulate(m, SCEN, P.with_values(names, th), ts=TS, outputs=False,
                           validate=False, **kw).x
    rollout_ = compare(forms(tyre, lambda m: jax.jit(lambda th: x_of(m, th))), (theta,),
                       args.repeats)
    jac = compare(forms(tyre, lambda m: jax.jit(jax.jacfwd(
        lambda th: x_of(m, th, adjoint=dfx.ForwardMode())))), (theta,), args.repeats)
    for f in FORMS:
        jac[f]["over_rollout"] = jac[f]["median_s"] / rollout_[f]["median_s"]
    return {"rollout": summary(rollout_, f"{tyre}, one rollout"),
            "jacfwd": summary(jac, f"{tyre}, six sensitivities")}


def gradient(tyre):
    names = list(PAPER_PARAMETERS)
    theta = jnp.asarray(P.values(names))
    y = jt.simulate(jt.TractorSemitrailer(), SCEN, P, ts=TS, outputs=False).x

    def loss(m, th):
        x = jt.simulate(m, SCEN, P.with_values(names, th), ts=TS, outputs=False,
                        validate=False).x
        return 0.5 * jnp.sum((x - y) ** 2)
    row = compare(forms(tyre, lambda m: jax.jit(jax.grad(lambda th: loss(m, th)))),
                  (theta * 1.01,), args.repeats)
    return summary(row, f"{tyre}, reverse-mode gradient")


def main():
    sizes = [int(float(v)) for v in args.sizes.split(",")]
    cases = {}
    for tyre in args.tyres.split(","):
        print(f"[bench_form] {tyre} tyre", file=sys.stderr)
        c = {"per_call": per_call(tyre), "window": {}}
        for i, n in enumerate(sizes):
            kinds = ["rk4-scan", "rk4-scan-loop"] + (["tsit5"] if i == 0 else [])
            c["window"][str(n)] = window(tyre, n, kinds)
        c["sensitivities"] = sensitivities(tyre)
        c["gradient"] = gradient(tyre)
        cases[tyre] = c
    emit({"machine": machine(), "devices": args.devices, "sizes": sizes, "cases": cases},
         args.out)


if __name__ == "__main__":
    main()
