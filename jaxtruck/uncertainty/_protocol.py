"""The paper's re-initialised horizon predictions (its section V-B, Figs 5 and 6).

`Protocol` and `predict`: run the scenario once in closed loop at the nominal parameters,
store its inputs, and every `reinit` seconds restart N sampled models (and the nominal one)
from the nominal run's state, replaying the stored inputs over `horizon` seconds. The result
`Prediction` holds `[window, sample, time, state]` arrays, the nominal prediction, and the
envelopes (min, max and quantiles over the successful samples).
"""

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from .._types import AnyArray, Float, FloatLike, Int, Key
from ..model import ROLL_LIMIT_DEG, TractorSemitrailer, TruckParams
from ..sim import InputReplay, Scenario, SolveConfig, Trajectory, simulate
from ..sim._config import solve_config
from ._distributions import AbstractDistribution
from ._rollout import STATUS, parameter_sets, rollout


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
    t0: Float[AnyArray, " windows"]
    x0: Float[AnyArray, "windows states"]
    ts: Float[AnyArray, "windows time"]
    reinit: float = eqx.field(static=True)
    horizon: float = eqx.field(static=True)

    @property
    def t(self) -> Float[AnyArray, " time"]:
        """`(T,)` [s] time since the window start."""
        return self.ts[0] - self.t0[0]

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.run.state_names

    def windows(self, windows=None) -> Int[np.ndarray, " windows"]:
        """`windows` (indices, negative from the end; default all) as checked indices."""
        W = self.t0.shape[0]
        w = np.arange(W) if windows is None else np.atleast_1d(np.asarray(windows, int))
        if w.size == 0 or w.min() < -W or w.max() >= W:
            raise InputError(f"windows must be indices into the {W} windows, got {windows}")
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
            raise InputError("the distribution is built on other parameters than the "
                             "protocol's nominal run: build both from the same TruckParams")

    def run_models(self, names: Sequence[str], values, windows: np.ndarray, *, summary,
                   chunk_size: int = 512, progress: bool = False,
                   devices: Sequence | None = None, solve: SolveConfig | None = None,
                   regime: list | None = None):
        """The models `values` `(N, P)` (of the parameters `names`) in the windows `windows`,
        one `rollout` of W N members; returns `(summary tree (W, N, ...), status (W, N))`.
        `chunk_size`, `progress`, `devices`, `solve` as in `rollout`; the members' regime
        exits (`Ensemble.regime`, `(W, N)`) are appended to the list `regime` if given."""
        W, N = len(windows), values.shape[0]
        theta = jnp.broadcast_to(values, (W, N, values.shape[1])).reshape(W * N, -1)
        ens = rollout(self.model, self.scenario, parameter_sets(self.params, names, theta),
                      x0=np.repeat(np.asarray(self.x0)[windows], N, axis=0),
                      ts=np.repeat(np.asarray(self.ts)[windows], N, axis=0),
                      controller=self.replay, summary=summary, chunk_size=chunk_size,
                      progress=progress, devices=devices, solve=solve)
        out = jax.tree.map(lambda a: np.asarray(a).reshape(W, N, *a.shape[1:]), ens.trajectory)
        if regime is not None:
            regime.append(ens.regime.reshape(W, N))
        return out, np.asarray(ens.status).reshape(W, N)

    def simulate_window(self, params: TruckParams, window, *,
                        solve: SolveConfig | None = None, throw: bool = True,
                        outputs: bool = False) -> Trajectory:
        """One prediction: `params` from the nominal state at window `window` (an index, may
        be traced), replaying the stored inputs (traceable: jit, vmap, jacfwd work)."""
        return simulate(self.model, self.scenario, params, solve=solve, x0=self.x0[window],
                        ts=self.ts[window], controller=self.replay, validate=False,
                        throw=throw, outputs=outputs)


def make_protocol(scenario: Scenario, params: TruckParams, *,
                  model: TractorSemitrailer | None = None, reinit: float = 1.0,
                  horizon: float = 5.0, dt: float = 0.05, solve: SolveConfig | None = None,
                  **legacy) -> Protocol:
    """Run `scenario` in closed loop at `params` and set up the windows (see `Protocol`).

    **Arguments:** `reinit` [s] the time between restarts and `horizon` [s] the prediction
    length (both multiples of the scenario's `dt_save`), `dt` [s] the save step of the
    predictions; `solve` the `SolveConfig` of the nominal run.
    """
    solve = solve_config(solve, "make_protocol", legacy)
    model = TractorSemitrailer() if model is None else model
    steps, n_t = check_windows(scenario, reinit, horizon, dt)
    run = simulate(model, scenario, params, solve=solve)
    last = round(scenario.duration / scenario.dt_save) - steps[1]
    idx = np.arange(0, last + 1, steps[0])
    t0 = run.t[idx]
    ts = t0[:, None] + jnp.linspace(0.0, horizon, n_t + 1, dtype=t0.dtype)[None]
    return Protocol(model=model, scenario=scenario, params=params, run=run,
                    replay=InputReplay(run.t, run.u, run.u_rate), t0=t0, x0=run.x[idx], ts=ts,
                    reinit=float(reinit), horizon=float(horizon))


