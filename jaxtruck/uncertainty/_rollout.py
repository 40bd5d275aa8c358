"""Ensembles: `simulate` over a batch of parameter sets (and initial states).

- `rollout(model, scenario, params, ...)`: one `simulate` per sample, vmapped, `throw=False`,
  with a per-sample `status` (0 = ok; `STATUS` says what the others mean). A failed sample's
  arrays are NaN and never change the others: a sample whose parameters are out of range
  (`TruckParams.is_valid`) runs as a copy of the first valid sample (no extra cost) and is
  masked, and a solver failure (maximum steps, non-finite state) stays in its own lane of the
  batch. Large batches run in chunks of `chunk_size` (the last padded, so one compiled
  shape serves all), with an optional progress bar.
- Sharding: when more than one device is visible (several GPUs, or a CPU started with
  `XLA_FLAGS=--xla_force_host_platform_device_count=2`, or several hosts after
  `jax.distributed.initialize()`), every chunk's sample axis is split over all devices with
  `jax.shard_map`; each device runs its own adaptive solves, with no communication until the
  results are gathered. Nothing changes for the caller; `devices=` picks or limits them.

The paper's re-initialised horizon predictions, built on `rollout`, are in `_protocol`.
"""

import functools
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .._errors import InputError
from .._types import AnyArray, Bool, FloatLike, Int
from ..model import TractorSemitrailer, TruckParams
from ..sim import (
    AbstractController,
    RegimeExits,
    Scenario,
    SolveConfig,
    Trajectory,
    check_fixed_steps,
    regime_exits,
    simulate,
)
from ..sim._config import solve_config


STATUS = ("ok",
          "parameters out of range (non-finite, or violating TruckParams.validate's rules)",
          "solver: the maximum number of steps was reached",
          "solver failed (step size too small or another diffrax error)",
          "non-finite state")
"""What each `status` code means."""

AXIS = "samples"  # the mesh axis the sample dimension is sharded over


class Ensemble(eqx.Module):
    """The result of `rollout`: `trajectory` (a `Trajectory`, or what `summary` returned, with a
    leading sample axis; NaN for failed samples), `status` `(N,)` (codes of `STATUS`) and
    `exits` (a `RegimeExits` with a sample axis: where each sample left the model's regime,
    a wheel lift-off above all; `regime` `(N,)` packs them into bits of `REGIME_EXITS`)."""

    trajectory: Any
    status: Int[np.ndarray, " samples"] | Int[AnyArray, " samples"]
    exits: RegimeExits | None = None

    @property
    def success(self) -> Bool[np.ndarray, " samples"] | Bool[AnyArray, " samples"]:
        """The samples whose solve succeeded (`status` 0), in the model's regime or not."""
        return self.status == 0

    @property
    def regime(self) -> Int[np.ndarray, " samples"]:
        """`(N,)` bits of `REGIME_EXITS` per sample (0: stayed in the regime; failed samples
        0)."""
        if self.exits is None:
            return np.zeros(np.shape(self.status), np.int32)
        return np.where(self.success, np.asarray(self.exits.code), 0)

    @property
    def in_regime(self) -> Bool[np.ndarray, " samples"]:
        """The samples that succeeded and never left the model's regime."""
        return np.asarray(self.success) & (self.regime == 0)

    @property
    def lifted(self) -> Bool[np.ndarray, " samples"]:
        """The samples in which a wheel lifted off."""
        return (self.regime & 1) > 0

    def failures(self) -> dict[int, str]:
        """{sample index: why it failed} for every failed sample."""
        s = np.asarray(self.status)
        return {int(i): STATUS[int(s[i])] for i in np.flatnonzero(s)}


def status_code(traj: Trajectory, valid=True) -> Int[AnyArray, ""]:
    """The `STATUS` code of one solve (`valid`: whether its parameters were in range)."""
    valid = jnp.asarray(valid, bool)  # (~True is -2 for a Python bool)
    finite = jnp.all(jnp.isfinite(traj.x))
    return jnp.select(
        [~valid, traj.result == dfx.RESULTS.max_steps_reached,
         traj.result != dfx.RESULTS.successful, ~finite],
        [1, 2, 3, 4], 0)


class _Packing(NamedTuple):
    """How `_pack` laid a batch pytree out: its treedef, the dtypes of the packed arrays, and
    per leaf (dtype, first column, shape without the sample axis). Static (hashable)."""

    treedef: object
    dtypes: tuple
    leaves: tuple


def _packing(leaves, treedef) -> _Packing:
    """The `_Packing` of a batch pytree's leaves (their shapes and dtypes only)."""
    width, where = {}, []
    for a in leaves:
        d = np.dtype(a.dtype).str
        where.append((d, width.get(d, 0), tuple(a.shape[1:])))
        width[d] = width.get(d, 0) + int(np.prod(a.shape[1:], dtype=int))
    return _Packing(treedef, tuple(sorted(width)), tuple(where))


