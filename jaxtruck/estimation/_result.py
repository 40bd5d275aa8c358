"""`FitResult`: the estimate of a fit with its standard errors (the Gauss-Newton sandwich),
correlations, identifiability flags and fit % per run and signal."""

import dataclasses

import numpy as np

from ..model import ParameterError, TractorSemitrailer, TruckParams
from ..uncertainty import MultivariateNormal
from ._experiment import fit_percent
from ._problem import Problem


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
    - `fit` {run: {signal: fit %}}, each run simulated from its start whatever the loss, and
      `fit_cap` {run: {signal: the noise-limited cap of the fit %}} (`fit_cap`: what a
      prediction equal to the noise-free signal would score; a fit % near its cap is as
      good as the noise allows, however low);
    - `loss_history`: the loss at the start and after each step, `steps + 1` values (under
      LM the loss of the last accepted point, so it never increases); `steps`, `seconds`,
      `method`, `success`, `loss`; `model` the fitted model (with the learned residual's
      fitted weights, when learning).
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
    fit_cap: dict = dataclasses.field(default_factory=dict)

    def arrays(self) -> dict[str, np.ndarray]:
        """The estimate as named arrays: `names` `(k,)`, `start`, `values`, `std` `(k,)` (SI),
        `correlation`, `covariance` `(k, k)`."""
        return {"names": np.array(self.names), "start": np.asarray(self.start),
                "values": np.asarray(self.values), "std": np.asarray(self.std),
                "correlation": np.asarray(self.correlation),
                "covariance": np.asarray(self.covariance)}

    def summary(self) -> dict:
        """The estimate as JSON-ready data (the core of the `fit-report` layout): names,
        start, values, std, correlation, covariance, unidentifiable, units, fit_train,
        fit_cap_train, loss_history, steps, method, loss, success, seconds."""
        out = {k: v.tolist() for k, v in self.arrays().items()}
        return {**out, "unidentifiable": [bool(f) for f in self.unidentifiable],
                "units": {n: self.params.unit_of(n) for n in self.names},
                "fit_train": self.fit, "fit_cap_train": self.fit_cap,
                "loss_history": list(self.loss_history),
                "steps": self.steps, "method": self.method, "loss": self.loss,
                "success": self.success, "seconds": self.seconds}

    def describe(self, held_out: dict | None = None, held_out_cap: dict | None = None
                 ) -> str:
        """The estimate as text: a row per parameter (start, estimate, standard error, flag),
        then the fit % of the training runs, each with its noise-limited cap in brackets, and
        of `held_out` ({run: {signal: fit %}}, `fits` of held-out runs; their caps
        `held_out_cap`, `fit_caps` of those runs), as `jaxtruck fit` prints them."""
        width = max([len(n) for n in self.names] + [9])
        lines = [f"{'parameter':{width}}  {'start':>12}  {'estimate':>12}  {'std error':>10}  "
                 f"flag"]
        for i, n in enumerate(self.names):
            lines.append(f"{n:{width}}  {self.start[i]:12.6g}  {self.values[i]:12.6g}  "
                         f"{self.std[i]:10.3g}  "
                         + ("UNIDENTIFIABLE" if self.unidentifiable[i] else ""))
        for title, table, caps in (("fit % (training runs", self.fit, self.fit_cap),
                                   ("fit % (held-out runs", held_out or {}, held_out_cap or {})):
            if table:
                title += "; noise-limited cap in brackets)" if caps else ")"
                lines += ["", f"{title}:"] + [f"  {run}: " + ", ".join(
                    f"{k} {v:.1f}" + _cap(caps, run, k) for k, v in row.items())
                    for run, row in table.items()]
        return "\n".join(lines)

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


def _cap(caps: dict, run: str, signal: str) -> str:
    cap = caps.get(run, {}).get(signal)
    return f" ({cap:.1f})" if cap is not None and np.isfinite(cap) else ""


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
