"""The prediction-error method: fit parameters to recorded runs by gradient (the paper's
parameter identification, section IV-C), with the uncertainty of the estimate.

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
"""

import dataclasses
import time
from collections.abc import Callable, Sequence

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx

from .controllers import InputReplay, Sampled, SteerWithSpeedControl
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


def predict(model: TractorSemitrailer, params: TruckParams, exp: Experiment,
            **solve) -> jax.Array:
    """`(T, m)` the predicted signals `exp.measured` of one run, simulated from its start
    (traceable). `solve`: `simulate` keywords."""
    if exp.speed_controlled:
        ctrl = SteerWithSpeedControl(steer=Sampled(exp.t, exp.u[:, 0]),
                                     target=Sampled(exp.t, exp.u[:, 1]))
    else:
        ctrl = InputReplay(exp.t, exp.u)
    sc = Scenario(name="recording", duration=1.0, speed=exp.v0, controller=ctrl)
    x0 = straight_running(params, exp.v0)
    tr = simulate(model, sc, params, x0=x0, ts=exp.t, validate=False, throw=False, **solve)
    idx = _signal_index(params, model)
    cols = []
    for name in exp.measured:
        field, j = idx[name]
        a = tr.x if field == "x" else getattr(tr.outputs, field)
        cols.append(a.reshape(a.shape[0], -1)[:, j])
    return jnp.stack(cols, axis=1)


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


class Problem(eqx.Module):
    """The prediction-error problem: `model`, the `base` parameters (the frozen values), the
    `transform` of the free ones, the `experiments` and the signal `scales`."""

    model: TractorSemitrailer
    base: TruckParams
    transform: Transform
    experiments: tuple[Experiment, ...]
    scales: tuple[tuple[float, ...], ...] = eqx.field(static=True)  # per run, per signal

    def params(self, theta) -> TruckParams:
        return self.base.with_values(self.transform.names, self.transform.to_values(theta))

    def residuals(self, theta, **solve) -> jax.Array:
        """The flat residual vector: masked, scaled errors of every run (NaN predictions of a
        failed solve become large residuals, never NaN)."""
        p = self.params(theta)
        parts = []
        for e, s in zip(self.experiments, self.scales):
            err = (predict(self.model, p, e, **solve) - e.y) / jnp.asarray(s, e.y.dtype)
            err = jnp.where(jnp.isfinite(err), err, 1e3)
            parts.append(jnp.where(e.mask, err, 0.0).reshape(-1))
        return jnp.concatenate(parts)

    def loss(self, theta, **solve) -> jax.Array:
        r = self.residuals(theta, **solve)
        return 0.5 * jnp.sum(r**2)

    @property
    def n_data(self) -> int:
        return int(sum(np.asarray(e.mask).sum() for e in self.experiments))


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
      sigma^2 (J^T J)^-1 with sigma^2 = sum r^2 / (N - k) (r the scaled residuals, J = dr/dp);
    - `unidentifiable` `(k,)`: a standard error above `rel_std_max` (default 0.5) times the
      start value (relative to the estimate, a parameter the data cannot see can wander far
      and still look precise: trailer pitch inertia on a constant-speed sine steer went to 31x
      its true value with a 31 % "relative" error), or a correlation magnitude above
      `corr_max` (0.99) with another parameter, or J^T J singular in its direction;
    - `fit` {run: {signal: fit %}}; `loss_history` (per step); `steps`, `seconds`, `method`,
      `success`.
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

    def mean_and_covariance(self) -> tuple[np.ndarray, np.ndarray]:
        """(mean, covariance) for `distributions.MultivariateNormal(params, names, ...)`."""
        return self.values, self.covariance


