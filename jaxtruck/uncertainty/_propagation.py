"""Beyond sampling: how parameter uncertainty reaches the predictions of a `Protocol`.

- `monte_carlo`: N sampled models per window (`ensemble.rollout`), sample mean, standard
  deviation and the risk of every sample: the reference the others are checked against.
- `linearised`: first-order propagation from the sensitivities, mean x(mu) and covariance
  J Sigma J^T with J = dx/dtheta by `jax.jacfwd` through the solve (`diffrax.ForwardMode`).
- `unscented`: the sigma-point transform, 2P + 1 runs per window (`distributions.sigma_points`).
- `worst_case`: the largest scalar risk over the box of a `Uniform` distribution, by projected
  gradient ascent (Adam steps in box coordinates, projected back onto the box), from the nominal
  values and from random starts.

Risks are functions `risk(trajectory, params) -> scalar` of one window's prediction:
`PeakRoll` (peak |roll angle| of a unit [rad]) and `PeakLateral` (peak |lateral deviation| of a
unit's CoG from the path [m]). Every result is per window (`windows`, default all).
"""

from collections.abc import Callable, Sequence

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._errors import InputError
from .._types import AnyArray, Float, Int, Key
from ..sim import Path, SolveConfig, Trajectory
from ..sim._config import solve_config
from ._distributions import AbstractDistribution, Uniform, sigma_points
from ._protocol import Protocol
from ._rollout import STATUS


class PeakRoll(eqx.Module):
    """max over the window of |roll angle| of the unit `unit` ("t" tractor, "s" trailer) [rad]."""

    unit: str = eqx.field(static=True, default="s")

    def __call__(self, traj: Trajectory, params) -> Float[AnyArray, ""]:
        return jnp.max(jnp.abs(traj.state(f"roll_{self.unit}")))


class PeakLateral(eqx.Module):
    """max over the window of |lateral deviation of the unit's CoG from `path`| [m]."""

    path: Path
    unit: str = eqx.field(static=True, default="s")

    def __call__(self, traj: Trajectory, params) -> Float[AnyArray, ""]:
        _, lat = jax.vmap(self.path.project)(traj.state(f"x_{self.unit}"),
                                             traj.state(f"y_{self.unit}"))
        return jnp.max(jnp.abs(lat))


class Propagation(eqx.Module):
    """Mean and spread of the predicted states and of a risk, per window.

    - `windows` `(W,)` the window indices; `t` `(T,)` [s] time within a window;
    - `mean`, `std` `(W, T, n)` of the states (None for `monte_carlo(..., states=False)`);
      `cov` `(W, T, n, n)` (None for `monte_carlo`);
    - `risk_mean`, `risk_std` `(W,)`; `risk_samples` `(W, N)` (Monte Carlo only, NaN where a
      sample failed);
    - `failed` `(W,)`: models whose solve failed, left out of the statistics (Monte Carlo;
      the other methods raise instead);
    - `method`: "monte-carlo", "linearised" or "unscented"; `runs`: rollouts per window.
    """

    windows: Int[np.ndarray, " windows"]
    t: Float[np.ndarray, " time"]
    mean: Float[np.ndarray, "windows time states"] | None
    std: Float[np.ndarray, "windows time states"] | None
    cov: Float[np.ndarray, "windows time states states"] | None
    risk_mean: Float[np.ndarray, " windows"]
    risk_std: Float[np.ndarray, " windows"]
    risk_samples: Float[np.ndarray, "windows samples"] | None
    failed: Int[np.ndarray, " windows"]
    method: str = eqx.field(static=True)
    runs: int = eqx.field(static=True)


def _forward(solve: SolveConfig) -> SolveConfig:
    """`solve` differentiated in forward mode (for jacfwd), unless it names its adjoint."""
    return solve if solve.adjoint is not None else solve.replace(adjoint=dfx.ForwardMode())


class _StatesAndRisk(eqx.Module):
    risk: Callable
    states: bool = eqx.field(static=True, default=True)

    def __call__(self, traj, params):
        return (traj.x if self.states else None), self.risk(traj, params)


def _run(protocol, dist, risk, w, theta, states=True, **kwargs):
    """(states (W, N, T, n) or None, risk (W, N), status (W, N)) of the values `theta` (N, P)
    in the windows `w`."""
    (x, r), status = protocol.run_models(dist.names, theta, w,
                                         summary=_StatesAndRisk(risk, states), **kwargs)
    return x, r, status


