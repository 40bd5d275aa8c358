"""Ensembles: `simulate` over a batch of parameter sets (and initial states), and the paper's
re-initialised horizon predictions (its section V-B, Figs 5 and 6).

- `rollout(model, scenario, params, ...)`: one `simulate` per sample, vmapped, `throw=False`,
  with a per-sample `status` (0 = ok; `STATUS` says what the others mean). A failed sample's
  arrays are NaN and never change the others: a sample whose parameters are out of range
  (`TruckParams.is_valid`) runs as a copy of the first valid sample (no extra cost) and is
  masked, and a solver failure (maximum steps, non-finite state) stays in its own lane of the
  batch. Large batches run in chunks of `chunk_size`
  (the last padded, so one compiled shape serves all), with an optional progress bar.
- Sharding: when more than one device is visible (several GPUs, or a CPU started with
  `XLA_FLAGS=--xla_force_host_platform_device_count=2`, or several hosts after
  `jax.distributed.initialize()`), every chunk's sample axis is split over all devices with
  `jax.shard_map`; each device runs its own adaptive solves, with no communication until the
  results are gathered. Nothing changes for the caller; `devices=` picks or limits them.
- `Protocol` and `predict`: run the scenario once in closed loop at the nominal parameters,
  store its inputs, and every `reinit` seconds restart N sampled models (and the nominal one)
  from the nominal run's state, replaying the stored inputs over `horizon` seconds. The result
  `Prediction` holds `[window, sample, time, state]` arrays, the nominal prediction, and the
  envelopes (min, max and quantiles over the successful samples).
"""

import sys
import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .controllers import AbstractController, InputReplay
from .distributions import AbstractDistribution
from .model import TractorSemitrailer
from .params import TruckParams
from .scenarios import Scenario
from .simulate import Trajectory, check_fixed_steps, simulate


STATUS = ("ok",
          "parameters out of range (non-finite, or violating TruckParams.validate's rules)",
          "solver: the maximum number of steps was reached",
          "solver failed (step size too small or another diffrax error)",
          "non-finite state")
"""What each `status` code means."""

AXIS = "samples"  # the mesh axis the sample dimension is sharded over


class Ensemble(eqx.Module):
    """The result of `rollout`: `trajectory` (a `Trajectory`, or what `summary` returned, with a
    leading sample axis; NaN for failed samples) and `status` `(N,)` (codes of `STATUS`)."""

    trajectory: object
    status: jax.Array

    @property
    def success(self) -> jax.Array:
        return self.status == 0

    def failures(self) -> dict[int, str]:
        """{sample index: why it failed} for every failed sample."""
        s = np.asarray(self.status)
        return {int(i): STATUS[int(s[i])] for i in np.flatnonzero(s)}


def status_code(traj: Trajectory, valid=True) -> jax.Array:
    """The `STATUS` code of one solve (`valid`: whether its parameters were in range)."""
    valid = jnp.asarray(valid, bool)  # (~True is -2 for a Python bool)
    finite = jnp.all(jnp.isfinite(traj.x))
    return jnp.select(
        [~valid, traj.result == dfx.RESULTS.max_steps_reached,
         traj.result != dfx.RESULTS.successful, ~finite],
        [1, 2, 3, 4], 0)


def _mask(tree, failed):
    def nan_if_failed(a):
        if isinstance(a, jax.Array) and jnp.issubdtype(a.dtype, jnp.floating):
            return jnp.where(failed, jnp.nan, a)
        return a
    return jax.tree.map(nan_if_failed, tree)


class _Packing(NamedTuple):
    """How `_pack` laid a batch pytree out: its treedef, the dtypes of the packed arrays, and
    per leaf (dtype, first column, shape without the sample axis). Static (hashable)."""

    treedef: object
    dtypes: tuple
    leaves: tuple


def _pack(tree) -> tuple[tuple[np.ndarray, ...], _Packing]:
    """Host pytree whose leaves share a leading sample axis N -> one `(N, K)` array per dtype
    and its `_Packing`. A chunk then crosses to the devices as a few arrays instead of one per
    parameter (43 for `TruckParams`): each transfer and each argument of a jitted call costs
    tens of microseconds on the host, about 2 ms per chunk in all, 10 % of the paper's window
    (`benchmarks/README.md`)."""
    leaves, treedef = jax.tree.flatten(tree)
    n = np.shape(leaves[0])[0]
    groups, where = {}, []
    for a in leaves:
        a = np.asarray(a)
        cols = groups.setdefault(a.dtype.str, [])
        where.append((a.dtype.str, sum(c.shape[1] for c in cols), a.shape[1:]))
        cols.append(a.reshape(n, -1))
    dtypes = tuple(sorted(groups))
    arrays = tuple(np.concatenate(groups[d], 1) for d in dtypes)
    return arrays, _Packing(treedef, dtypes, tuple(where))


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


