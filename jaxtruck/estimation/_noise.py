"""The measurement noise of each signal, which weights it in the loss: the level a recording's
metadata gives (`noise`, which synthetic recordings carry), else an estimate from the data;
and the noise-limited cap of the fit %."""

from collections.abc import Sequence

import numpy as np

from .._types import ArrayLike, Float, FloatLike
from ._experiment import Experiment


FLOOR = 1e-3
"""The smallest noise level, relative to the signal's spread within a run (its standard
deviation, the median over the runs): a noise-free or quantised signal would otherwise weigh
without bound."""


def _residuals(t: np.ndarray, y: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Each interior sample less the straight line through its two neighbours, divided by
    its standard deviation in units of the noise's (white noise of std 1 gives std 1), where
    the three samples are unmasked."""
    h1, h2 = np.diff(t)[:-1], np.diff(t)[1:]
    line = (h2 * y[:-2] + h1 * y[2:]) / (h1 + h2)
    gain = np.sqrt(1.0 + (h1**2 + h2**2) / (h1 + h2) ** 2)
    ok = m[:-2] & m[1:-1] & m[2:]
    return ((y[1:-1] - line) / gain)[ok]


def noise_estimate(t: FloatLike, y: FloatLike, mask: ArrayLike) -> Float[np.ndarray, " signals"]:
    """`(m,)` the white-noise standard deviation of each signal of `y` `(T, m)` at times `t`
    `(T,)` (unmasked samples only; NaN with fewer than 3 in a row), from the residual of each
    sample against the straight line through its neighbours: for a signal smooth over two
    sample intervals that residual is the noise's, e_k - (h2 e_k-1 + h1 e_k+1) / (h1 + h2),
    whose variance is sigma^2 (1 + (h1^2 + h2^2) / (h1 + h2)^2) (1.5 sigma^2 at a uniform
    rate). The level is their RMS, after dropping those beyond 4 times the median-based
    level 1.4826 median |r| (steps and spikes); the signal's own curvature adds about
    y'' h^2 / 2.4 (negligible for vehicle signals at 20 Hz and faster)."""
    t, y, mask = np.asarray(t, float), np.asarray(y, float), np.asarray(mask, bool)
    return np.array([_level(_residuals(t, y[:, j], mask[:, j])) for j in range(y.shape[1])])


def _level(r: np.ndarray) -> float:
    if r.size == 0:
        return float("nan")
    robust = 1.4826 * float(np.median(np.abs(r)))
    keep = r[np.abs(r) <= 4 * robust] if robust > 0 else r
    return float(np.sqrt(np.mean(keep**2)))


def noise_levels(experiments: Sequence[Experiment]) -> tuple[np.ndarray, ...]:
    """Per run `(m,)` the noise standard deviation of each measured signal [SI], which the fit
    divides its errors by: the recording's `meta["noise"]` where it gives one above 0, else
    the estimate of `noise_estimate` pooled over the runs that give none (a signal's sensor
    is taken to be the same in every run), at least `FLOOR` times the signal's spread (1 for a
    signal that is constant and noise-free). Unlike the spread of the measurements, it does
    not depend on how the runs differ (in speed, say)."""
    pooled: dict[str, list] = {}
    spread: dict[str, list] = {}
    for e in experiments:
        t, y, m = np.asarray(e.t), np.asarray(e.y), np.asarray(e.mask)
        for j, n in enumerate(e.measured):
            spread.setdefault(n, []).append(float(np.std(y[m[:, j], j])) if m[:, j].any()
                                            else 0.0)
            if not _given(e, j) > 0:
                pooled.setdefault(n, []).append(_residuals(t, y[:, j], m[:, j]))
    estimate = {n: _level(np.concatenate(parts)) for n, parts in pooled.items()}
    out = []
    for e in experiments:
        levels = []
        for j, n in enumerate(e.measured):
            s = _given(e, j)
            s = s if s > 0 else estimate[n]
            floor = FLOOR * float(np.median(spread[n]))
            s = max(s, floor) if np.isfinite(s) else floor
            levels.append(s if s > 0 else 1.0)
        out.append(np.array(levels))
    return tuple(out)


def _given(e: Experiment, j: int) -> float:
    """The noise level the recording gives for signal j (NaN: none)."""
    return float(np.asarray(e.noise)[j]) if e.noise is not None else float("nan")


def fit_cap(y: FloatLike, mask: ArrayLike, noise: FloatLike) -> Float[np.ndarray, " signals"]:
    """`(m,)` the noise-limited fit %: what `fit_percent` gives when the prediction is the
    noise-free signal, 100 (1 - sigma sqrt(N) / ||y - mean y||) over the N unmasked samples of
    each signal of `y` `(T, m)` with noise std `noise` `(m,)` (NaN for a constant signal). A
    fit % near it is as good as the noise allows."""
    y, mask, noise = np.asarray(y), np.asarray(mask, bool), np.asarray(noise, float)
    out = []
    for j in range(y.shape[1]):
        yj = y[mask[:, j], j]
        den = np.linalg.norm(yj - yj.mean()) if yj.size else 0.0
        out.append(100.0 * (1.0 - noise[j] * np.sqrt(yj.size) / den) if den > 0 else np.nan)
    return np.array(out)


def fit_caps(experiments: Sequence[Experiment],
             levels: Sequence[np.ndarray] | None = None) -> dict:
    """{run: {signal: the noise-limited fit % cap}} (`fit_cap`) with the noise levels
    `levels` (default `noise_levels(experiments)`), to read beside `fits`."""
    experiments = tuple(experiments)
    levels = noise_levels(experiments) if levels is None else levels
    return {e.name: dict(zip(e.measured, fit_cap(e.y, e.mask, s).tolist()))
            for e, s in zip(experiments, levels)}
