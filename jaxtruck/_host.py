"""Settings of XLA's CPU backend, which it reads once, when JAX starts it (the first array or
computation of the process): call `configure_host` before that. Importing jaxtruck does not
start the backend, so `import jaxtruck; jaxtruck.configure_host(2)` works at the top of a
script or notebook. The CLI and the benchmarks call it for you.

Three settings matter for this workload (their effect is measured by the benchmark suite,
`python benchmarks/run.py`; see the performance page of the documentation):

- **Host devices.** One XLA CPU device runs a batch on one core; splitting the host into N
  devices (`--xla_force_host_platform_device_count=N`) lets `uncertainty.rollout` shard a batch
  over them.
- **Small dots outside YNNPACK.** The model stores the values many kernels read with a product
  by a small identity matrix (`model._kinematics.store`), about eight per evaluation. XLA's CPU
  backend hands every dot to a YNNPACK fusion by default, whose per-call overhead dominates a
  2 x 2 product; with `--xla_cpu_experimental_ynn_fusion_type=` (empty: no YNNPACK fusions)
  XLA emits them itself: the paper's window 1.2-1.3x faster, the ensemble throughput 1.2x on
  2 cores (`python benchmarks/run.py` against the same with `--ynn-dots`), with the same
  states (no difference at all in the window; `tests/test_host.py` checks 1e-12). The flag
  is experimental in XLA, so it is set only when this jaxlib knows it (an unknown flag
  aborts the process).
- **XLA's earlier fusion emitters.** `--xla_cpu_use_fusion_emitters=false` has XLA's CPU
  backend generate its fused loops with the emitters it used before its MLIR fusion
  emitters. For this model most compiles are shorter, and forward-mode tangents and
  reverse-mode gradients cost 1.4-2.8 times less against a forward run (six sensitivities by
  `jax.jacfwd`, the estimation's gradients), at the cost of forward runs: 5-16 % slower in
  batches, up to about 47 % for one rollout (`python benchmarks/run.py` against the same
  with `--fusion-emitters`; the design notes give the numbers). Set only when this jaxlib
  knows the flag, like the one above.

A fourth, off by default: **XLA's multi-output fusion**
(`--xla_backend_extra_options=xla_cpu_use_multi_output_fusion`), fused loops with several
outputs, so a value several kernels read is computed once. It makes derivatives slower; with
the MLIR emitters and `TractorSemitrailer(form="scalar")` it is the fastest setting measured
for forward-only ensembles (`python benchmarks/bench_form.py`).

A fifth, off by default: **fused loops**
(`--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=...`). XLA's CPU backend
runs a loop body as a sequence of kernels, one call each per iteration: for the RK4 scan over
a chunk of 50 samples, a few hundred calls per step, whose dispatch, not the arithmetic,
bounds the time. With this option XLA compiles every while loop that touches less than
`FUSED_LOOP_BYTES` per iteration and holds no library call (a host callback, a dot handed
to Eigen) into one kernel: the whole step loop becomes one call. One solve then runs several
times faster, its derivatives up to a few times, and ensembles gain most with the scalar form
and the stages as a loop (`SolveConfig(scan_stages=True)`). Every fused loop compiles longer,
so a run that is mostly compilation (`jaxtruck paper --quick`) is slower with it; see the
performance page.
"""

import mmap
import os
from pathlib import Path


DEVICES_FLAG = "--xla_force_host_platform_device_count"
YNN_FLAG = "--xla_cpu_experimental_ynn_fusion_type"
EMITTERS_FLAG = "--xla_cpu_use_fusion_emitters"
EXTRA_FLAG = "--xla_backend_extra_options"
MOF_OPTION = "xla_cpu_use_multi_output_fusion"
FUSED_LOOPS_OPTION = "xla_cpu_small_while_loop_byte_threshold"
FUSED_LOOP_BYTES = 100_000_000  # every RK4 scan of a chunk of `rollout` (512 samples) is below