@eqx.filter_jit
def _batch(mesh, model, scenario, controller, packing, packed, valid, x0, ts, solve, summary):
    """The jitted, optionally sharded, vmapped `simulate` of one chunk (parameters packed by
    `_pack`)."""
    dyn, static = eqx.partition((model, scenario, controller), eqx.is_array)

    def local(dyn, packed, valid, x0, ts):
        model, scenario, controller = eqx.combine(dyn, static)

        def one(packed, ok, x0, ts):
            p = _unpack(packed, packing)
            traj = simulate(model, scenario, p, x0=x0, ts=ts, controller=controller,
                            throw=False, validate=False, **solve)
            status = status_code(traj, ok)
            out = traj if summary is None else summary(traj, p)
            return _mask(out, status != 0), status

        return jax.vmap(one)(packed, valid, x0, ts)

    if mesh is None:
        return local(dyn, packed, valid, x0, ts)
    spec = PartitionSpec(AXIS)
    # check_vma=False: the solver's while loops hold per-device values that shard_map's
    # replication check cannot follow; every output is per-sample (sharded) anyway
    return jax.shard_map(local, mesh=mesh, in_specs=(PartitionSpec(), spec, spec, spec, spec),
                         out_specs=spec, check_vma=False)(dyn, packed, valid, x0, ts)


@eqx.filter_jit
def _prepare(scenario, packing, packed, x0):
    """One call for what precedes the solves: each sample's validity, out-of-range samples
    replaced by the first valid one (so they never run as NaN parameters that would hold the
    batch to max_steps; they are masked after), and the initial states when `x0` is None."""
    valid = jax.vmap(lambda a: _unpack(a, packing).is_valid())(packed)
    first = jnp.argmax(valid)
    packed = tuple(jnp.where(valid[:, None], a, a[first]) for a in packed)
    if x0 is None:
        x0 = jax.vmap(lambda a: scenario.initial_state(_unpack(a, packing)))(packed)
    return valid, packed, x0


@eqx.filter_jit
def parameter_sets(params: TruckParams, names: Sequence[str], values: jax.Array) -> TruckParams:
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

    def put(a):
        a = np.asarray(a)
        return jax.make_array_from_callback(a.shape, sharding, lambda idx: a[idx])
    return jax.tree.map(put, tree)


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