def _pack(leaves, packing: _Packing, xp=np) -> tuple:
    """A batch pytree's leaves (leading sample axis N) -> one `(N, K)` array per dtype (`xp`:
    NumPy on the host, `jax.numpy` on the devices). A chunk then crosses to the devices as a
    few arrays instead of one per parameter (43 for `TruckParams`): each transfer and each
    argument of a jitted call costs tens of microseconds on the host, about 2 ms per chunk in
    all, 10 % of the paper's window (`benchmarks/README.md`)."""
    n = leaves[0].shape[0]
    groups = {d: [] for d in packing.dtypes}
    for a, (d, _, _) in zip(leaves, packing.leaves):
        groups[d].append(xp.reshape(a, (n, -1)))
    return tuple(xp.concatenate(groups[d], 1) for d in packing.dtypes)


def _unpack(arrays, packing: _Packing):
    """The pytree of `_pack`, from its arrays (traced; any leading axes, e.g. none per sample
    under `vmap`)."""
    by = dict(zip(packing.dtypes, arrays))
    leaves = []
    for d, start, shape in packing.leaves:
        a = by[d]
        size = int(np.prod(shape, dtype=int))
        leaves.append(a[..., start:start + size].reshape(a.shape[:-1] + shape))
    return jax.tree.unflatten(packing.treedef, leaves)


class _Static(NamedTuple):
    """A pytree's structure and non-array leaves, hashable: a static argument of `jax.jit`
    (as inside `eqx.filter_jit`, which also waits for every result: no chunk could overlap)."""

    treedef: object
    leaves: tuple


def _split(tree) -> tuple[list, _Static]:
    """(array leaves, the rest as a `_Static`) of a pytree; `_join` undoes it."""
    leaves, treedef = jax.tree.flatten(tree)
    arrays = [a if eqx.is_array(a) else None for a in leaves]
    return arrays, _Static(treedef, tuple(None if eqx.is_array(a) else a for a in leaves))


def _join(arrays, static: _Static):
    leaves = [s if a is None else a for a, s in zip(arrays, static.leaves)]
    return jax.tree.unflatten(static.treedef, leaves)


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _batch(mesh, static, packing, shared_ts, dyn, packed, valid, x0, ts):
    """The vmapped, optionally sharded `simulate` of one chunk (parameters packed by `_pack`;
    `ts` one `(T,)` row for all when `shared_ts`). Failed samples are masked on the host."""

    def local(dyn, packed, valid, x0, ts):
        model, scenario, controller, solve, outputs, summary = _join(dyn, static)

        def one(packed, ok, x0, ts):
            p = _unpack(packed, packing)
            traj = simulate(model, scenario, p, solve=solve, x0=x0, ts=ts,
                            controller=controller, throw=False, validate=False,
                            outputs=outputs)
            out = traj if summary is None else summary(traj, p)
            return out, status_code(traj, ok), regime_exits(traj, p, model)

        return jax.vmap(one, in_axes=(0, 0, 0, None if shared_ts else 0))(packed, valid, x0, ts)

    if mesh is None:
        return local(dyn, packed, valid, x0, ts)
    spec = PartitionSpec(AXIS)
    # check_vma=False: the solver's while loops hold per-device values that shard_map's
    # replication check cannot follow; every output is per-sample (sharded) anyway
    ts_spec = PartitionSpec() if shared_ts else spec
    return jax.shard_map(local, mesh=mesh, in_specs=(PartitionSpec(), spec, spec, spec, ts_spec),
                         out_specs=spec, check_vma=False)(dyn, packed, valid, x0, ts)