def _jaxlib_knows(flag: str) -> bool:
    """Whether the installed jaxlib's binary holds the flag's name (read without importing
    jaxlib's extension, which would not start the backend but costs a second)."""
    import importlib.util

    spec = importlib.util.find_spec("jaxlib")
    if spec is None or not spec.submodule_search_locations:
        return False
    name = flag.lstrip("-").encode()
    for lib in Path(next(iter(spec.submodule_search_locations))).glob("*.so"):
        try:
            with open(lib, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
                if m.find(name) >= 0:
                    return True
        except (OSError, ValueError):  # (an empty file cannot be mapped)
            continue
    return False


def cores() -> int:
    """The CPU cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def host_flags(devices: int | None = None, *, ynn_dots: bool = False,
               fusion_emitters: bool = False, multi_output_fusion: bool = False,
               fused_loops: bool = False, flags: str | None = None) -> str:
    """The XLA_FLAGS `configure_host` would set: `flags` (default the environment's) with
    the device count (`devices` > 1), the YNNPACK setting, the fusion emitters', the
    multi-output fusion and the fused loops added where `flags` does not already name them
    (what the user set wins; `--xla_backend_extra_options` is one flag for the last two)."""
    flags = os.environ.get("XLA_FLAGS", "") if flags is None else flags
    if devices is not None:
        if int(devices) != devices or devices < 1:
            raise ValueError(f"configure_host: devices must be an integer >= 1, got {devices!r}")
        if devices > 1 and DEVICES_FLAG not in flags:
            flags = f"{flags} {DEVICES_FLAG}={int(devices)}"
    if not ynn_dots and YNN_FLAG not in flags and _jaxlib_knows(YNN_FLAG):
        flags = f"{flags} {YNN_FLAG}="
    if not fusion_emitters and EMITTERS_FLAG not in flags and _jaxlib_knows(EMITTERS_FLAG):
        flags = f"{flags} {EMITTERS_FLAG}=false"
    extra = [MOF_OPTION] if multi_output_fusion and _jaxlib_knows(MOF_OPTION) else []
    if fused_loops and _jaxlib_knows(FUSED_LOOPS_OPTION):
        extra.append(f"{FUSED_LOOPS_OPTION}={FUSED_LOOP_BYTES}")
    if extra and EXTRA_FLAG not in flags:
        flags = f"{flags} {EXTRA_FLAG}={','.join(extra)}"
    return flags.strip()


def configure_host(devices: int | None = None, *, ynn_dots: bool = False,
                   fusion_emitters: bool = False, multi_output_fusion: bool = False,
                   fused_loops: bool = False) -> str:
    """Set this process's XLA_FLAGS for the CPU backend before JAX starts it.

    - `devices`: split the host into this many XLA devices (default: leave the count alone;
      `len(os.sched_getaffinity(0))` is one per core).
    - `ynn_dots`: keep XLA's default of YNNPACK fusions for dots (default False: XLA emits
      the model's small dots itself, faster here; see the module docstring).
    - `fusion_emitters`: keep XLA's default of its MLIR fusion emitters (default False: the
      earlier emitters, which compile faster and make derivatives cheaper here; see the
      module docstring).
    - `multi_output_fusion`: let XLA's CPU backend fuse loops with several outputs
      (`--xla_backend_extra_options=xla_cpu_use_multi_output_fusion`; default False).
    - `fused_loops`: compile each small while loop (the RK4 scan of a chunk) into one kernel
      (`xla_cpu_small_while_loop_byte_threshold`, the same flag; default False; see the
      module docstring).

    Flags already in XLA_FLAGS win. Returns the XLA_FLAGS now set. `RuntimeError` if JAX's
    backend has already started (the flags would be ignored silently)."""
    from jax._src import xla_bridge

    if xla_bridge.backends_are_initialized():
        raise RuntimeError("configure_host: JAX's backend has already started (an array or a "
                           "computation was made), so XLA would ignore new flags; call it "
                           "first, right after the imports")
    os.environ["XLA_FLAGS"] = host_flags(devices, ynn_dots=ynn_dots,
                                         fusion_emitters=fusion_emitters,
                                         multi_output_fusion=multi_output_fusion,
                                         fused_loops=fused_loops)
    return os.environ["XLA_FLAGS"]
