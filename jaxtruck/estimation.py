"""The prediction-error method: fit parameters to recorded runs by gradient (the paper's
parameterisation, section II-B), with the uncertainty of the estimate.

- `Experiment`: one recording (`io.Recording`) as arrays: times, inputs, the measured signals
  and their mask (NaN samples are masked out of the loss).
- Predictions: each run is simulated from its start (output error): straight running at the
  run's initial speed, the recorded inputs replayed (steering and drive slip by cubic Hermite
  interpolation of the samples), or steering replayed with the PI slip controller tracking the
  recorded target speed.
- Loss: the residuals are the masked errors between predicted and measured signals, each signal
  divided by its scale (the standard deviation of its measurements over every run, so each
  signal counts alike whatever its unit); the loss is half their sum of squares.
- Free parameters by dotted name; positive ones (`TruckParams.rule_of`) through
  theta = log(p / p_start), the others through theta = (p - p_start) / |p_start| (or p if
  p_start is 0): the optimiser sees numbers of order one.
- Optimisers: Optimistix Levenberg-Marquardt on the residual vector (`method="lm"`, the
  default: least squares is its home; Jacobian by forward mode, one tangent per free
  parameter), Optax L-BFGS (`"lbfgs"`) and Adam (`"adam"`) on the loss (gradient by reverse
  mode). Each optimiser step is one jitted function; the Python loop only logs.
- `FitResult`: the estimate, standard errors and correlations from the Gauss-Newton
  approximation (J^T J of the residuals scaled by the residual variance), fit % per run and
  signal, the loss history, and `unidentifiable`: parameters the data cannot pin down.
- Hybrid models (`learn=`): the weights of a learned residual (`residual.py`) are unknowns
  beside theta, fitted by LM when they are few (`LM_MAX_LEARN`), by L-BFGS or Adam otherwise.
"""

import dataclasses
import functools
import time
from collections.abc import Callable, Sequence

import diffrax as dfx
import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx

from .controllers import InputReplay, Resumed, Sampled, SteerWithSpeedControl
from .distributions import MultivariateNormal
from .model import TractorSemitrailer, output_names
from .params import ParameterError, TruckParams
from .scenarios import Scenario
from .simulate import simulate
from .state import straight_running


class Experiment(eqx.Module):
    """One run as arrays: `t` `(T,)` [s], `u` `(T, 3)` the inputs (delta_f [rad], kappa_left,
    kappa_right [-]; with `speed_controlled` the columns are delta_f, v_target [m/s], unused),
    `y` `(T, m)` the measured signals `measured` (SI units, 0 where masked), `mask` `(T, m)`,
    `v0` [m/s] the initial speed."""

    t: jax.Array
    u: jax.Array
    y: jax.Array
    mask: jax.Array
    v0: jax.Array
    measured: tuple[str, ...] = eqx.field(static=True)
    speed_controlled: bool = eqx.field(static=True)
    name: str = eqx.field(static=True, default="run")

    @classmethod
    def from_recording(cls, rec) -> "Experiment":
        """An `io.Recording` as an experiment. The initial speed is `meta["v0"]` when given,
        else the first measured `vx`, else the first `v_target`."""
        cols = rec.columns
        if rec.speed_controlled:
            u = np.stack([cols["delta_f"], cols["v_target"], np.zeros_like(rec.t)], axis=1)
        else:
            u = np.stack([cols["delta_f"], cols["kappa_left"], cols["kappa_right"]], axis=1)
        y = np.stack([cols[n] for n in rec.measured], axis=1)
        if "v0" in rec.meta:
            v0 = float(rec.meta["v0"])
        elif "vx" in cols and np.isfinite(cols["vx"][0]):
            v0 = float(cols["vx"][0])
        elif rec.speed_controlled:
            v0 = float(cols["v_target"][0])
        else:
            raise ValueError(f"recording {rec.name!r}: the initial speed is unknown: measure vx "
                             f"at t[0], or give meta['v0'] [m/s]")
        dtype = jnp.result_type(float)
        return cls(t=jnp.asarray(rec.t, dtype), u=jnp.asarray(u, dtype),
                   y=jnp.asarray(np.nan_to_num(y), dtype), mask=jnp.asarray(np.isfinite(y)),
                   v0=jnp.asarray(v0, dtype), measured=rec.measured,
                   speed_controlled=rec.speed_controlled, name=rec.name)


def _signal_index(params: TruckParams, model: TractorSemitrailer):
    """{signal name: ("x", column) or (output field, column)} for every measurable signal."""
    idx = {n: ("x", i) for i, n in enumerate(model.state_names(params))}
    for field, names in output_names(params).items():
        idx.update({n: (field, j) for j, n in enumerate(names)})
    return idx


def _driver(exp: Experiment):
    """The run's recorded inputs as a controller (its state: the PI integral when speed
    controlled, else none)."""
    if exp.speed_controlled:
        return SteerWithSpeedControl(steer=Sampled(exp.t, exp.u[:, 0]),
                                     target=Sampled(exp.t, exp.u[:, 1]))
    return InputReplay(exp.t, exp.u)


def initial_state(params: TruckParams, exp: Experiment) -> jax.Array:
    """y(t0) `(n_x + n_z,)`: straight running at the run's initial speed, and the driver's
    initial state (the shooting node of a run's first segment)."""
    x0 = straight_running(params, exp.v0)
    return jnp.concatenate([x0, _driver(exp).init(x0, params)])


def _simulate_from(model, params, exp: Experiment, ts, y0, solve):
    """(`(len(ts), m)` the signals `exp.measured`, y at ts[-1]) of a simulation from y0 at
    ts[0] (traceable; ts may repeat its last value, as padding)."""
    n = len(model.state_names(params))
    ctrl = Resumed(_driver(exp), y0[n:])
    sc = Scenario(name="recording", duration=1.0, speed=exp.v0, controller=ctrl)
    idx = _signal_index(params, model)
    need_outputs = any(idx[name][0] != "x" for name in exp.measured)
    tr = simulate(model, sc, params, x0=y0[:n], ts=ts, validate=False, throw=False,
                  outputs=need_outputs, **solve)
    cols = []
    for name in exp.measured:
        field, j = idx[name]
        a = tr.x if field == "x" else getattr(tr.outputs, field)
        cols.append(a.reshape(a.shape[0], -1)[:, j])
    return jnp.stack(cols, axis=1), jnp.concatenate([tr.x[-1], tr.z[-1]])