def monte_carlo(protocol: Protocol, dist: AbstractDistribution, risk, *, n: int = 10_000,
                key: Key | None = None, seed: int = 0, windows=None,
                chunk_size: int = 512, progress: bool = False, devices: Sequence | None = None,
                states: bool = True, solve: SolveConfig | None = None,
                **legacy) -> Propagation:
    """Sample mean and standard deviation over `n` models drawn from `dist` (failed samples
    left out and counted in `failed`), and every sample's `risk`. With `states` it keeps every
    prediction until the moments are taken: W n T n_states floats (190 MB for one IC window
    and n = 10 000); `states=False` keeps only the risks (`mean` and `std` are then None)."""
    solve = solve_config(solve, "monte_carlo", legacy)
    protocol.check(dist)
    if n < 1:
        raise InputError(f"monte_carlo: n (samples) must be >= 1, got {n}")
    w = protocol.windows(windows)
    key = jax.random.key(seed) if key is None else key
    theta = dist.sample_values(key, n)
    x, r, status = _run(protocol, dist, risk, w, theta, states, chunk_size=chunk_size,
                        progress=progress, devices=devices, solve=solve)
    ok = status == 0
    with np.errstate(all="ignore"):
        mean, std = (None, None) if x is None else (np.nanmean(x, axis=1), np.nanstd(x, axis=1))
        rm, rs = np.nanmean(r, axis=1), np.nanstd(r, axis=1)
    return Propagation(windows=w, t=np.asarray(protocol.t), mean=mean, std=std, cov=None,
                       risk_mean=rm, risk_std=rs, risk_samples=np.where(ok, r, np.nan),
                       failed=(~ok).sum(axis=1), method="monte-carlo", runs=n)


@eqx.filter_jit
def _jacobians(protocol, names, risk, w, mu, solve):
    def one(window):
        def f(theta):
            p = protocol.params.with_values(names, theta)
            # a failed solve returns non-finite values instead of raising
            traj = protocol.simulate_window(p, window, solve=solve, throw=False)
            y = (traj.x, risk(traj, p))
            return y, y
        return jax.jacfwd(f, has_aux=True)(mu)
    return jax.vmap(one)(w)


def linearised(protocol: Protocol, dist: AbstractDistribution, risk, *, windows=None,
               solve: SolveConfig | None = None, **legacy) -> Propagation:
    """First-order propagation: mean x(mu) and covariance J Sigma J^T per saved time, J the
    sensitivities dx/dtheta at the distribution's mean (one forward-mode pass per window,
    tangents batched over the P parameters); the risk's mean and standard deviation the same
    way from its gradient."""
    solve = solve_config(solve, "linearised", legacy)
    protocol.check(dist)
    w = protocol.windows(windows)
    mu, S = dist.mean(), dist.covariance()
    (Jx, Jr), (x, r) = _jacobians(protocol, dist.names, risk, jnp.asarray(w), mu,
                                  _forward(solve))
    bad = ~np.asarray(jnp.isfinite(r) & jnp.all(jnp.isfinite(Jr), axis=-1))
    if bad.any():
        raise RuntimeError(f"linearised: the solve at the mean failed in windows {w[bad]}")
    cov = jnp.einsum("wtip,pq,wtjq->wtij", Jx, S, Jx)
    r_std = jnp.sqrt(jnp.einsum("wp,pq,wq->w", Jr, S, Jr))
    std = jnp.sqrt(jnp.diagonal(cov, axis1=-2, axis2=-1))
    return Propagation(windows=w, t=np.asarray(protocol.t), mean=np.asarray(x),
                       std=np.asarray(std), cov=np.asarray(cov), risk_mean=np.asarray(r),
                       risk_std=np.asarray(r_std), risk_samples=None,
                       failed=np.zeros(len(w), int), method="linearised", runs=1)


def unscented(protocol: Protocol, dist: AbstractDistribution, risk, *, windows=None,
              kappa: float | None = None, devices: Sequence | None = None,
              solve: SolveConfig | None = None, **legacy) -> Propagation:
    """The unscented transform: the 2P + 1 sigma points of `dist` (see `sigma_points` for
    `kappa`) predicted in every window; weighted mean, and covariance about the centre point,
    sum_i>0 w_i (y_i - y_0)(y_i - y_0)^T, which stays positive semidefinite when the centre
    weight is negative (as it is for kappa < 0), and is exact for a linear response."""
    solve = solve_config(solve, "unscented", legacy)
    protocol.check(dist)
    w = protocol.windows(windows)
    points, wts = sigma_points(dist, kappa)
    x, r, status = _run(protocol, dist, risk, w, points, devices=devices, solve=solve)
    if (status != 0).any():
        bad = {int(j): STATUS[int(status[i, j])] for i, j in zip(*np.nonzero(status))}
        raise RuntimeError(f"unscented: sigma points failed (point: why): {bad}; a smaller "
                           f"spread or another kappa keeps them in range")
    wts = np.asarray(wts)
    mean = np.einsum("i,wi...->w...", wts, x)
    dx = x[:, 1:] - x[:, :1]
    cov = np.einsum("i,wiaj,wiak->wajk", wts[1:], dx, dx)
    dr = r[:, 1:] - r[:, :1]
    return Propagation(windows=w, t=np.asarray(protocol.t), mean=mean,
                       std=np.sqrt(np.diagonal(cov, axis1=-2, axis2=-1)), cov=cov,
                       risk_mean=r @ wts, risk_std=np.sqrt(dr ** 2 @ wts[1:]),
                       risk_samples=None, failed=np.zeros(len(w), int), method="unscented",
                       runs=len(wts))