def _uncertainty(problem: Problem, theta, r, J, rel_std_max, corr_max):
    """Standard errors, covariance, correlation and flags at `theta` from the residuals `r`
    and their Jacobian `J` = dr/dtheta. The analysis runs in theta (relative units, so J^T J
    is well scaled whatever the parameters' units) and is mapped to SI values with
    d values / d theta."""
    r, J = np.asarray(r), np.asarray(J)
    k = J.shape[1]
    dof = max(problem.n_data - k, 1)
    sigma2 = float(np.sum(r**2) / dof)
    w, V = np.linalg.eigh(J.T @ J)
    singular = w <= max(float(w.max()), 1e-300) * 1e-12
    inv_w = np.where(singular, 0.0, 1.0 / np.where(singular, 1.0, w))
    cov_theta = sigma2 * (V * inv_w) @ V.T
    # a direction J^T J cannot see makes the parameters it involves unidentifiable
    blind = np.any(singular[None, :] & (np.abs(V) > 0.1), axis=1)
    D = np.asarray(problem.transform.dvalues(theta))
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
    """{run: {signal: fit %}} from the scaled residuals `r` (yhat = y + r scale)."""
    out, start = {}, 0
    for e, s in zip(problem.experiments, problem.scales):
        n = e.y.size
        err = np.asarray(r[start:start + n]).reshape(e.y.shape) * np.asarray(s)
        start += n
        y = np.asarray(e.y)
        out[e.name] = dict(zip(e.measured, fit_percent(y, y + err, e.mask).tolist()))
    return out


def fit(model: TractorSemitrailer, params: TruckParams, experiments: Sequence[Experiment],
        free: Sequence[str], *, method: str = "lm", steps: int = 100, learning_rate=0.05,
        rtol: float = 1e-8, atol: float = 1e-10, rel_std_max: float = 0.5,
        corr_max: float = 0.99, progress: Callable[[int, float], None] | None = None,
        solve: dict | None = None) -> FitResult:
    """Fit the parameters `free` (dotted names) of `params` (start values; the others frozen)
    to `experiments` by the prediction-error method (output error).

    **Arguments:** `method` `"lm"` (Optimistix Levenberg-Marquardt, tolerances `rtol`, `atol`
    on the step), `"lbfgs"` or `"adam"` (Optax, `steps` iterations, Adam at `learning_rate` in
    theta); `progress(step, loss)` is called after each step (LM: once, at the end); `solve`:
    `simulate` keywords for the predictions.
    """
    if method not in ("lm", "lbfgs", "adam"):
        raise ValueError(f"fit: method must be 'lm', 'lbfgs' or 'adam', got {method!r}")
    experiments = tuple(experiments)
    if not experiments:
        raise ValueError("fit: no experiments")
    solve = {} if solve is None else dict(solve)
    transform = Transform.around(params, free)
    scales = signal_scales(experiments)
    problem = Problem(model, params, transform, experiments,
                      tuple(tuple(scales[n] for n in e.measured) for e in experiments))
    theta0 = jnp.zeros(len(transform.names), transform.start.dtype)
    # compiled once each: the residuals (reverse-mode ready) and their forward-mode Jacobian
    fwd = lambda th: problem.residuals(th, adjoint=dfx.ForwardMode(), **solve)  # noqa: E731
    residuals = eqx.filter_jit(lambda th: problem.residuals(th, **solve))
    jacobian = eqx.filter_jit(jax.jacfwd(fwd))
    t0 = time.perf_counter()
    history = [0.5 * float(jnp.sum(residuals(theta0) ** 2))]
    if method == "lm":
        sol = optx.least_squares(lambda th, _: fwd(th),
                                 optx.LevenbergMarquardt(rtol=rtol, atol=atol), theta0,
                                 options={"jac": "fwd"}, max_steps=steps, throw=False)
        theta = sol.value
        n_steps = int(sol.stats["num_steps"])
        success = bool(sol.result == optx.RESULTS.successful)
    else:
        opt = optax.lbfgs() if method == "lbfgs" else optax.adam(learning_rate)
        loss = lambda th: problem.loss(th, **solve)  # noqa: E731
        value_and_grad = (optax.value_and_grad_from_state(loss) if method == "lbfgs"
                          else lambda th, state: jax.value_and_grad(loss)(th))

        @eqx.filter_jit
        def step(theta, state):
            value, grad = value_and_grad(theta, state=state)
            if method == "lbfgs":
                updates, state = opt.update(grad, state, theta, value=value, grad=grad,
                                            value_fn=loss)
            else:
                updates, state = opt.update(grad, state, theta)
            return optax.apply_updates(theta, updates), state, value

        theta, state = theta0, opt.init(theta0)
        n_steps = 0
        for n_steps in range(1, steps + 1):
            theta, state, value = step(theta, state)
            history.append(float(value))
            if progress is not None:
                progress(n_steps, history[-1])
            if len(history) > 2 and abs(history[-2] - history[-1]) <= 1e-14 * history[0]:
                break
        success = True
    r = residuals(theta)
    history.append(0.5 * float(jnp.sum(r**2)))
    if method == "lm" and progress is not None:
        progress(n_steps, history[-1])
    success = success and bool(np.isfinite(history[-1]))
    seconds = time.perf_counter() - t0
    std, cov, corr, flag = _uncertainty(problem, theta, r, jacobian(theta), rel_std_max,
                                        corr_max)
    fitted = problem.params(theta)
    fits = _fits(problem, r)
    return FitResult(names=transform.names, values=np.asarray(transform.to_values(theta)),
                     start=np.asarray(transform.start), params=fitted, std=std, covariance=cov,
                     correlation=corr, unidentifiable=flag, fit=fits, loss_history=history,
                     steps=n_steps, seconds=seconds, method=method, success=success)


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
"""The signals a synthetic recording measures by default."""


