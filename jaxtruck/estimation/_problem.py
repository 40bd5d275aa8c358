"""The prediction-error problem: the free parameters' transform to unconstrained theta, runs cut
into segments (one: output error; several: multiple shooting), and `Problem`, whose residual
vector and block Jacobian the optimisers work on."""

from collections.abc import Sequence

import diffrax as dfx
import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..model import TractorSemitrailer, TruckParams
from ..sim import SolveConfig
from ._experiment import Experiment, _simulate_from, initial_state


class Transform(eqx.Module):
    """Free parameters `names` <-> unconstrained theta around the start values `start` (see
    the module docstring); `log` marks the positive ones."""

    names: tuple[str, ...] = eqx.field(static=True)
    start: jax.Array
    log: tuple[bool, ...] = eqx.field(static=True)

    @classmethod
    def around(cls, params: TruckParams, names: Sequence[str]) -> "Transform":
        names = params.checked_names(names, "fit: free")
        start = jnp.asarray(params.values(names))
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
                raise InputError(f"fit: segment must be > 0 s, got {segment!r}")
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
        return cls(exp=exp, ts=jnp.asarray(t[idx], dtype), y=jnp.asarray(exp.y[idx]),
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

    def _segment(self, run: Segments, solve: SolveConfig):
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

    def residuals(self, w, solve: SolveConfig | None = None) -> jax.Array:
        """The flat residual vector: per run the masked, scaled errors of every segment, then
        its continuity defects (node i+1 against the end of segment i, divided by the state
        scale, times `defect_weight`), and last the ridge rows sqrt(`weight_decay`) times the
        learned weights (when both are non-zero). NaN predictions of a failed solve become
        large residuals, never NaN."""
        solve = SolveConfig() if solve is None else solve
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

    def residuals_and_jacobian(self, w, solve: SolveConfig | None = None
                               ) -> tuple[jax.Array, jax.Array]:
        """(residuals, dr/dw) with the Jacobian assembled from each segment's forward-mode
        Jacobian with respect to (theta, its own node): k + n_y tangents per segment (k +
        n_learn + n_y with `jac_learned`), vmapped
        over the segments, instead of one tangent per unknown. The learned weights (if any)
        get their own tangents when `jac_learned` (J is then over every unknown, in the order
        of w); otherwise they are held fixed and their columns left out (J is over theta and
        the nodes)."""
        solve = (SolveConfig() if solve is None else solve).replace(adjoint=dfx.ForwardMode())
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

    def loss(self, w, solve: SolveConfig | None = None) -> jax.Array:
        """Half the sum of squared residuals."""
        r = self.residuals(w, solve)
        return 0.5 * jnp.sum(r**2)

    @property
    def n_data(self) -> int:
        return int(sum(np.asarray(r.exp.mask).sum() for r in self.runs))


LM_MAX_LEARN = 64
"""The most weights a learned residual may have for `fit(method="lm")` (and for its weights
to enter the standard errors): each weight costs one forward tangent of every run. A choice,
not a measured limit: 64 tangents cost about what 64 free parameters do, while the MLPs of
`residual.py` (337 and more weights) would make each Jacobian far dearer than L-BFGS steps."""