def check_windows(scenario: Scenario, reinit: float, horizon: float, dt: float
                  ) -> tuple[list[int], int]:
    """The checks of `make_protocol`'s `reinit`, `horizon` and `dt` [s] against the scenario
    (before anything runs): ([reinit, horizon] in save steps, prediction steps per window)."""
    for name, v in (("reinit", reinit), ("horizon", horizon), ("dt", dt)):
        if not v > 0:
            raise InputError(f"{name} [s] must be > 0, got {v}")
    if horizon > scenario.duration:
        raise InputError(f"horizon = {horizon} s is longer than the scenario "
                         f"({scenario.duration} s)")
    steps = [round(v / scenario.dt_save) for v in (reinit, horizon)]
    for name, v, k in (("reinit", reinit, steps[0]), ("horizon", horizon, steps[1])):
        if abs(k * scenario.dt_save - v) > 1e-9:
            raise InputError(f"{name} = {v} s must be a multiple of the scenario's save step "
                             f"{scenario.dt_save} s")
    n_t = round(horizon / dt)
    if abs(n_t * dt - horizon) > 1e-9:
        raise InputError(f"horizon = {horizon} s must be a multiple of dt = {dt} s")
    return steps, n_t


class Prediction(eqx.Module):
    """The re-initialised horizon predictions of N sampled models (see `predict`).

    - `t0` `(W,)` window starts [s], `t` `(T,)` time within a window [s];
    - `x` `(W, N, T, n)` the sampled models' predictions (NaN where `status` != 0);
    - `nominal` `(W, T, n)` the nominal model's prediction with the same inputs;
    - `status` `(W, N)` per window and sample (codes of `STATUS`), `nominal_status` `(W,)`;
    - `regime` `(W, N)` where each sample left the model's regime in each window (bits of
      `REGIME_EXITS`: 1 a wheel lifted off, 2 low speed, 4 reversing; 0 none);
    - `values` `(N, P)` the sampled values of `names` (SI);
    - `lower`, `upper` `(W, T, n)` min and max, `q` `(Q, W, T, n)` the `quantiles` over the
      successful samples.
    """

    t0: Float[np.ndarray, " windows"]
    t: Float[np.ndarray, " time"]
    x: Float[np.ndarray, "windows samples time states"]
    nominal: Float[np.ndarray, "windows time states"]
    status: Int[np.ndarray, "windows samples"]
    nominal_status: Int[np.ndarray, " windows"]
    values: Float[np.ndarray, "samples params"]
    lower: Float[np.ndarray, "windows time states"]
    upper: Float[np.ndarray, "windows time states"]
    q: Float[np.ndarray, "quantiles windows time states"]
    names: tuple[str, ...] = eqx.field(static=True)
    state_names: tuple[str, ...] = eqx.field(static=True)
    quantiles: tuple[float, ...] = eqx.field(static=True)
    regime: Int[np.ndarray, "windows samples"] | None = None

    def state(self, name: str) -> Float[np.ndarray, "windows samples time"]:
        """`(W, N, T)` the predictions of the state `name`."""
        return self.x[..., self.state_names.index(name)]

    def spread(self, name: str) -> Float[np.ndarray, "windows time"]:
        """`(W, T)` upper - lower of the state `name`."""
        i = self.state_names.index(name)
        return self.upper[..., i] - self.lower[..., i]

    def summary(self) -> dict:
        """JSON-ready: the largest predicted trailer roll [deg], the samples whose roll
        exceeds the paper's 4 deg somewhere, the failed samples by reason, the sample windows
        with a wheel lift-off (`lifted`, of W N), and the nominal model's peak trailer roll
        [deg]."""
        roll = np.degrees(np.nanmax(np.abs(self.state("roll_s")), axis=2))  # (W, N)
        i = self.state_names.index("roll_s")
        return {"peak_trailer_roll_deg_max": float(np.nanmax(roll)),
                "samples_over_4_deg": int(np.sum(np.nanmax(roll, axis=0) > ROLL_LIMIT_DEG)),
                "failed": {STATUS[c]: int((self.status == c).sum())
                           for c in np.unique(self.status) if c},
                "lifted": int(0 if self.regime is None else ((self.regime & 1) > 0).sum()),
                "nominal_peak_trailer_roll_deg": float(np.degrees(np.abs(
                    self.nominal[..., i]).max()))}

    def describe(self) -> str:
        """One line: the peak trailer roll against the nominal model's, the samples over the
        paper's 4 deg, the failed samples and the sample windows with a wheel lift-off."""
        s = self.summary()
        line = (f"peak trailer roll {s['peak_trailer_roll_deg_max']:.2f} deg (nominal "
                f"{s['nominal_peak_trailer_roll_deg']:.2f}), {s['samples_over_4_deg']}/"
                f"{self.x.shape[1]} samples over {ROLL_LIMIT_DEG:g} deg")
        if s["failed"]:
            line += f", failed: {s['failed']}"
        if s["lifted"]:
            line += (f"; a wheel lifted off in {s['lifted']} of {self.status.size} sample "
                     f"windows (outside the model's regime)")
        return line

    def arrays(self, prefix: str = "", states: Sequence[str] | None = None) -> dict:
        """Named NumPy arrays of the `jaxtruck predict` npz layout, every key with `prefix`
        (e.g. `eps0.05_`): `values` `(N, P)`, `status` `(W, N)`, and per state of `states`
        (default all) `<state>` `(W, N, T)`, `min_<state>`, `max_<state>` `(W, T)` and
        `q_<state>` `(Q, W, T)`."""
        out = {f"{prefix}values": self.values, f"{prefix}status": self.status}
        if self.regime is not None:
            out[f"{prefix}regime"] = self.regime
        for name in self.state_names if states is None else states:
            i = self.state_names.index(name)
            out[f"{prefix}{name}"] = self.x[..., i]
            out[f"{prefix}min_{name}"] = self.lower[..., i]
            out[f"{prefix}max_{name}"] = self.upper[..., i]
            out[f"{prefix}q_{name}"] = self.q[..., i]
        return out