def rollout(model: TractorSemitrailer, scenario: Scenario, params: TruckParams, *,
            x0: jax.Array | None = None, ts: jax.Array | None = None,
            controller: AbstractController | None = None,
            summary: Callable[[Trajectory, TruckParams], object] | None = None,
            chunk_size: int = 512, progress: bool = False, devices: Sequence | None = None,
            outputs: bool = False, **solve) -> Ensemble:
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
    - `outputs`, and any other keyword of `simulate` (`solver`, `rtol`, `atol`,
      `stepsize_controller`, `dt0`, `max_steps`, `adjoint`): passed on. `outputs` defaults to
      False here (states only).

    **Returns:** an `Ensemble` (host arrays).
    """
    leaves = jax.tree.leaves(params)
    n = int(leaves[0].shape[0]) if leaves and jnp.ndim(leaves[0]) else 0
    if n == 0 or any(jnp.ndim(a) == 0 or a.shape[0] != n for a in leaves):
        raise ValueError("rollout: every leaf of params needs the same leading sample axis "
                         "of size >= 1 (use a distribution's sample(key, n), or jax.vmap a "
                         "parameter function)")
    if chunk_size < 1:
        raise ValueError(f"rollout: chunk_size must be >= 1, got {chunk_size}")
    # out-of-range samples run as the first valid one (so never as NaN parameters that would
    # hold the batch to max_steps), and are masked after
    packed, packing = _pack(jax.device_get(params))
    valid, packed, x0 = jax.device_get(_prepare(scenario, packing, packed, x0))
    if not valid.any():  # nothing to run
        raise ValueError("rollout: every sample's parameters are out of range (non-finite, or "
                         "violating TruckParams.validate's rules); TruckParams.validate() on one "
                         "of them names the parameter")
    x0 = np.broadcast_to(np.asarray(x0), (n,) + np.shape(x0)[-1:])
    ts = scenario.save_times() if ts is None else ts
    ts = np.broadcast_to(np.asarray(ts, x0.dtype), (n,) + np.shape(ts)[-1:])
    if solve.get("fixed_steps") is not None and solve.get("dt0") is not None:
        # (inside the batch ts are traced: checked here; simulate names a missing dt0)
        check_fixed_steps(ts, solve.get("dt0"), int(solve["fixed_steps"]))
    solve = dict(solve, outputs=outputs)

    mesh = device_mesh(devices)
    n_dev = 1 if mesh is None else mesh.size
    chunk = -(-min(chunk_size, n) // n_dev) * n_dev
    batch = (packed, valid, x0, ts)
    bar = _Progress(n, progress)
    parts = []
    for start in range(0, n, chunk):
        if start == 0 and chunk == n:  # one chunk, no padding: no copy
            piece = batch
        else:
            idx = np.minimum(np.arange(start, start + chunk), n - 1)  # pad with the last
            piece = jax.tree.map(lambda a: np.asarray(a)[idx], batch)
        out = to_host(_batch(mesh, model, scenario, controller, packing,
                             *put_sharded(piece, mesh), solve, summary))
        parts.append(jax.tree.map(lambda a: a[:min(chunk, n - start)], out))
        bar(min(start + chunk, n))
    traj, status = (parts[0] if len(parts) == 1 else
                    jax.tree.map(lambda *a: np.concatenate(a), *parts))
    return Ensemble(trajectory=traj, status=status)


# ------------------------------------------------------------------ the paper's protocol
class Protocol(eqx.Module):
    """The re-initialised horizon setup of the paper: the nominal closed-loop run, its stored
    inputs, and the prediction windows.

    - `run`: the nominal closed-loop `Trajectory` (parameters `params`);
    - `replay`: its inputs as an `InputReplay` (cubic Hermite with the exact input rates);
    - `t0` `(W,)` [s]: window starts, every `reinit` seconds while a whole `horizon` fits in the
      run (a shorter last window would change the array shapes);
    - `x0` `(W, n)`: the nominal run's state at each start;
    - `ts` `(W, T)` [s]: each window's save times, t0 + (0, dt, ..., horizon).
    """

    model: TractorSemitrailer
    scenario: Scenario
    params: TruckParams
    run: Trajectory
    replay: InputReplay
    t0: jax.Array
    x0: jax.Array
    ts: jax.Array
    reinit: float = eqx.field(static=True)
    horizon: float = eqx.field(static=True)

    @property
    def t(self) -> jax.Array:
        """`(T,)` [s] time since the window start."""
        return self.ts[0] - self.t0[0]

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.run.state_names

    def windows(self, windows=None) -> np.ndarray:
        """`windows` (indices, negative from the end; default all) as checked indices."""
        W = self.t0.shape[0]
        w = np.arange(W) if windows is None else np.atleast_1d(np.asarray(windows, int))
        if w.size == 0 or w.min() < -W or w.max() >= W:
            raise ValueError(f"windows must be indices into the {W} windows, got {windows}")
        return w % W

    def subset(self, windows) -> "Protocol":
        """The same protocol with only the windows `windows` (indices or a slice)."""
        idx = np.arange(self.t0.shape[0])[windows]
        return eqx.tree_at(lambda q: (q.t0, q.x0, q.ts), self,
                           (self.t0[idx], self.x0[idx], self.ts[idx]))

    def check(self, dist: AbstractDistribution):
        """The unsampled parameters come from `self.params`: `dist` must be built on the same
        set, or its models would describe another truck."""
        same = jax.tree.structure(self.params) == jax.tree.structure(dist.params) and all(
            np.array_equal(np.asarray(a), np.asarray(b)) for a, b in
            zip(jax.tree.leaves(self.params), jax.tree.leaves(dist.params)))
        if not same:
            raise ValueError("the distribution is built on other parameters than the "
                             "protocol's nominal run: build both from the same TruckParams")

    def run_models(self, names: Sequence[str], values, windows: np.ndarray, *, summary,
                   **kwargs):
        """The models `values` `(N, P)` (of the parameters `names`) in the windows `windows`,
        one `rollout` of W N members; returns `(summary tree (W, N, ...), status (W, N))`.
        `kwargs` go to `rollout` (chunking, devices, solver)."""
        W, N = len(windows), values.shape[0]
        theta = jnp.broadcast_to(values, (W, N, values.shape[1])).reshape(W * N, -1)
        ens = rollout(self.model, self.scenario, parameter_sets(self.params, names, theta),
                      x0=np.repeat(np.asarray(self.x0)[windows], N, axis=0),
                      ts=np.repeat(np.asarray(self.ts)[windows], N, axis=0),
                      controller=self.replay, summary=summary, **kwargs)
        out = jax.tree.map(lambda a: np.asarray(a).reshape(W, N, *a.shape[1:]), ens.trajectory)
        return out, np.asarray(ens.status).reshape(W, N)

    def simulate_window(self, params: TruckParams, window, **solve) -> Trajectory:
        """One prediction: `params` from the nominal state at window `window` (an index, may
        be traced), replaying the stored inputs (traceable: jit, vmap, jacfwd work)."""
        return simulate(self.model, self.scenario, params, x0=self.x0[window],
                        ts=self.ts[window], controller=self.replay, validate=False,
                        **{"outputs": False, **solve})


def make_protocol(scenario: Scenario, params: TruckParams, *,
                  model: TractorSemitrailer | None = None, reinit: float = 1.0,
                  horizon: float = 5.0, dt: float = 0.05, **solve) -> Protocol:
    """Run `scenario` in closed loop at `params` and set up the windows (see `Protocol`).

    **Arguments:** `reinit` [s] the time between restarts and `horizon` [s] the prediction
    length (both multiples of the scenario's `dt_save`), `dt` [s] the save step of the
    predictions; other keywords go to `simulate` for the nominal run.
    """
    model = TractorSemitrailer() if model is None else model
    for name, v in (("reinit", reinit), ("horizon", horizon), ("dt", dt)):
        if not v > 0:
            raise ValueError(f"{name} [s] must be > 0, got {v}")
    if horizon > scenario.duration:
        raise ValueError(f"horizon = {horizon} s is longer than the scenario "
                         f"({scenario.duration} s)")
    steps = [round(v / scenario.dt_save) for v in (reinit, horizon)]
    for name, v, k in (("reinit", reinit, steps[0]), ("horizon", horizon, steps[1])):
        if abs(k * scenario.dt_save - v) > 1e-9:
            raise ValueError(f"{name} = {v} s must be a multiple of the scenario's save step "
                             f"{scenario.dt_save} s")
    n_t = round(horizon / dt)
    if abs(n_t * dt - horizon) > 1e-9:
        raise ValueError(f"horizon = {horizon} s must be a multiple of dt = {dt} s")
    run = simulate(model, scenario, params, **solve)
    last = round(scenario.duration / scenario.dt_save) - steps[1]
    idx = np.arange(0, last + 1, steps[0])
    t0 = run.t[idx]
    ts = t0[:, None] + jnp.linspace(0.0, horizon, n_t + 1, dtype=t0.dtype)[None]
    return Protocol(model=model, scenario=scenario, params=params, run=run,
                    replay=InputReplay(run.t, run.u, run.u_rate), t0=t0, x0=run.x[idx], ts=ts,
                    reinit=float(reinit), horizon=float(horizon))


class Prediction(eqx.Module):
    """The re-initialised horizon predictions of N sampled models (see `predict`).

    - `t0` `(W,)` window starts [s], `t` `(T,)` time within a window [s];
    - `x` `(W, N, T, n)` the sampled models' predictions (NaN where `status` != 0);
    - `nominal` `(W, T, n)` the nominal model's prediction with the same inputs;
    - `status` `(W, N)` per window and sample (codes of `STATUS`), `nominal_status` `(W,)`;
    - `values` `(N, P)` the sampled values of `names` (SI);
    - `lower`, `upper` `(W, T, n)` min and max, `q` `(Q, W, T, n)` the `quantiles` over the
      successful samples.
    """

    t0: np.ndarray
    t: np.ndarray
    x: np.ndarray
    nominal: np.ndarray
    status: np.ndarray
    nominal_status: np.ndarray
    values: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    q: np.ndarray
    names: tuple[str, ...] = eqx.field(static=True)
    state_names: tuple[str, ...] = eqx.field(static=True)
    quantiles: tuple[float, ...] = eqx.field(static=True)

    def state(self, name: str) -> np.ndarray:
        """`(W, N, T)` the predictions of the state `name`."""
        return self.x[..., self.state_names.index(name)]

    def spread(self, name: str) -> np.ndarray:
        """`(W, T)` upper - lower of the state `name`."""
        i = self.state_names.index(name)
        return self.upper[..., i] - self.lower[..., i]

    def arrays(self, prefix: str = "", states: Sequence[str] | None = None) -> dict:
        """Named NumPy arrays of the `jaxtruck predict` npz layout, every key with `prefix`
        (e.g. `eps0.05_`): `values` `(N, P)`, `status` `(W, N)`, and per state of `states`
        (default all) `<state>` `(W, N, T)`, `min_<state>`, `max_<state>` `(W, T)` and
        `q_<state>` `(Q, W, T)`."""
        out = {f"{prefix}values": self.values, f"{prefix}status": self.status}
        for name in self.state_names if states is None else states:
            i = self.state_names.index(name)
            out[f"{prefix}{name}"] = self.x[..., i]
            out[f"{prefix}min_{name}"] = self.lower[..., i]
            out[f"{prefix}max_{name}"] = self.upper[..., i]
            out[f"{prefix}q_{name}"] = self.q[..., i]
        return out


def _states(traj: Trajectory, params) -> jax.Array:
    return traj.x


def envelopes(x: np.ndarray, quantiles: Sequence[float], ok: np.ndarray | None = None):
    """(min, max, quantiles) over axis 1 (samples) of `x` `(W, N, ...)`, using per window only
    the samples where `ok` `(W, N)` (default: all)."""
    x = np.asarray(x)
    ok = np.ones(x.shape[:2], bool) if ok is None else np.asarray(ok)
    q = np.asarray(quantiles)
    shape = x.shape[:1] + x.shape[2:]
    lower, upper = np.full(shape, np.nan), np.full(shape, np.nan)
    qs = np.full(q.shape + shape, np.nan)
    for w in range(x.shape[0]):
        xw = x[w, ok[w]]
        if len(xw):
            lower[w], upper[w] = xw.min(axis=0), xw.max(axis=0)
            qs[:, w] = np.quantile(xw, q, axis=0)
    return lower, upper, qs


def predict(protocol: Protocol, distribution: AbstractDistribution, *, n: int = 100,
            key: jax.Array | None = None, seed: int = 0, values: jax.Array | None = None,
            quantiles: Sequence[float] = (0.05, 0.5, 0.95), chunk_size: int = 512,
            progress: bool = False, devices: Sequence | None = None, **solve) -> Prediction:
    """The paper's study: N models drawn from `distribution` (and the nominal one) predicted
    over every window of `protocol`, as one batch of W (N + 1) rollouts.

    **Arguments:** `n` samples, drawn with `key` (default `jax.random.key(seed)`), or the
    given `values` `(N, P)` of `distribution.names` (samples from elsewhere, e.g. a posterior);
    the same models serve every window. `quantiles` for the envelopes; `chunk_size`,
    `progress`, `devices` and the solver keywords as in `rollout`.
    """
    protocol.check(distribution)
    if values is None:
        if n < 1:
            raise ValueError(f"predict: n (samples) must be >= 1, got {n}")
        key = jax.random.key(seed) if key is None else key
        values = distribution.sample_values(key, n)
    values = jnp.asarray(values, protocol.x0.dtype)
    if values.ndim != 2 or values.shape[1] != len(distribution.names):
        raise ValueError(f"predict: values must have shape (N, {len(distribution.names)}) for "
                         f"{distribution.names}, got {values.shape}")
    nominal = protocol.params.values(distribution.names)
    theta = jnp.concatenate([nominal[None], values])  # member 0: the nominal model
    x, status = protocol.run_models(distribution.names, theta, protocol.windows(),
                                    summary=_states, chunk_size=chunk_size, progress=progress,
                                    devices=devices, **solve)
    lower, upper, q = envelopes(x[:, 1:], quantiles, status[:, 1:] == 0)
    return Prediction(t0=np.asarray(protocol.t0), t=np.asarray(protocol.t), x=x[:, 1:],
                      nominal=x[:, 0], status=status[:, 1:], nominal_status=status[:, 0],
                      values=np.asarray(values),
                      lower=lower, upper=upper, q=q, names=distribution.names,
                      state_names=protocol.state_names, quantiles=tuple(quantiles))
