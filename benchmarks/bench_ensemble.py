"""Ensemble benchmark: the paper's re-initialised horizon protocol on the increasing curve.

    python benchmarks/bench_ensemble.py [--devices 2] [--repeats 7] [--sizes 1e2,1e3,1e4,1e5]
                                        [--float32] [--skip-window] [--skip-study]
                                        [--skip-throughput]

Cases (eps = 15 %, the paper's six parameters, seed 0):
- `window`: one window of the protocol (the last, 17-22 s: 100 sampled models + the nominal,
  5 s horizon, 101 saved points), as `ensemble.predict` runs it, on 1 device and on all devices,
  interleaved; at rtol 1e-6 (the default) and 1e-4, with the error of each against an
  rtol 1e-10 solve;
- `study`: the full IC study, 18 windows x 3 eps x 101 models, on 1 and on all devices;
- `throughput`: samples per second of N models in that window, keeping only each model's peak
  trailer roll (`rollout(..., summary=...)`), on all devices; compile (first call) apart;
- `float32`: the window case rerun in a float32 subprocess, with its error against float64
  (the same 100 models: float32 draws from a key differ from float64 draws).

On a GPU machine: `benchmarks/gpu.sh` (throughput up to 1e6 samples, float64 and float32).

The host devices are made with XLA_FLAGS=--xla_force_host_platform_device_count=<devices>,
XLA's YNNPACK fusions for dots are off unless --ynn-dots, and XLA's earlier fusion emitters are
used unless --fusion-emitters (`jaxtruck.configure_host`, set here before JAX starts; what
XLA_FLAGS already sets wins). Prints one JSON object.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


ap = argparse.ArgumentParser()
ap.add_argument("--devices", type=int, default=2)
ap.add_argument("--repeats", type=int, default=7)
ap.add_argument("--sizes", default="1e2,1e3,1e4,1e5")
ap.add_argument("--chunk-size", type=int, default=512)
ap.add_argument("--float32", action="store_true")
ap.add_argument("--skip-window", action="store_true")
ap.add_argument("--skip-study", action="store_true")
ap.add_argument("--skip-throughput", action="store_true")
ap.add_argument("--save-window", help=argparse.SUPPRESS)  # float32 child: write x here
ap.add_argument("--values", help=argparse.SUPPRESS)  # float32 child: the parent's samples
sys.path.insert(0, str(Path(__file__).parent))
import _harness  # noqa: E402 (before JAX starts: importing jax does not start it)


_harness.add_host_arguments(ap)
args = ap.parse_args()
_harness.set_host_flags(args, args.devices)

import jax


jax.config.update("jax_enable_x64", not args.float32)
import numpy as np
from _harness import emit, interleaved, machine

import jaxtruck as jt
from jaxtruck.uncertainty import (
    PAPER_PARAMETERS,
    PeakRoll,
    Uniform,
    make_protocol,
    parameter_sets,
    predict,
    rollout,
)


REF = jt.SolveConfig(rtol=1e-10, atol=1e-12)  # the reference solves


EPS, WINDOW = 0.15, 17


def timed_first(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def errors(x, ref, names):
    pos = [names.index(s) for s in ("x_t", "y_t", "x_s", "y_s")]
    roll = names.index("roll_s")
    return {"position_m": float(np.abs(x[..., pos] - ref[..., pos]).max()),
            "roll_s_rad": float(np.abs(x[..., roll] - ref[..., roll]).max())}


def main():
    p = jt.TruckParams.nominal()
    protocol = make_protocol(jt.increasing_curve(), p)
    dist = Uniform.relative(p, PAPER_PARAMETERS, EPS)
    devs = jax.devices()
    out = {"machine": machine(), "scenario": "increasing-curve", "eps": EPS,
           "wrt": list(PAPER_PARAMETERS), "window": WINDOW}
    win = protocol.subset([WINDOW])
    names = protocol.state_names

    if not args.skip_window:
        # the same models in both precisions (float32 draws differ from float64 draws)
        values = (np.load(args.values) if args.values else
                  np.asarray(dist.sample_values(jax.random.key(0), 100)))
        # (no float32 reference: rtol 1e-10 is below its resolution; the parent compares)
        ref = (None if args.float32 else
               predict(win, dist, values=values, solve=REF).x)
        if args.save_window:
            np.save(args.save_window, predict(win, dist, values=values).x)
        cases, compile_s, err = {}, {}, {}
        for rtol in (1e-6, 1e-4):
            for label, d in (("1dev", devs[:1]), (f"{len(devs)}dev", devs)):
                name = f"rtol={rtol:g},{label}"
                fn = (lambda d=d, rtol=rtol: predict(
                    win, dist, values=values, devices=d,
                    solve=jt.SolveConfig(rtol=rtol, atol=rtol * 1e-2)).x)
                compile_s[name], x = timed_first(fn)
                if ref is not None:
                    err[name] = errors(x, ref, names)
                cases[name] = (fn, ())
        run = interleaved(cases, repeats=args.repeats)
        base = run["rtol=1e-06,1dev"]["median_s"]
        out["window_100_samples"] = {
            "what": "one window: 100 sampled models + the nominal, 5 s horizon, predict()",
            "compile_s": {k: round(v, 3) for k, v in compile_s.items()}, "run_s": run,
            "speedup_vs_rtol1e-6_1dev": {k: round(base / v["median_s"], 2)
                                         for k, v in run.items()},
            "error_vs_rtol1e-10": err}

    if not args.skip_study and not args.float32:
        cases = {}
        for label, d in (("1dev", devs[:1]), (f"{len(devs)}dev", devs)):
            def study(d=d):
                return [predict(protocol, Uniform.relative(p, PAPER_PARAMETERS, e), n=100,
                                devices=d).x for e in (0.05, 0.10, 0.15)]
            cases[label] = (study, ())
        compile_s = {k: round(timed_first(fn)[0], 3) for k, (fn, _) in cases.items()}
        run = interleaved(cases, repeats=max(3, args.repeats // 2))
        W = int(protocol.t0.shape[0])
        out["ic_study"] = {"what": f"{W} windows x 3 eps x 101 models = {W * 3 * 101} rollouts",
                           "compile_s": compile_s, "run_s": run,
                           "speedup_2dev": round(run["1dev"]["median_s"]
                                                 / run[f"{len(devs)}dev"]["median_s"], 2)}

    if not args.skip_throughput:
        rows = {}
        for n in (int(float(s)) for s in args.sizes.split(",")):
            draws = dist.sample_values(jax.random.key(1), n)
            params = parameter_sets(p, dist.names, draws)
            x0 = np.repeat(np.asarray(win.x0), n, 0)
            ts = np.repeat(np.asarray(win.ts), n, 0)

            def fn():
                return rollout(win.model, win.scenario, params, x0=x0, ts=ts,
                               controller=win.replay, summary=peak_roll,
                               chunk_size=args.chunk_size).trajectory
            first, r = timed_first(fn)
            second, _ = timed_first(fn)
            rows[str(n)] = {"first_call_s": round(first, 3), "run_s": round(second, 3),
                            "samples_per_s": round(n / second, 1),
                            "failed": int(np.isnan(r).sum())}
        out["throughput"] = {"what": "N models in the window, peak trailer roll kept",
                             "devices": len(devs), "chunk_size": args.chunk_size, "rows": rows}

    if not args.float32 and not args.skip_window:
        with tempfile.TemporaryDirectory() as tmp:
            path, vpath = Path(tmp) / "x32.npy", Path(tmp) / "values.npy"
            np.save(vpath, values)
            r = subprocess.run([sys.executable, __file__, "--float32", "--skip-study",
                                "--skip-throughput",
                                "--devices", str(args.devices), "--repeats", str(args.repeats),
                                "--save-window", str(path), "--values", str(vpath)],
                               capture_output=True, text=True, env=os.environ.copy())
            if r.returncode:
                out["float32"] = {"error": r.stderr[-2000:]}
            else:
                child = json.loads(r.stdout)
                x32 = np.load(path).astype(np.float64)
                ref = predict(win, dist, values=values, solve=REF).x
                child["window_100_samples"]["error_vs_float64_rtol1e-10_at_rtol1e-6"] = \
                    errors(x32, ref, names)
                out["float32"] = child["window_100_samples"]
                base = out["window_100_samples"]["run_s"]
                out["float32"]["speedup_vs_float64_same_case"] = {
                    k: round(base[k]["median_s"] / v["median_s"], 2)
                    for k, v in child["window_100_samples"]["run_s"].items()}
    emit(out)


def peak_roll(traj, params):  # a module-level summary: compiled once per shape
    return PeakRoll()(traj, params)


if __name__ == "__main__":
    main()
