"""Parameter-estimation benchmark on the shipped data set (data/synthetic): time to converge
with each optimiser (Optimistix Levenberg-Marquardt; Optax L-BFGS and Adam) and each loss
(output error; multiple shooting in 2 s segments), and the cost of one loss + gradient
evaluation (reverse mode), of the residuals with their block Jacobian (forward mode) and of
the residuals alone (one forward simulation of every run), in the same process.

    python benchmarks/bench_estimation.py [--runs ramp-steer,sine-steer,lane-change]
        [--free ...] [--methods lm,lbfgs,adam] [--losses output-error,multiple-shooting]
        [--repeats 5]

Each fit runs twice from the same start: the first call's time includes compilation, the
second is the run time (nothing is recompiled). Accuracy: the largest relative error of the
estimates against the truth the data were made with (data/synthetic/true_params.toml).
Prints one JSON object.
"""

import argparse
import sys
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).parent))
ROOT = Path(__file__).parent.parent
ap = argparse.ArgumentParser()
ap.add_argument("--runs", default="ramp-steer,sine-steer,lane-change")
# the eight parameters the shipped truth changes (freeing fewer leaves the others wrong, and
# the estimates biased)
ap.add_argument("--free", default="axles.front.C_alpha,axles.drive.C_alpha,"
                                  "axles.trailer.C_alpha,trailer.h,trailer.Ixx,trailer.Izz,"
                                  "tractor.Izz,axles.trailer.k_arb")
ap.add_argument("--methods", default="lm,lbfgs,adam")
ap.add_argument("--losses", default="output-error,multiple-shooting")
ap.add_argument("--segment", type=float, default=2.0)
ap.add_argument("--repeats", type=int, default=5)
import _harness  # noqa: E402 (before JAX starts: importing jax does not start it)


_harness.add_host_arguments(ap)
args = ap.parse_args()
_harness.set_host_flags(args)


import jax


jax.config.update("jax_enable_x64", True)
import equinox as eqx
import jax.numpy as jnp
import numpy as np
from _harness import compile_and_first, emit, interleaved, machine

import jaxtruck as jt
from jaxtruck import estimation as est
from jaxtruck.io import load_dataset, load_params


STEPS = {"lm": 100, "lbfgs": 100, "adam": 300}


def main():
    names = [n.strip() for n in args.runs.split(",") if n.strip()]
    runs = [r for r in load_dataset(ROOT / "data" / "synthetic") if r.name in names]
    exps = [est.Experiment.from_recording(r) for r in runs]
    free = tuple(n.strip() for n in args.free.split(",") if n.strip())
    model, p0 = jt.TractorSemitrailer(), jt.TruckParams.nominal()
    truth = np.asarray(load_params(ROOT / "data" / "synthetic" / "true_params.toml")
                       .values(free))
    out = {"machine": machine(), "runs": [e.name for e in exps],
           "samples": int(sum(np.asarray(e.mask).sum() for e in exps)), "free": free,
           "start": "nominal", "fits": [], "evaluations": {}}

    # cost of one evaluation, output error: residuals, loss + gradient, residuals + Jacobian
    tf = est.Transform.around(p0, free)
    sc = est.signal_scales(exps)
    pb = est.Problem(model, p0, tf, tuple(est.Segments.cut(e, None) for e in exps),
                     tuple(jnp.asarray([sc[n] for n in e.measured]) for e in exps))
    w = jnp.zeros(len(free))
    res = eqx.filter_jit(lambda pb, w: pb.residuals(w))
    vg = eqx.filter_jit(lambda pb, w: jax.value_and_grad(pb.loss)(w))
    rj = eqx.filter_jit(lambda pb, w: pb.residuals_and_jacobian(w))
    cases = {}
    for name, fn in (("residuals (forward simulation of every run)", res),
                     ("loss + gradient (reverse mode)", vg),
                     ("residuals + Jacobian (forward mode, block)", rj)):
        c, _ = compile_and_first(fn, pb, w)
        out["evaluations"][name] = {"compile_and_first_s": c}
        cases[name] = (fn, (pb, w))
    timing = interleaved(cases, repeats=args.repeats)
    base = timing["residuals (forward simulation of every run)"]["median_s"]
    for name, t in timing.items():
        out["evaluations"][name].update(t, ratio_to_forward=t["median_s"] / base)

    for loss in args.losses.split(","):
        for method in args.methods.split(","):
            kw = dict(method=method, loss=loss, segment=args.segment, steps=STEPS[method],
                      learning_rate=0.02)
            t0 = time.perf_counter()
            est.fit(model, p0, exps, free, **kw)
            first = time.perf_counter() - t0
            t0 = time.perf_counter()
            r = est.fit(model, p0, exps, free, **kw)
            second = time.perf_counter() - t0
            out["fits"].append({
                "method": method, "loss": loss, "steps": r.steps, "success": r.success,
                "first_call_s": first, "run_s": second, "compile_s_approx": first - second,
                "loss_start": r.loss_history[0], "loss_end": r.loss_history[-1],
                "max_rel_error_vs_truth": float(np.max(np.abs(r.values / truth - 1))),
                "max_abs_z_vs_truth": float(np.max(np.abs((r.values - truth) / r.std))),
            })
            print(out["fits"][-1], file=sys.stderr, flush=True)
    emit(out)


if __name__ == "__main__":
    main()