def _window_sine(amplitude, frequency, t_start, periods, t):
    phase = 2 * np.pi * frequency * (t - t_start)
    on = (t >= t_start) & (phase <= 2 * np.pi * periods)
    return np.where(on, amplitude * np.sin(phase), 0.0)


def manoeuvre(name: str, *, speed_kmh: float = 60.0) -> Scenario:
    """A named identification manoeuvre: `ramp-steer` (delta_f 0 to 4 deg over 5 s),
    `sine-steer` (1.7 deg at 0.5 Hz for 6 s), `lane-change` (one 0.4 Hz period of 2.3 deg,
    8 s), `acceleration` (straight, target speed up 20 km/h over 6 s, 8 s), each at
    `speed_kmh` with the PI slip controller; `increasing-curve` and `overtake` (the closed-loop
    scenarios at their own speeds)."""
    from .controllers import Constant, Ramp, Sine

    v = speed_kmh / 3.6
    t = np.arange(0.0, 10.0 + 1e-9, 0.01)
    drivers = {
        "ramp-steer": (5.0, SteerWithSpeedControl(Ramp(np.radians(4.0), 5.0), Constant(v))),
        "sine-steer": (6.0, SteerWithSpeedControl(Sine(0.03, 0.5, 0.5), Constant(v))),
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
    raise ValueError(f"unknown manoeuvre {name!r}; known: ramp-steer, sine-steer, lane-change, "
                     f"acceleration, increasing-curve, overtake")


MANOEUVRES = ("ramp-steer", "sine-steer", "lane-change", "acceleration", "increasing-curve",
              "overtake")


def synthetic_recording(model: TractorSemitrailer, params: TruckParams, name: str, *,
                        key, dt: float = 0.02, measured: Sequence[str] = RECORDED,
                        noise: dict | None = None, speed_kmh: float = 60.0):
    """Simulate the manoeuvre `name` with the "true" `params` and record it: the applied
    inputs (delta_f, drive slips) sampled every `dt` [s], and the `measured` signals with white
    noise of `noise` (default `NOISE`; `{}` for none), drawn with `key`. Returns an
    `io.Recording` whose `meta` names the manoeuvre, noise levels and key."""
    from .io import Recording
    from .simulate import trajectory_columns

    noise = NOISE if noise is None else noise
    sc = manoeuvre(name, speed_kmh=speed_kmh)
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