def predict(model: TractorSemitrailer, params: TruckParams, exp: Experiment,
            **solve) -> jax.Array:
    """`(T, m)` the predicted signals `exp.measured` of one run, simulated from its start
    (output error; traceable). `solve`: `simulate` keywords."""
    return _simulate_from(model, params, exp, exp.t, initial_state(params, exp), solve)[0]


class Transform(eqx.Module):
    """Free parameters `names` <-> unconstrained theta around the start values `start` (see
    the module docstring); `log` marks the positive ones."""

    names: tuple[str, ...] = eqx.field(static=True)
    start: jax.Array
    log: tuple[bool, ...] = eqx.field(static=True)

    @classmethod
    def around(cls, params: TruckParams, names: Sequence[str]) -> "Transform":
        names = tuple(names)
        if not names:
            raise ParameterError("fit: no free parameters")
        if len(set(names)) != len(names):
            raise ParameterError(f"fit: a free parameter is named twice: {names}")
        for n in names:
            params.get(n)  # raises ParameterError naming an unknown name
        start = params.values(names)
        log = tuple(params.rule_of(n) == "positive" for n in names)
        return cls(names, start, log)

    def _scale(self):
        return jnp.where(self.start != 0, jnp.abs(self.start), 1.0)

    def to_values(self, theta):
        lg = np.asarray(self.log)
        return jnp.where(lg, self.start * jnp.exp(theta), self.start + theta * self._scale())

    def to_theta(self, values):
        lg = np.asarray(self.log)
        ratio = jnp.where(lg, values / jnp.where(lg, self.start, 1.0), 1.0)
        return jnp.where(lg, jnp.log(ratio), (values - self.start) / self._scale())

    def dvalues(self, theta):
        """d values / d theta (diagonal)."""
        lg = np.asarray(self.log)
        return jnp.where(lg, self.start * jnp.exp(theta), self._scale())


def signal_scales(experiments: Sequence[Experiment]) -> dict[str, float]:
    """{signal: its scale}: the standard deviation of its measured samples over every run
    (a floor of 1e-9 of the signal's RMS, and 1 for a signal that is identically 0)."""
    values: dict[str, list] = {}
    for e in experiments:
        y, m = np.asarray(e.y), np.asarray(e.mask)
        for j, n in enumerate(e.measured):
            values.setdefault(n, []).append(y[m[:, j], j])
    out = {}
    for n, parts in values.items():
        v = np.concatenate(parts)
        s = float(np.std(v)) if v.size else 0.0
        rms = float(np.sqrt(np.mean(v**2))) if v.size else 0.0
        out[n] = max(s, 1e-9 * rms) if max(s, rms) > 0 else 1.0
    return out