class _Collect:
    """Host arrays of the whole batch, filled chunk by chunk from the devices' shards (one
    copy each, no concatenation after), with failed samples set to NaN."""

    def __init__(self, n):
        self.n, self.leaves, self.treedef = n, None, None

    def add(self, start, out):
        leaves, treedef = jax.tree.flatten(out)
        if start == 0 and leaves[0].shape[0] == self.n:  # the whole batch in one chunk
            self.treedef, self.leaves = treedef, [np.asarray(a) for a in to_host(leaves)]
            return
        if self.leaves is None:
            self.treedef = treedef
            self.leaves = [np.empty((self.n,) + a.shape[1:], a.dtype) for a in leaves]
        stop = min(start + leaves[0].shape[0], self.n)
        if jax.process_count() > 1:  # one gather of the chunk from every process
            leaves = [np.asarray(a) for a in to_host(leaves)]
        for dest, a in zip(self.leaves, leaves):
            if not isinstance(a, jax.Array):
                dest[start:stop] = np.asarray(a)[:stop - start]
                continue
            for shard in a.addressable_shards:
                lo, hi, _ = shard.index[0].indices(a.shape[0])  # (every leaf has N first)
                lo, hi = start + lo, min(start + hi, stop)
                if hi > lo:
                    dest[lo:hi] = np.asarray(shard.data)[:hi - lo]

    def result(self):
        assert self.leaves is not None  # (after add)
        out, status, exits = jax.tree.unflatten(self.treedef, self.leaves)
        failed = np.asarray(status) != 0
        def nan_if_failed(a):
            if not jnp.issubdtype(a.dtype, jnp.floating):  # (bfloat16 too)
                return a
            a = a if a.flags.writeable else a.copy()
            a[failed] = np.nan
            return a
        if failed.any():
            out, exits = jax.tree.map(nan_if_failed, (out, exits))
        return out, status, exits


@eqx.filter_jit
def _prepare(scenario, packing, leaves: bool, packed, x0):
    """One call for what precedes the solves: the parameters packed (when `leaves`: `packed`
    is then the leaves themselves, on the devices), each sample's validity, out-of-range
    samples replaced by the first valid one (so they never run as NaN parameters that would
    hold the batch to max_steps; they are masked after), and the initial states when `x0` is
    None."""
    if leaves:
        packed = _pack(list(packed), packing, jnp)
    valid = jax.vmap(lambda a: _unpack(a, packing).is_valid())(packed)
    first = jnp.argmax(valid)
    packed = tuple(jnp.where(valid[:, None], a, a[first]) for a in packed)
    if x0 is None:
        x0 = jax.vmap(lambda a: scenario.initial_state(_unpack(a, packing)))(packed)
    return valid, packed, x0


@eqx.filter_jit
def parameter_sets(params: TruckParams, names: Sequence[str], values: FloatLike) -> TruckParams:
    """`params` with `names` set to each row of `values` `(N, P)`: a batch for `rollout`."""
    return jax.vmap(params.with_values, in_axes=(None, 0))(tuple(names), values)


def device_mesh(devices=None) -> Mesh | None:
    """A one-axis mesh (axis `AXIS`) over `devices` (default all visible), or None for one."""
    devices = jax.devices() if devices is None else list(devices)
    return Mesh(np.array(devices), (AXIS,)) if len(devices) > 1 else None


def put_sharded(tree, mesh: Mesh | None):
    """Host arrays -> global arrays sharded over the sample axis (works on several hosts, each
    holding the same host arrays)."""
    if mesh is None:
        return tree
    sharding = NamedSharding(mesh, PartitionSpec(AXIS))
    if jax.process_count() == 1:  # one batched transfer
        return jax.device_put(jax.tree.map(np.asarray, tree), sharding)
    return jax.tree.map(lambda a: jax.make_array_from_callback(
        np.shape(a), sharding, lambda idx: np.asarray(a)[idx]), tree)