def _states(traj: Trajectory, params) -> Float[AnyArray, "time states"]:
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
            key: Key | None = None, seed: int = 0, values: FloatLike | None = None,
            quantiles: Sequence[float] = (0.05, 0.5, 0.95), chunk_size: int = 512,
            progress: bool = False, devices: Sequence | None = None,
            solve: SolveConfig | None = None, **legacy) -> Prediction:
    """The paper's study: N models drawn from `distribution` (and the nominal one) predicted
    over every window of `protocol`, as one batch of W (N + 1) rollouts.

    **Arguments:** `n` samples, drawn with `key` (default `jax.random.key(seed)`), or the
    given `values` `(N, P)` of `distribution.names` (samples from elsewhere, e.g. a posterior);
    the same models serve every window. `quantiles` for the envelopes; `chunk_size`,
    `progress`, `devices` and `solve` as in `rollout`.
    """
    solve = solve_config(solve, "predict", legacy)
    protocol.check(distribution)
    if values is None:
        if n < 1:
            raise InputError(f"predict: n (samples) must be >= 1, got {n}")
        key = jax.random.key(seed) if key is None else key
        values = distribution.sample_values(key, n)
    values = jnp.asarray(values, protocol.x0.dtype)
    if values.ndim != 2 or values.shape[1] != len(distribution.names):
        raise InputError(f"predict: values must have shape (N, {len(distribution.names)}) for "
                         f"{distribution.names}, got {values.shape}")
    nominal = protocol.params.values(distribution.names)
    theta = jnp.concatenate([nominal[None], values])  # member 0: the nominal model
    regime: list = []
    x, status = protocol.run_models(distribution.names, theta, protocol.windows(),
                                    summary=_states, chunk_size=chunk_size, progress=progress,
                                    devices=devices, solve=solve, regime=regime)
    lower, upper, q = envelopes(x[:, 1:], quantiles, status[:, 1:] == 0)
    return Prediction(t0=np.asarray(protocol.t0), t=np.asarray(protocol.t), x=x[:, 1:],
                      nominal=x[:, 0], status=status[:, 1:], nominal_status=status[:, 0],
                      values=np.asarray(values),
                      lower=lower, upper=upper, q=q, names=distribution.names,
                      state_names=protocol.state_names, quantiles=tuple(quantiles),
                      regime=regime[0][:, 1:])