class WorstCase(eqx.Module):
    """The result of `worst_case`, per window.

    - `values` `(W, P)`: the worst parameter values found (SI, `names` order);
    - `risk` `(W,)`: their risk; `history` `(W, steps + 1, starts)` the risk of every start at
      every iteration; `starts` `(starts, P)` the starting values (the first is the nominal).
    """

    windows: Int[np.ndarray, " windows"]
    values: Float[np.ndarray, "windows params"]
    risk: Float[np.ndarray, " windows"]
    history: Float[np.ndarray, "windows steps starts"]
    starts: Float[np.ndarray, "starts params"]
    names: tuple[str, ...] = eqx.field(static=True)


@eqx.filter_jit
def _ascent(protocol, names, risk, w, mid, half, u0, learning_rate, steps, solve):
    optimiser = optax.adam(learning_rate)
    def objective(u, window):
        p = protocol.params.with_values(names, mid + half * u)
        r = risk(protocol.simulate_window(p, window, solve=solve, throw=False), p)
        return r, r

    def climb(u, window):
        state = optimiser.init(u)

        def step(carry, _):
            u, state, best_r, best_u = carry
            g, r = jax.jacfwd(objective, has_aux=True)(u, window)
            ok = jnp.isfinite(r) & jnp.all(jnp.isfinite(g))
            better = ok & (r > best_r)
            best_r, best_u = jnp.where(better, r, best_r), jnp.where(better, u, best_u)
            upd, new_state = optimiser.update(-jnp.where(ok, g, 0.0), state, u)
            new_u = jnp.clip(jnp.asarray(optax.apply_updates(u, upd)), -1.0, 1.0)  # projection
            # a failed solve: stay, with the optimiser's state as it was, and halve the step
            # by shrinking the update towards the last good point (next iteration)
            u = jnp.where(ok, new_u, u + 0.5 * (best_u - u))
            state = jax.tree.map(lambda a, b: jnp.where(ok, a, b), new_state, state)
            return (u, state, best_r, best_u), r

        init = (u, state, jnp.array(-jnp.inf, u.dtype), u)
        (u, _, best_r, best_u), hist = jax.lax.scan(step, init, None, length=steps)
        r_end = objective(u, window)[0]
        better = jnp.isfinite(r_end) & (r_end > best_r)
        return (jnp.where(better, r_end, best_r), jnp.where(better, u, best_u),
                jnp.concatenate([hist, r_end[None]]))

    def window(wi):
        r, u, hist = jax.vmap(climb, in_axes=(0, None))(u0, wi)
        k = jnp.nanargmax(r)
        return r[k], mid + half * u[k], hist.T

    return jax.vmap(window)(w)


def worst_case(protocol: Protocol, box: Uniform, risk, *, windows=None, starts: int = 8,
               steps: int = 25, learning_rate: float = 0.1, key: Key | None = None,
               seed: int = 1, solve: SolveConfig | None = None, **legacy) -> WorstCase:
    """Maximise `risk` over the box `box.bounds()` by projected gradient ascent.

    In box coordinates u in [-1, 1]^P (theta = mid + half-width u), `steps` Adam steps with
    `learning_rate` [1/step in u] on the forward-mode gradient, each followed by the projection
    (clipping) onto the box, from the nominal values and from `starts - 1` uniform random points
    drawn with `key` (default `jax.random.key(seed)`; give a key independent of any Monte Carlo
    the result is compared with); the nominal start is projected onto the box if it lies
    outside. The best risk seen along every path is kept; after a step whose solve failed the
    path steps back halfway towards its best point, the optimiser's state unchanged.
    """
    solve = solve_config(solve, "worst_case", legacy)
    if not isinstance(box, Uniform):
        raise TypeError("worst_case searches the box of a Uniform distribution")
    if starts < 1 or steps < 1:
        raise InputError(f"worst_case needs starts >= 1 and steps >= 1, got {starts}, {steps}")
    w = protocol.windows(windows)
    lo, hi = box.bounds()
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    protocol.check(box)
    key = jax.random.key(seed) if key is None else key
    u_nom = jnp.clip((protocol.params.values(box.names) - mid) / half, -1.0, 1.0)
    u0 = jnp.concatenate([u_nom[None], jax.random.uniform(key, (starts - 1, mid.shape[0]),
                                                          mid.dtype, -1.0, 1.0)])
    r, values, hist = _ascent(protocol, box.names, risk, jnp.asarray(w), mid, half, u0,
                              jnp.asarray(learning_rate, mid.dtype), steps, _forward(solve))
    return WorstCase(windows=w, values=np.asarray(values), risk=np.asarray(r),
                     history=np.asarray(hist), starts=np.asarray(mid + half * u0),
                     names=box.names)