def to_host(tree):
    """Device arrays -> host arrays (gathered from every process on several hosts)."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils
        return multihost_utils.process_allgather(tree, tiled=True)
    return jax.device_get(tree)


class _Progress:
    def __init__(self, total, enabled, stream=sys.stderr):
        self.total, self.enabled, self.stream, self.t0 = total, enabled, stream, time.perf_counter()

    def __call__(self, done):
        if not self.enabled:
            return
        rate = done / max(time.perf_counter() - self.t0, 1e-9)
        bar = "#" * int(30 * done / self.total)
        self.stream.write(f"\r[{bar:<30}] {done}/{self.total} samples, {rate:,.0f}/s")
        if done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def _save_times(scenario, ts, n, dtype, solve):
    """(save times, shared): one `(T,)` row when every sample's are the same (passed once,
    not per sample), else `(N, T)`."""
    times = np.asarray(scenario.save_times() if ts is None else ts, dtype)
    if solve.fixed_steps is not None and solve.dt0 is not None:  # (traced inside the batch)
        check_fixed_steps(times, solve.dt0, solve.fixed_steps)
    if times.ndim not in (1, 2) or (times.ndim == 2 and times.shape[0] not in (1, n)):
        raise InputError(f"rollout: ts [s] must be (T,) or (N, T) with N = {n} samples, got "
                         f"shape {times.shape}")
    if times.ndim == 1 or bool(np.all(times == times[:1])):
        return times.reshape(-1, times.shape[-1])[0], True
    return np.broadcast_to(times, (n,) + times.shape[-1:]), False


def rollout(model: TractorSemitrailer, scenario: Scenario, params: TruckParams, *,
            x0: FloatLike | None = None, ts: FloatLike | None = None,
            controller: AbstractController | None = None,
            summary: Callable[[Trajectory, TruckParams], object] | None = None,
            chunk_size: int = 512, progress: bool = False, devices: Sequence | None = None,
            outputs: bool = False, solve: SolveConfig | None = None,
            **legacy) -> Ensemble:
    """`simulate(model, scenario, p)` for every sample p of the batch `params`.

    **Arguments:**
    - `params`: a `TruckParams` whose every leaf has a leading sample axis of size N (e.g.
      `Uniform.relative(...).sample(key, N)`).
    - `x0`: initial states `(N, n)`, or `(n,)` for all; default each sample's
      `scenario.initial_state(p)`.
    - `ts`: save times `(N, T)` or `(T,)` [s]; default the scenario's.
    - `controller`: replaces the scenario's driver (e.g. an `InputReplay`).
    - `summary`: `summary(trajectory, p)` -> pytree, applied per sample on the device; only
      that is kept (peak values of a large ensemble instead of every trajectory). Pass a
      module-level function: a new lambda on every call compiles anew.
    - `chunk_size`: samples per compiled batch (rounded up to a multiple of the devices); 512
      ran fastest on the 2-core machine (2 560 samples/s against 1 280 with 4096: a larger
      batch falls out of cache).
    - `progress`: print a progress bar to stderr.
    - `devices`: the devices to shard over; default all visible (`jax.devices()`).
    - `outputs`: keep the model outputs (default False here: states only).
    - `solve`: the `SolveConfig` of every solve (e.g. `SolveConfig(solver=RK4(), dt0=0.05,
      fixed_steps=100)` for fixed steps in a scan).

    **Returns:** an `Ensemble` (host arrays).
    """
    solve = solve_config(solve, "rollout", legacy)
    leaves = jax.tree.leaves(params)
    n = int(leaves[0].shape[0]) if leaves and jnp.ndim(leaves[0]) else 0
    if n == 0 or any(jnp.ndim(a) == 0 or a.shape[0] != n for a in leaves):
        raise InputError("rollout: every leaf of params needs the same leading sample axis "
                         "of size >= 1 (use a distribution's sample(key, n), or jax.vmap a "
                         "parameter function)")
    if chunk_size < 1:
        raise InputError(f"rollout: chunk_size must be >= 1, got {chunk_size}")
    # out-of-range samples run as the first valid one (so never as NaN parameters that would
    # hold the batch to max_steps), and are masked after
    leaves, treedef = jax.tree.flatten(params)
    packing = _packing(leaves, treedef)
    # host leaves are packed here; device leaves on the devices, in the same call as the rest
    host = all(isinstance(a, np.ndarray) for a in leaves)
    valid, packed, x0 = jax.device_get(_prepare(
        scenario, packing, not host, _pack(leaves, packing) if host else tuple(leaves), x0))
    if not valid.any():  # nothing to run
        raise InputError("rollout: every sample's parameters are out of range (non-finite, or "
                         "violating TruckParams.validate's rules); TruckParams.validate() on one "
                         "of them names the parameter")
    x0 = np.asarray(x0)
    x0 = np.broadcast_to(x0, (n,) + x0.shape[-1:])
    times, shared_ts = _save_times(scenario, ts, n, x0.dtype, solve)
    mesh = device_mesh(devices)
    n_dev = 1 if mesh is None else mesh.size
    chunk = -(-min(chunk_size, n) // n_dev) * n_dev
    dyn, static = _split((model, scenario, controller, solve, outputs, summary))
    # what every chunk reads whole goes to every device once here, not again in each call
    dyn, ts_c = jax.device_put((dyn, times if shared_ts else None),
                               None if mesh is None else NamedSharding(mesh, PartitionSpec()))
    bar, collect, pending = _Progress(n, progress), _Collect(n), None
    for start in range(0, n, chunk):
        # pad the last chunk with the last sample: one compiled shape serves every chunk
        idx = None if (start == 0 and chunk == n) else np.minimum(
            np.arange(start, start + chunk), n - 1)
        rows = (packed, valid, x0, None if shared_ts else times)
        piece = rows if idx is None else jax.tree.map(lambda a: np.asarray(a)[idx], rows)
        piece = put_sharded(piece, mesh)
        out = _batch(mesh, static, packing, shared_ts, dyn, *piece[:3],
                     ts_c if shared_ts else piece[3])
        # the next chunk is dispatched before this one is copied to the host
        if pending is not None:
            collect.add(*pending)
            bar(min(pending[0] + chunk, n))
        pending = (start, out)
    assert pending is not None  # (n >= 1)
    collect.add(*pending)
    bar(n)
    traj, status, exits = collect.result()
    return Ensemble(trajectory=traj, status=status, exits=exits)
