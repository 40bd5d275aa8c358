"""Shared benchmark harness: machine facts, compile time apart from run time, interleaved
repeats, JSON out. Timings are wall-clock medians and minima of repeats after a warm-up."""

import json
import os
import platform
import statistics
import sys
import time

import jax
import numpy as np


_COMPILES = [0]


def _count(name, duration, **kw):
    if name == "/jax/core/compile/backend_compile_duration":
        _COMPILES[0] += 1


jax.monitoring.register_event_duration_secs_listener(_count)


def add_host_arguments(ap) -> None:
    """The `--ynn-dots`, `--fusion-emitters`, `--multi-output-fusion` and `--fused-loops`
    switches every benchmark takes (`set_host_flags`)."""
    ap.add_argument("--ynn-dots", action="store_true",
                    help="keep XLA's YNNPACK fusions for dots (default off, as the CLI sets "
                         "it: jaxtruck.configure_host)")
    ap.add_argument("--fusion-emitters", action="store_true",
                    help="keep XLA's MLIR fusion emitters (default off: the earlier emitters, "
                         "as the CLI sets it: jaxtruck.configure_host)")
    ap.add_argument("--multi-output-fusion", action="store_true",
                    help="let XLA's CPU backend fuse loops with several outputs (default off, "
                         "as the CLI sets it: jaxtruck.configure_host)")
    ap.add_argument("--fused-loops", action="store_true",
                    help="compile each small while loop into one kernel (default off, as the "
                         "CLI sets it: jaxtruck.configure_host)")


def set_host_flags(args, devices: int | None = None) -> None:
    """XLA_FLAGS for this process (`jaxtruck._host.host_flags`: `devices` host devices, YNNPACK
    for dots unless --ynn-dots, the earlier fusion emitters unless --fusion-emitters, XLA's
    multi-output fusion with --multi-output-fusion, fused loops with --fused-loops), before JAX
    starts its backend (importing it does not)."""
    from jaxtruck._host import host_flags

    os.environ["XLA_FLAGS"] = host_flags(devices, ynn_dots=args.ynn_dots,
                                         fusion_emitters=args.fusion_emitters,
                                         multi_output_fusion=args.multi_output_fusion,
                                         fused_loops=args.fused_loops)


def machine() -> dict:
    import diffrax
    import equinox

    import jaxtruck

    dev = jax.devices()[0]
    argv = list(sys.argv)
    if "--out" in argv:  # where the JSON went is not part of what was measured
        i = argv.index("--out")
        del argv[i:i + 2]
    return {
        "command": " ".join(["python", f"benchmarks/{os.path.basename(argv[0])}", *argv[1:]]),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "platform": platform.platform(), "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(), "python": platform.python_version(),
        "jax": jax.__version__, "diffrax": diffrax.__version__, "equinox": equinox.__version__,
        "jaxtruck": jaxtruck.__version__, "device_kind": dev.device_kind,
        "devices": jax.device_count(),
        "dtype": "float64" if jax.config.jax_enable_x64 else "float32",
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }


def xla_cost(fn, *args) -> dict:
    """XLA's count for one call of `fn(*args)`, compiled: flops, transcendentals and fused
    kernels (the `fusion` instructions of the compiled module)."""
    c = jax.jit(fn).lower(*args).compile()
    ca = c.cost_analysis()
    ca = ca[0] if isinstance(ca, list) else ca
    return {"flops": ca.get("flops"), "transcendentals": ca.get("transcendentals"),
            "fusions": c.as_text().count(" fusion(")}


def compile_and_first(fn, *args) -> tuple[float, object]:
    """Seconds of the first call (trace + compile + one run) and its result."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return time.perf_counter() - t0, out


def interleaved(cases: dict, repeats: int = 7, number: int = 1) -> dict:
    """Run every case `repeats` times, round-robin (so drift of a shared machine hits all cases
    alike), each timing `number` calls. Returns {name: {"median_s", "min_s", "compiles"}} per
    call; `compiles` counts XLA backend compilations during the timed calls (0 when nothing
    retraces: the cases are warmed up first by the caller)."""
    times = {name: [] for name in cases}
    compiles = dict.fromkeys(cases, 0)
    for _ in range(repeats):
        for name, (fn, args) in cases.items():
            c0 = _COMPILES[0]
            t0 = time.perf_counter()
            for _ in range(number):
                out = fn(*args)
            jax.block_until_ready(out)
            times[name].append((time.perf_counter() - t0) / number)
            compiles[name] += _COMPILES[0] - c0
    return {name: {"median_s": statistics.median(t), "min_s": min(t), "compiles": compiles[name]}
            for name, t in times.items()}


def compare(makes: dict, inputs: tuple, repeats: int = 5, states=lambda out: out) -> dict:
    """Settings of one case against the first: `makes` {name: function of `inputs`}. Each is
    compiled (its first call timed), then all are timed interleaved. Per setting: `compile_s`,
    the timings, `over_first` (compile and run time over the first setting's) and
    `max_state_difference` to the first setting (of `states(output)`)."""
    fns, firsts, row = dict(makes), {}, {}
    for name, fn in fns.items():
        c, firsts[name] = compile_and_first(fn, *inputs)
        row[name] = {"compile_s": c}
    t = interleaved({n: (f, inputs) for n, f in fns.items()}, repeats=repeats)
    base = next(iter(fns))
    ref = np.asarray(states(firsts[base]), float)
    for name in fns:
        row[name].update(t[name])
        row[name]["over_first"] = {"compile": row[name]["compile_s"] / row[base]["compile_s"],
                                   "run": t[name]["median_s"] / t[base]["median_s"]}
        row[name]["max_state_difference"] = float(np.max(np.abs(
            np.asarray(states(firsts[name]), float) - ref)))
    return row


def emit(result: dict, out: str | None = None):
    """Print `result` as JSON, and write it to the file `out` (whole or not at all)."""
    print(json.dumps(result, indent=1))
    if out:
        tmp = out + ".tmp"
        with open(tmp, "w") as f:
            json.dump(result, f, indent=1)
        os.replace(tmp, out)