class Segments(eqx.Module):
    """One run cut into `n` segments of `L` sample intervals for the loss (one segment: output
    error). Segment i starts at sample i L; its last point is the next one's first and counts
    only there; the last segment is padded by repeating the final sample (masked out).

    - `ts` `(n, L + 1)` [s], `y`, `mask` `(n, L + 1, m)` the measured signals laid out alike;
    - `node_init` `(n, n_y)`: the start values of the shooting nodes (the states at each
      segment's start; row 0 unused: the first segment starts from `initial_state`);
    - `state_scale` `(n_y,)`: the nodes are `node_init + state_scale * zeta` and the
      continuity defects are divided by it.
    """

    exp: Experiment
    ts: jax.Array
    y: jax.Array
    mask: jax.Array
    node_init: jax.Array
    state_scale: jax.Array
    n: int = eqx.field(static=True)

    @classmethod
    def cut(cls, exp: Experiment, segment: float | None, node_init=None, state_scale=None):
        """`exp` in segments of about `segment` seconds (None: one segment). `node_init`
        `(T, n_y)` the states at every sample to start the nodes from, `state_scale` `(n_y,)`
        (both needed with more than one segment)."""
        t = np.asarray(exp.t)
        T = t.shape[0]
        if segment is None:
            L = T - 1
        else:
            if not segment > 0:
                raise ValueError(f"fit: segment must be > 0 s, got {segment!r}")
            L = max(1, int(round(segment / float(np.median(np.diff(t))))))
            L = min(L, T - 1)
        n = -(-(T - 1) // L)
        idx = np.minimum(np.arange(n)[:, None] * L + np.arange(L + 1)[None, :], T - 1)
        valid = np.zeros(idx.shape, bool)
        valid[:, :L] = True
        valid[-1, L] = True
        valid &= np.concatenate([np.ones((n, 1), bool), np.diff(idx, axis=1) > 0], axis=1)
        mask = np.asarray(exp.mask)[idx] & valid[:, :, None]
        dtype = exp.y.dtype
        if n > 1:
            node_init = jnp.asarray(np.asarray(node_init)[idx[:, 0]], dtype)
            state_scale = jnp.asarray(state_scale, dtype)
        else:
            node_init = jnp.zeros((1, 0), dtype)
            state_scale = jnp.zeros((0,), dtype)
        return cls(exp=exp, ts=jnp.asarray(t[idx], dtype), y=exp.y[idx],
                   mask=jnp.asarray(mask), node_init=node_init, state_scale=state_scale, n=n)

    @property
    def n_nodes(self) -> int:
        """Free node values: n_y for each segment after the first."""
        return (self.n - 1) * self.node_init.shape[1]


class Problem(eqx.Module):
    """The prediction-error problem: `model`, the `base` parameters (the frozen values), the
    `transform` of the free ones, the `runs` (`Segments`), the signal `scales` and the weight
    of the continuity defects. The unknowns `w` are theta (the free parameters, see
    `Transform`), then the learned residual's `n_learn` weights (when learning), then every
    run's node offsets zeta (multiple shooting only)."""

    model: TractorSemitrailer
    base: TruckParams
    transform: Transform
    runs: tuple[Segments, ...]
    scales: tuple[jax.Array, ...]  # per run `(m,)`: the signal scales
    defect_weight: float = eqx.field(static=True, default=100.0)
    n_learn: int = eqx.field(static=True, default=0)  # weights of the learned part in w
    learn_attr: str = eqx.field(static=True, default="learned")  # which part of the model
    weight_decay: float = eqx.field(static=True, default=0.0)  # [-] ridge on the weights

    @property
    def experiments(self) -> tuple[Experiment, ...]:
        return tuple(r.exp for r in self.runs)

    @property
    def k(self) -> int:
        return len(self.transform.names)

    @property
    def n_unknowns(self) -> int:
        return self.k + self.n_learn + sum(r.n_nodes for r in self.runs)

    def params(self, w) -> TruckParams:
        return self.base.with_values(self.transform.names, self.transform.to_values(w[:self.k]))

    def model_at(self, w) -> TractorSemitrailer:
        """The model with the learned part's weights `w[k:k + n_learn]` (when learning)."""
        if self.n_learn == 0:
            return self.model
        part = getattr(self.model, self.learn_attr)
        arrays, rest = eqx.partition(part, eqx.is_inexact_array)
        unravel = jax.flatten_util.ravel_pytree(arrays)[1]
        learned = eqx.combine(unravel(w[self.k:self.k + self.n_learn]), rest)
        return eqx.tree_at(lambda m: getattr(m, self.learn_attr), self.model, learned)

    def _zetas(self, w):
        """Per run `(n, n_y)` node offsets, row 0 zero."""
        out, start = [], self.k + self.n_learn
        for r in self.runs:
            z = w[start:start + r.n_nodes].reshape(r.n - 1, r.node_init.shape[1])
            out.append(jnp.concatenate([jnp.zeros_like(r.node_init[:1]), z]))
            start += r.n_nodes
        return out

    def _segment(self, run: Segments, solve):
        """(g, zeta_i, i, ts_i) -> (signals `(L + 1, m)`, y at the segment's end), g the
        global unknowns (theta, then the learned weights)."""
        def f(g, zeta, i, ts):
            p = self.params(g)
            first = initial_state(p, run.exp)
            y0 = first if run.n == 1 else jnp.where(
                i == 0, first, run.node_init[i] + run.state_scale * zeta)
            return _simulate_from(self.model_at(g), p, run.exp, ts, y0, solve)
        return f

    def _run_residuals(self, run, s, sig, y_end, zeta):
        s = jnp.asarray(s, run.y.dtype)
        err = (sig - run.y) / s
        out = jnp.where(run.mask, jnp.where(jnp.isfinite(err), err, 1e3), 0.0).reshape(-1)
        if run.n == 1:
            return out
        nxt = run.node_init[1:] + run.state_scale * zeta[1:]
        d = (y_end[:-1] - nxt) / run.state_scale * self.defect_weight
        return jnp.concatenate([out, jnp.where(jnp.isfinite(d), d, 1e3).reshape(-1)])

    def residuals(self, w, **solve) -> jax.Array:
        """The flat residual vector: per run the masked, scaled errors of every segment, then
        its continuity defects (node i+1 against the end of segment i, divided by the state
        scale, times `defect_weight`), and last the ridge rows sqrt(`weight_decay`) times the
        learned weights (when both are non-zero). NaN predictions of a failed solve become
        large residuals, never NaN."""
        g = w[:self.k + self.n_learn]
        parts = []
        for run, s, zeta in zip(self.runs, self.scales, self._zetas(w)):
            sig, y_end = jax.vmap(self._segment(run, solve), in_axes=(None, 0, 0, 0))(
                g, zeta, jnp.arange(run.n), run.ts)
            parts.append(self._run_residuals(run, s, sig, y_end, zeta))
        parts.append(self._ridge(w))
        return jnp.concatenate(parts)

    @property
    def jac_learned(self) -> bool:
        """Whether J has the learned weights' columns: when there are at most
        `LM_MAX_LEARN` of them."""
        return 0 < self.n_learn <= LM_MAX_LEARN

    @property
    def n_ridge(self) -> int:
        return self.n_learn if self.weight_decay > 0 else 0

    def _ridge(self, w):
        """`(n_ridge,)` sqrt(weight_decay) times the learned weights: half their sum of
        squares is the penalty 0.5 weight_decay ||w_learned||^2 in the loss."""
        learned = w[self.k:self.k + self.n_ridge]
        return (self.weight_decay ** 0.5) * learned

    def residuals_and_jacobian(self, w, **solve) -> tuple[jax.Array, jax.Array]:
        """(residuals, dr/dw) with the Jacobian assembled from each segment's forward-mode
        Jacobian with respect to (theta, its own node): k + n_y tangents per segment (k +
        n_learn + n_y with `jac_learned`), vmapped
        over the segments, instead of one tangent per unknown. The learned weights (if any)
        get their own tangents when `jac_learned` (J is then over every unknown, in the order
        of w); otherwise they are held fixed and their columns left out (J is over theta and
        the nodes)."""
        solve = dict(solve, adjoint=dfx.ForwardMode())
        # the global unknowns differentiated: theta, and the learned weights when few
        k = self.k + (self.n_learn if self.jac_learned else 0)
        theta, learned = w[:k], w[k:self.k + self.n_learn]
        res, rows_theta, rows_nodes = [], [], []
        for run, s, zeta in zip(self.runs, self.scales, self._zetas(w)):
            f = self._segment(run, solve)
            jac = jax.jacfwd(
                lambda th, ze, i, ts: (f(jnp.concatenate([th, learned]), ze, i, ts),) * 2,
                argnums=(0, 1), has_aux=True)
            ((Js_th, Js_z), (Je_th, Je_z)), (sig, y_end) = jax.vmap(
                jac, in_axes=(None, 0, 0, 0))(theta, zeta, jnp.arange(run.n), run.ts)
            res.append(self._run_residuals(run, s, sig, y_end, zeta))
            s = jnp.asarray(s, run.y.dtype)
            clean = lambda a: jnp.where(jnp.isfinite(a), a, 0.0)  # noqa: E731
            m = run.mask[..., None]
            rows = [jnp.where(m, clean(Js_th) / s[:, None], 0.0).reshape(-1, k)]
            if run.n == 1:
                rows_theta.append(rows[0])
                rows_nodes.append(jnp.zeros((rows[0].shape[0], 0), w.dtype))
                continue
            n, ny, sc = run.n, run.node_init.shape[1], run.state_scale
            wd = self.defect_weight
            Jz = jnp.where(m, clean(Js_z) / s[:, None], 0.0)  # (n, L+1, m, n_y)
            out_nodes = jnp.einsum("iabc,ij->iabjc", Jz, jnp.eye(n, dtype=w.dtype))
            out_nodes = out_nodes.reshape(-1, n * ny)[:, ny:]
            rows.append((clean(Je_th[:-1]) / sc[:, None] * wd).reshape(-1, k))
            own = clean(Je_z[:-1]) / sc[:, None] * wd  # (n-1, n_y, n_y); zeta includes sc
            dnodes = (jnp.einsum("iab,ij->iajb", own, jnp.eye(n - 1, n, dtype=w.dtype))
                      - wd * jnp.einsum("ab,ij->iajb", jnp.eye(ny, dtype=w.dtype),
                                        jnp.eye(n - 1, n, k=1, dtype=w.dtype)))
            dnodes = dnodes.reshape((n - 1) * ny, n * ny)[:, ny:]
            rows_theta.append(jnp.concatenate(rows))
            rows_nodes.append(jnp.concatenate([out_nodes, dnodes]))
        J = jnp.concatenate([jnp.concatenate(rows_theta),
                             jax.scipy.linalg.block_diag(*rows_nodes)], axis=1)
        if self.n_ridge:  # d ridge / d w: sqrt(weight_decay) on the weights' own columns
            ridge = jnp.zeros((self.n_ridge, J.shape[1]), J.dtype)
            if self.jac_learned:
                ridge = ridge.at[:, self.k:self.k + self.n_learn].set(
                    (self.weight_decay ** 0.5) * jnp.eye(self.n_learn, dtype=J.dtype))
            J = jnp.concatenate([J, ridge])
            res.append(self._ridge(w))
        return jnp.concatenate(res), J

    def row_signals(self) -> np.ndarray:
        """`(len(residuals),)` for each residual the index of its signal name (in order of
        first appearance over the runs), -1 for a continuity defect or a ridge row, -2 for a
        masked sample."""
        names: list[str] = []
        parts = []
        for run in self.runs:
            ids = []
            for n in run.exp.measured:
                if n not in names:
                    names.append(n)
                ids.append(names.index(n))
            ids = np.broadcast_to(np.asarray(ids), run.mask.shape)
            parts.append(np.where(np.asarray(run.mask), ids, -2).reshape(-1))
            parts.append(np.full(run.n_nodes, -1))
        parts.append(np.full(self.n_ridge, -1))  # the ridge rows carry no noise either
        return np.concatenate(parts)

    def loss(self, w, **solve) -> jax.Array:
        r = self.residuals(w, **solve)
        return 0.5 * jnp.sum(r**2)

    @property
    def n_data(self) -> int:
        return int(sum(np.asarray(r.exp.mask).sum() for r in self.runs))


def fit_percent(y, yhat, mask) -> np.ndarray:
    """`(m,)` MATLAB `compare`'s fit: 100 (1 - ||y - yhat|| / ||y - mean y||) per signal over
    the unmasked samples of `y`, `yhat` `(T, m)`."""
    y, yhat, mask = (np.asarray(a) for a in (y, yhat, mask))
    out = []
    for j in range(y.shape[1]):
        m = mask[:, j]
        yj, hj = y[m, j], yhat[m, j]
        den = np.linalg.norm(yj - yj.mean()) if yj.size else 0.0
        out.append(100.0 * (1.0 - np.linalg.norm(yj - hj) / den) if den > 0 else np.nan)
    return np.array(out)


@dataclasses.dataclass
class FitResult:
    """The estimate and its uncertainty.

    - `names`, `values` `(k,)` (SI), `start` `(k,)`, `params` (the fitted `TruckParams`);
    - `std` `(k,)` standard errors (SI), `covariance` `(k, k)`, `correlation` `(k, k)`, from
      the Gauss-Newton approximation: the sandwich (J^T J)^-1 J^T S J (J^T J)^-1 of the scaled
      residuals r, J = dr/d(theta, the learned weights when there are at most
      `LM_MAX_LEARN`, the nodes), S their per-signal variances (see `_uncertainty`);
    - `unidentifiable` `(k,)`: a standard error above `rel_std_max` (default 0.5) times the
      start value (relative to the estimate, a parameter the data cannot see can wander far
      and still look precise: trailer pitch inertia on a constant-speed sine steer went to 31x
      its true value with a 31 % "relative" error), or a correlation magnitude above
      `corr_max` (0.99) with another parameter, or J^T J singular in its direction;
    - `fit` {run: {signal: fit %}}, each run simulated from its start whatever the loss;
      `loss_history` (per step); `steps`, `seconds`, `method`, `success`, `loss`; `model` the
      fitted model (with the learned residual's fitted weights, when learning).
    """

    names: tuple[str, ...]
    values: np.ndarray
    start: np.ndarray
    params: TruckParams
    std: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    unidentifiable: np.ndarray
    fit: dict
    loss_history: list
    steps: int
    seconds: float
    method: str
    success: bool
    loss: str = "output-error"
    model: TractorSemitrailer | None = None

    def mean_and_covariance(self) -> tuple[np.ndarray, np.ndarray]:
        """(mean, covariance) for `distributions.MultivariateNormal(params, names, ...)`."""
        return self.values, self.covariance

    def distribution(self, *, include_unidentifiable: bool = False) -> MultivariateNormal:
        """The estimate as the ensembles' `MultivariateNormal` N(values, covariance) around
        the fitted `params`, over the parameters the data identify (the flagged ones stay at
        their fitted values; `include_unidentifiable=True` keeps them, which fails for one
        whose variance is infinite or zero)."""
        keep = [i for i, flag in enumerate(self.unidentifiable)
                if include_unidentifiable or not flag]
        names = tuple(self.names[i] for i in keep)
        if not names:
            raise ParameterError("FitResult.distribution: every fitted parameter is "
                                 "unidentifiable: there is no distribution to give")
        cov = np.asarray(self.covariance)[np.ix_(keep, keep)]
        if not np.all(np.isfinite(cov)):
            bad = [names[j] for j in range(len(names)) if not np.all(np.isfinite(cov[j]))]
            raise ParameterError(f"FitResult.distribution: no finite variance for {bad}")
        return MultivariateNormal(self.params, names, np.asarray(self.values)[keep], cov)


def _uncertainty(problem: Problem, w, r, J, rel_std_max, corr_max):
    """Standard errors, covariance, correlation and flags of the free parameters at `w` from
    the residuals `r` and their Jacobian `J` = dr/dw.

    The covariance is the Gauss-Newton sandwich (J^T J)^+ J^T S J (J^T J)^+ with S the
    diagonal of per-signal residual variances (each signal's sum of squared scaled residuals
    over its samples, times N / (N - n_w) for the unknowns fitted): the signals' noise levels
    differ relative to their scales, so one common sigma^2 (J^T J)^-1 would misstate them.
    With shooting nodes or learned weights in J the parameters' covariance is their block
    over all unknowns (the nodes' and weights' uncertainty is accounted for, not ignored);
    the defects and ridge rows carry no noise (S = 0).
    The analysis runs in theta (relative units, so J^T J is well scaled whatever the
    parameters' units) and is mapped to SI values with d values / d theta."""
    r, J = np.asarray(r), np.asarray(J)
    k, n_w = problem.k, problem.n_unknowns
    if k == 0:
        e = np.zeros(0)
        return e, np.zeros((0, 0)), np.zeros((0, 0)), np.zeros(0, bool)
    rows = problem.row_signals()
    n_data = problem.n_data
    inflate = n_data / max(n_data - n_w, 1)
    var = np.zeros(r.shape[0])
    for g in np.unique(rows[rows >= 0]):
        sel = rows == g
        var[sel] = np.mean(r[sel] ** 2) * inflate
    w_, V = np.linalg.eigh(J.T @ J)
    singular = w_ <= max(float(w_.max()), 1e-300) * 1e-12
    inv_w = np.where(singular, 0.0, 1.0 / np.where(singular, 1.0, w_))
    bread = (V * inv_w) @ V.T
    meat = J.T @ (J * var[:, None])
    cov_theta = (bread @ meat @ bread)[:k, :k]
    # a direction J^T J cannot see makes the parameters it involves unidentifiable
    blind = np.any(singular[None, :] & (np.abs(V[:k]) > 0.1), axis=1)
    D = np.asarray(problem.transform.dvalues(np.asarray(w)[:k]))
    cov = cov_theta * np.outer(D, D)
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    d = np.where(std > 0, std, 1.0)
    corr = cov / np.outer(d, d)
    np.fill_diagonal(corr, 1.0)
    start = np.abs(np.asarray(problem.transform.start))
    rel = std / np.where(start != 0, start, 1.0)  # against the user's scale of the parameter
    off = np.abs(corr - np.eye(k))
    flag = blind | (rel > rel_std_max) | (off.max(axis=1) > corr_max)
    return np.where(blind, np.inf, std), cov, corr, flag


def _fits(problem: Problem, r) -> dict:
    """{run: {signal: fit %}} from the scaled residuals `r` of one-segment runs
    (yhat = y + r scale)."""
    out, start = {}, 0
    for run, s in zip(problem.runs, problem.scales):
        e = run.exp
        n = e.y.size
        err = np.asarray(r[start:start + n]).reshape(e.y.shape) * np.asarray(s)
        start += n
        y = np.asarray(e.y)
        out[e.name] = dict(zip(e.measured, fit_percent(y, y + err, e.mask).tolist()))
    return out


@eqx.filter_jit
def _state_history(model, params, experiments, solve):
    """Per run `(T, n_y)` the states and driver states simulated from its start."""
    out = []
    for e in experiments:
        sc = Scenario(name="recording", duration=1.0, speed=e.v0, controller=_driver(e))
        tr = simulate(model, sc, params, x0=straight_running(params, e.v0), ts=e.t,
                      validate=False, throw=False, outputs=False, **solve)
        out.append(jnp.concatenate([tr.x, tr.z], axis=1))
    return out


def _shooting_nodes(model, params, experiments, solve):
    """Start values of the shooting nodes (the start parameters' simulation of each run, with
    the measured samples of measured states put in) and the state scales (each state's
    standard deviation over every run's simulation)."""
    hist = [np.array(h) for h in _state_history(model, params, tuple(experiments), solve)]
    names = model.state_names(params)
    for h, e in zip(hist, experiments):
        y, m = np.asarray(e.y), np.asarray(e.mask)
        for j, name in enumerate(e.measured):
            if name in names:
                c = names.index(name)
                h[m[:, j], c] = y[m[:, j], j]
    ny = min(h.shape[1] for h in hist)  # speed-controlled runs also carry the PI integral
    allv = np.concatenate([h[:, :ny] for h in hist])
    scale = np.std(allv, axis=0)
    floor = 1e-3 * np.max(np.abs(allv), axis=0)
    scale = np.where(scale > floor, scale, np.where(floor > 0, floor, 1.0))
    scales = []
    for h in hist:
        extra = h[:, ny:]
        es = np.std(extra, axis=0) if extra.size else np.zeros(0)
        es = np.where(es > 0, es, np.maximum(np.max(np.abs(extra), axis=0), 1.0)
                      if extra.size else es)
        scales.append(np.concatenate([scale, es]))
    if np.any(~np.isfinite(np.concatenate([h.ravel() for h in hist]))):
        raise ValueError("fit: the start parameters' simulation of a run failed (non-finite "
                         "states); the shooting nodes cannot be started from it")
    return hist, scales


# Compiled once per problem structure (shapes, names, solver settings): a second fit to data
# of the same layout (another noise seed, other start values) reuses them.
@eqx.filter_jit
def _residuals(problem: Problem, w, solve):
    return problem.residuals(w, **solve)


@eqx.filter_jit
def _residuals_and_jacobian(problem: Problem, w, solve):
    return problem.residuals_and_jacobian(w, **solve)


@eqx.filter_jit
def _least_squares(problem: Problem, w0, solve, rtol, atol, steps):
    # the residuals with their block Jacobian as the JVP rule: Optimistix materialises the
    # Jacobian through it (one assembly per linearisation, however many unknowns)
    @jax.custom_jvp
    def residuals(w):
        return problem.residuals(w, **solve)

    @residuals.defjvp
    def _(primals, tangents):
        r, J = problem.residuals_and_jacobian(primals[0], **solve)
        return r, J @ tangents[0]

    sol = optx.least_squares(lambda w, _: residuals(w),
                             optx.LevenbergMarquardt(rtol=rtol, atol=atol), w0,
                             options={"jac": "fwd"}, max_steps=steps, throw=False)
    return sol.value, sol.stats["num_steps"], sol.result


LM_MAX_LEARN = 64
"""The most weights a learned residual may have for `fit(method="lm")` (and for its weights
to enter the standard errors): each weight costs one forward tangent of every run. A choice,
not a measured limit: 64 tangents cost about what 64 free parameters do, while the MLPs of
`residual.py` (337 and more weights) would make each Jacobian far dearer than L-BFGS steps."""


@functools.cache
def _optimiser(method: str, learning_rate: float) -> optax.GradientTransformation:
    """One object per setting, so that the jitted step is reused across fits."""
    return optax.lbfgs() if method == "lbfgs" else optax.adam(learning_rate)


@eqx.filter_jit
def _optax_step(problem: Problem, opt, lbfgs: bool, w, state, solve):
    loss_fn = lambda w: problem.loss(w, **solve)  # noqa: E731
    if lbfgs:
        value, grad = optax.value_and_grad_from_state(loss_fn)(w, state=state)
        updates, state = opt.update(grad, state, w, value=value, grad=grad, value_fn=loss_fn)
    else:
        value, grad = jax.value_and_grad(loss_fn)(w)
        updates, state = opt.update(grad, state, w)
    return optax.apply_updates(w, updates), state, value


def fit(model: TractorSemitrailer, params: TruckParams, experiments: Sequence[Experiment],
        free: Sequence[str], *, method: str = "lm", loss: str = "output-error",
        learn: bool | str = False, weight_decay: float = 0.0, segment: float = 5.0,
        defect_weight: float = 100.0, steps: int = 100,
        learning_rate=0.05, rtol: float = 1e-8, atol: float = 1e-10,
        rel_std_max: float = 0.5, corr_max: float = 0.99,
        progress: Callable[[int, float], None] | None = None,
        solve: dict | None = None) -> FitResult:
    """Fit the parameters `free` (dotted names) of `params` (start values; the others frozen)
    to `experiments` by the prediction-error method.

    **Arguments:**
    - `method`: `"lm"` (Optimistix Levenberg-Marquardt, tolerances `rtol`, `atol` on the
      step, at most `steps` steps), `"lbfgs"` or `"adam"` (Optax, `steps` iterations, Adam at
      `learning_rate` in theta).
    - `loss`: `"output-error"` (each run simulated from its start) or `"multiple-shooting"`
      (each run cut into segments of about `segment` seconds, each simulated from its own
      node; the nodes, the full state at each segment's start, are estimated jointly with the
      parameters, started from the start parameters' simulation with measured states put in,
      and tied to the previous segment's end by defects weighted `defect_weight`).
    - `learn`: also fit the weights of the model's learned residual (`True`: `model.learned`,
      e.g. `residual.ResidualForces`; `"tyre"`: `model.tyre`, e.g. `residual.TyreResidual`),
      jointly with `free` (which may then be empty; to fit it after the physics, fit the
      physics first and pass its `params`). Every float array of that part is learned.
      A residual with at most `LM_MAX_LEARN` weights (e.g. `residual.SaturationResidual`)
      gets one forward tangent per weight: LM can fit it, and the standard errors of `free`
      account for the weights' uncertainty. A larger one (an MLP) is fitted by a gradient
      method (`lbfgs`, `adam`), and the standard errors of `free` are then conditional on
      the fitted weights.
    - `weight_decay` [-] (with `learn`): adds 0.5 `weight_decay` ||w||^2 of the learned
      weights to the loss (as rows of the residual vector, so LM sees it too): a ridge
      that pulls the weights the data barely see towards zero (for
      `residual.SaturationResidual`, a penalty on the curve's slope changes: where the data
      are sparse the curve goes on straight). With `weight_decay = 1e-2` a weight of 1
      costs 0.005 in the loss (half the sum of squared scale-normalised errors); 0 (the
      default): no penalty.
    - `progress(step, loss)` is called after each step (LM: once, at the end); `solve`:
      `simulate` keywords for the predictions.
    """
    if method not in ("lm", "lbfgs", "adam"):
        raise ValueError(f"fit: method must be 'lm', 'lbfgs' or 'adam', got {method!r}")
    if loss not in ("output-error", "multiple-shooting"):
        raise ValueError(f"fit: loss must be 'output-error' or 'multiple-shooting', got "
                         f"{loss!r}")
    if not (np.isfinite(weight_decay) and weight_decay >= 0):
        raise ValueError(f"fit: weight_decay must be a finite number >= 0 [-], got "
                         f"{weight_decay!r}")
    if loss == "multiple-shooting" and not segment > 0:
        raise ValueError(f"fit: segment must be > 0 s, got {segment!r}")
    experiments = tuple(experiments)
    if not experiments:
        raise ValueError("fit: no experiments")
    n_learn = 0
    learn_attr = "learned" if learn is True else (learn or "learned")
    if learn_attr not in ("learned", "tyre"):
        raise ValueError(f"fit: learn must be True, False or 'tyre', got {learn!r}")
    if learn:
        part = getattr(model, learn_attr)
        if part is None or not jax.tree_util.tree_leaves(eqx.filter(part,
                                                                    eqx.is_inexact_array)):
            raise ValueError(f"fit: learn={learn!r} but the model has no learned residual "
                             f"there (TractorSemitrailer(learned=ResidualForces.mlp(key)), "
                             f"tyre=TyreResidual.mlp(key) or tyre=SaturationResidual.init())")
        n_learn = int(jax.flatten_util.ravel_pytree(
            eqx.filter(part, eqx.is_inexact_array))[0].shape[0])
        if method == "lm" and n_learn > LM_MAX_LEARN:
            raise ValueError(f"fit: method 'lm' with learn={learn!r} needs a residual of at "
                             f"most {LM_MAX_LEARN} weights (one forward tangent each); this "
                             f"one has {n_learn}: use method 'lbfgs' or 'adam'")
    solve = {} if solve is None else dict(solve)
    transform = (Transform.around(params, free) if free or not learn else
                 Transform((), jnp.zeros(0, jnp.result_type(float)), ()))
    scales = signal_scales(experiments)
    if loss == "output-error":
        runs = tuple(Segments.cut(e, None) for e in experiments)
    else:
        hist, state_scales = _shooting_nodes(model, params, experiments, solve)
        runs = tuple(Segments.cut(e, segment, h, s)
                     for e, h, s in zip(experiments, hist, state_scales))
    dtype = transform.start.dtype
    problem = Problem(model, params, transform, runs,
                      tuple(jnp.asarray([scales[n] for n in e.measured], dtype)
                            for e in experiments), float(defect_weight), n_learn, learn_attr,
                      float(weight_decay))
    w0 = jnp.zeros(problem.n_unknowns, transform.start.dtype)
    if n_learn:
        w0 = w0.at[problem.k:problem.k + n_learn].set(jax.flatten_util.ravel_pytree(
            eqx.filter(part, eqx.is_inexact_array))[0].astype(w0.dtype))
    t0 = time.perf_counter()
    history = [0.5 * float(jnp.sum(_residuals(problem, w0, solve) ** 2))]
    if method == "lm":
        w, n_steps, result = _least_squares(problem, w0, solve, float(rtol), float(atol),
                                            int(steps))
        n_steps = int(n_steps)
        success = bool(result == optx.RESULTS.successful)
    else:
        opt = _optimiser(method, float(learning_rate))
        w, state = w0, opt.init(w0)
        n_steps = 0
        for n_steps in range(1, steps + 1):
            w, state, value = _optax_step(problem, opt, method == "lbfgs", w, state,
                                           solve)
            history.append(float(value))
            if progress is not None:
                progress(n_steps, history[-1])
            if len(history) > 2 and abs(history[-2] - history[-1]) <= 1e-14 * history[0]:
                break
        success = True
    r, J = _residuals_and_jacobian(problem, w, solve)
    history.append(0.5 * float(jnp.sum(r**2)))
    if method == "lm" and progress is not None:
        progress(n_steps, history[-1])
    success = success and bool(np.isfinite(history[-1]))
    seconds = time.perf_counter() - t0
    std, cov, corr, flag = _uncertainty(problem, w, r, J, rel_std_max, corr_max)
    fitted = problem.params(w)
    fitted_model = problem.model_at(w)
    if loss == "output-error":
        run_fits = _fits(problem, r)
    else:
        run_fits = fits(fitted_model, fitted, experiments, **solve)
    values = np.asarray(transform.to_values(w[:problem.k]))
    return FitResult(names=transform.names, values=values,
                     start=np.asarray(transform.start), params=fitted, std=std, covariance=cov,
                     correlation=corr, unidentifiable=flag, fit=run_fits, loss_history=history,
                     steps=n_steps, seconds=seconds, method=method, success=success,
                     loss=loss, model=fitted_model)


# ------------------------------------------------------------------ synthetic recordings
NOISE = {"vx": 0.01, "vy": 0.01, "yaw_rate_t": 0.002, "yaw_rate_s": 0.002,
         "roll_rate_t": 0.002, "roll_rate_s": 0.002, "roll_t": np.radians(0.05),
         "roll_s": np.radians(0.05), "articulation": np.radians(0.05), "ay_t": 0.05,
         "ay_s": 0.05}
"""White measurement noise (standard deviation, SI units) of `synthetic_recording`: speed
0.01 m/s, rates 0.002 rad/s, roll and articulation angles 0.05 deg, lateral accelerations
0.05 m/s^2."""

RECORDED = ("vx", "yaw_rate_t", "yaw_rate_s", "roll_t", "roll_s", "ay_t", "ay_s",
            "articulation")
"""Every signal a synthetic recording can measure by default."""

_LATERAL = RECORDED[1:]
MEASURED = {"ramp-steer": _LATERAL, "sine-steer": _LATERAL, "lane-change": _LATERAL,
            "slalom": _LATERAL, "acceleration": ("vx",), "increasing-curve": _LATERAL,
            "overtake": RECORDED}
"""The signals each manoeuvre records by default: those it excites. A signal that stays at
its initial value (the speed of a constant-speed run, the yaw rate of a straight one) is
noise only: its fit % is about 0 whatever the model, and it carries no information."""


def _window_sine(amplitude, frequency, t_start, periods, t):
    phase = 2 * np.pi * frequency * (t - t_start)
    on = (t >= t_start) & (phase <= 2 * np.pi * periods)
    return np.where(on, amplitude * np.sin(phase), 0.0)


def manoeuvre(name: str, *, speed_kmh: float = 60.0) -> Scenario:
    """A named identification manoeuvre: `ramp-steer` (delta_f 0 to 4 deg over 5 s),
    `sine-steer` (1.7 deg at 0.5 Hz for 6 s), `lane-change` (one 0.4 Hz period of 2.3 deg,
    8 s), `slalom` (4 deg at 0.3 Hz for 10 s: lateral acceleration up to about 2.9 m/s^2, the
    trailer rolling 2.9 deg, well below rollover), `acceleration` (straight, target speed up
    20 km/h over 6 s, 8 s), each at `speed_kmh` with the PI slip controller;
    `increasing-curve` and `overtake` (the closed-loop scenarios at their own speeds)."""
    from .controllers import Constant, Ramp, Sine

    v = speed_kmh / 3.6
    t = np.arange(0.0, 10.0 + 1e-9, 0.01)
    drivers = {
        "ramp-steer": (5.0, SteerWithSpeedControl(Ramp(np.radians(4.0), 5.0), Constant(v))),
        "sine-steer": (6.0, SteerWithSpeedControl(Sine(0.03, 0.5, 0.5), Constant(v))),
        "slalom": (10.0, SteerWithSpeedControl(Sine(0.07, 0.3, 0.5), Constant(v))),
        "lane-change": (8.0, SteerWithSpeedControl(
            Sampled(t, _window_sine(0.04, 0.4, 1.0, 1.0, t)), Constant(v))),
        "acceleration": (8.0, SteerWithSpeedControl(Constant(0.0), Sampled(
            t, v + np.clip((t - 1.0) / 6.0, 0.0, 1.0) * 20 / 3.6))),
    }
    if name in drivers:
        duration, ctrl = drivers[name]
        return Scenario(name=name, duration=duration, speed=v, controller=ctrl)
    if name in ("increasing-curve", "overtake"):
        from .scenarios import get_scenario

        return get_scenario(name)
    raise ValueError(f"unknown manoeuvre {name!r}; known: {', '.join(MANOEUVRES)}")


MANOEUVRES = ("ramp-steer", "sine-steer", "lane-change", "slalom", "acceleration",
              "increasing-curve", "overtake")


def synthetic_recording(model: TractorSemitrailer, params: TruckParams,
                        name: str | Scenario, *, key, dt: float = 0.02,
                        measured: Sequence[str] | None = None, noise: dict | None = None,
                        speed_kmh: float = 60.0):
    """Simulate the manoeuvre `name` (or any `Scenario`) with the "true" `params` and record
    it: the applied inputs (delta_f, drive slips) sampled every `dt` [s], and the `measured`
    signals (default `MEASURED[name]`, every one of `RECORDED` for a scenario) with white
    noise of `noise` (default `NOISE`; `{}` for none), drawn with `key`. Returns an
    `io.Recording` named after the manoeuvre, whose `meta` names it, the noise levels and
    the initial speed."""
    from .io import Recording
    from .simulate import trajectory_columns

    noise = NOISE if noise is None else noise
    sc = name if isinstance(name, Scenario) else manoeuvre(name, speed_kmh=speed_kmh)
    name = sc.name
    measured = MEASURED.get(name, RECORDED) if measured is None else tuple(measured)
    ts = np.arange(0.0, sc.duration + 1e-9, dt)
    tr = simulate(model, sc, params, ts=ts)
    cols = trajectory_columns(tr, params)
    out = {k: cols[k] for k in ("delta_f", "kappa_left", "kappa_right")}
    keys = jax.random.split(key, len(measured))
    for k, m in zip(keys, measured):
        sd = float(noise.get(m, 0.0))
        e = np.asarray(jax.random.normal(k, (len(ts),))) * sd if sd else 0.0
        out[m] = cols[m] + e
    meta = {"manoeuvre": name, "noise": {m: float(noise.get(m, 0.0)) for m in measured},
            "v0": float(cols["vx"][0]), "dt": dt}
    return Recording(t=cols["t"], columns=out, name=name, meta=meta)


# ------------------------------------------------------------------ free parameters, held-out runs
def parameter_groups(params: TruckParams) -> dict[str, tuple[str, ...]]:
    """Named groups of parameters for `free`: `tyres` (every group's cornering stiffness and
    relaxation length), `suspension` (every group's spring rate, damping and anti-roll
    stiffness), `inertias` (both units' roll and yaw inertias), `cog` (both CoG heights)."""
    groups = params.axles.names
    return {
        "tyres": tuple(f"axles.{g}.{f}" for g in groups for f in ("C_alpha", "sigma")),
        "suspension": tuple(f"axles.{g}.{f}" for g in groups for f in ("k", "c", "k_arb")),
        "inertias": tuple(f"{u}.{f}" for u in ("tractor", "trailer") for f in ("Ixx", "Izz")),
        "cog": ("tractor.h", "trailer.h"),
    }


def expand_free(params: TruckParams, spec: str | Sequence[str]) -> tuple[str, ...]:
    """Dotted names and group names (`parameter_groups`) -> the free parameters, in order,
    without repeats; unknown names raise `ParameterError`."""
    items = [s.strip() for s in (spec.split(",") if isinstance(spec, str) else spec)
             if s.strip()]
    groups = parameter_groups(params)
    out = []
    for item in items:
        for name in groups.get(item, (item,)):
            params.get(name)  # unknown -> ParameterError naming it
            if name not in out:
                out.append(name)
    return tuple(out)


def predictions(model: TractorSemitrailer, params: TruckParams,
                experiments: Sequence[Experiment], **solve) -> list[np.ndarray]:
    """`[(T, m)]` the predicted signals of every run (one compiled function for all)."""
    return [np.asarray(y) for y in _predictions(model, params, tuple(experiments), solve)]


@eqx.filter_jit
def _predictions(model, params, experiments, solve):
    return [predict(model, params, e, **solve) for e in experiments]


def fits(model: TractorSemitrailer, params: TruckParams, experiments: Sequence[Experiment],
         **solve) -> dict:
    """{run: {signal: fit %}} of `params` on `experiments` (e.g. held-out runs)."""
    return {e.name: dict(zip(e.measured, fit_percent(e.y, yhat, e.mask).tolist()))
            for e, yhat in zip(experiments, predictions(model, params, experiments, **solve))}
