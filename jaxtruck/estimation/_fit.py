"""`fit`: the prediction-error method's optimisers (Levenberg-Marquardt, L-BFGS, Adam) on a
`Problem`."""

import functools
import time
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx

from .._core import to_float
from .._errors import InputError
from ..model import TractorSemitrailer, TruckParams, straight_running
from ..sim import Scenario, SolveConfig, simulate
from ..sim._config import solve_config
from ._experiment import Experiment, _driver, fits
from ._noise import fit_caps, noise_levels
from ._problem import LM_MAX_LEARN, Problem, Segments, Transform
from ._result import FitResult, _fits, _uncertainty


@eqx.filter_jit
def _state_history(model, params, experiments, solve):
    """Per run `(T, n_y)` the states and driver states simulated from its start."""
    out = []
    for e in experiments:
        sc = Scenario(name="recording", duration=1.0, speed=e.v0, controller=_driver(e))
        tr = simulate(model, sc, params, solve=solve, x0=straight_running(params, e.v0),
                      ts=e.t, validate=False, throw=False, outputs=False)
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
        raise InputError("fit: the start parameters' simulation of a run failed (non-finite "
                         "states); the shooting nodes cannot be started from it")
    return hist, scales


# Compiled once per problem structure (shapes, names, solver settings): a second fit to data
# of the same layout (another noise seed, other start values) reuses them.
@eqx.filter_jit
def _residuals_and_jacobian(problem: Problem, w, solve):
    return problem.residuals_and_jacobian(w, solve)


@eqx.filter_jit
def _least_squares(problem: Problem, w0, solve, rtol, atol, steps):
    """At most `steps` Levenberg-Marquardt iterations (each evaluates one trial point, accepted
    or not): (w, iterations, converged, `(steps + 1,)` the loss at the start and after each
    iteration, NaN beyond the last)."""
    # the residuals with their block Jacobian as the JVP rule: Optimistix materialises the
    # Jacobian through it (one assembly per linearisation, however many unknowns)
    @jax.custom_jvp
    def residuals(w):
        return problem.residuals(w, solve)

    @residuals.defjvp
    def _(primals, tangents):
        r, J = problem.residuals_and_jacobian(primals[0], solve)
        return r, J @ tangents[0]

    fn = lambda w, _: (residuals(w), None)  # noqa: E731
    solver, opts, tags = optx.LevenbergMarquardt(rtol=rtol, atol=atol), {"jac": "fwd"}, frozenset()
    state = solver.init(fn, w0, None, opts, jax.eval_shape(residuals, w0), None, tags)
    dynamic, static = eqx.partition(state, eqx.is_array)
    history = jnp.full(steps + 1, jnp.nan, w0.dtype)

    def cond(carry):
        _, dyn, k, _ = carry
        done, result = solver.terminate(fn, None, None, opts, eqx.combine(dyn, static), tags)
        return (k <= steps) & ~done & (result == optx.RESULTS.successful)

    def body(carry):  # Optimistix's first step evaluates the start: it is iteration 0
        w, dyn, k, hist = carry
        w, st, _ = solver.step(fn, w, None, opts, eqx.combine(dyn, static), tags)
        hist = hist.at[k].set(0.5 * jnp.sum(st.f_info.residual ** 2))
        return w, eqx.partition(st, eqx.is_array)[0], k + 1, hist

    w, dynamic, k, history = jax.lax.while_loop(cond, body, (w0, dynamic, 0, history))
    done, result = solver.terminate(fn, w, None, opts, eqx.combine(dynamic, static), tags)
    return w, k - 1, done & (result == optx.RESULTS.successful), history


@functools.cache
def _optimiser(method: str, learning_rate: float) -> optax.GradientTransformation:
    """One object per setting, so that the jitted step is reused across fits."""
    return optax.lbfgs() if method == "lbfgs" else optax.adam(learning_rate)


@eqx.filter_jit
def _optax_step(problem: Problem, opt, lbfgs: bool, w, state, solve):
    loss_fn = lambda w: problem.loss(w, solve)  # noqa: E731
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
        defect_weight: float = 100.0, steps: int = 100, learning_rate=0.05,
        step_rtol: float = 1e-8, step_atol: float = 1e-10, rel_std_max: float = 0.5,
        corr_max: float = 0.99, progress: Callable[[int, float], None] | None = None,
        solve: SolveConfig | None = None, rtol: float | None = None,
        atol: float | None = None) -> FitResult:
    """Fit the parameters `free` (dotted names) of `params` (start values; the others frozen)
    to `experiments` by the prediction-error method: each signal's errors divided by its
    noise level (`noise_levels`: the recording's `noise` metadata, else estimated from the
    data).

    **Arguments:**
    - `method`: `"lm"` (Optimistix Levenberg-Marquardt, at most `steps` steps, each a trial
      point accepted or rejected, converged when the step in theta is within `step_rtol`,
      `step_atol`), `"lbfgs"` or `"adam"` (Optax, `steps` iterations, Adam at
      `learning_rate` in theta).
    - `loss`: `"output-error"` (each run simulated from its start) or `"multiple-shooting"`
      (each run cut into segments of about `segment` seconds, each simulated from its own
      node; the nodes, the full state at each segment's start, are estimated jointly with the
      parameters, started from the start parameters' simulation with measured states put in,
      and tied to the previous segment's end by defects weighted `defect_weight`).
    - `learn`: also fit the weights of the model's learned residual (`True`: `model.learned`,
      e.g. `ResidualForces`; `"tyre"`: `model.tyre`, e.g. `TyreResidual`), jointly with `free`
      (which may then be empty; to fit it after the physics, fit the physics first and pass
      its `params`). Every float array of that part is learned. A residual with at most
      `LM_MAX_LEARN` weights (e.g. `SaturationResidual`) gets one forward tangent per weight:
      LM can fit it, and the standard errors of `free` account for the weights' uncertainty.
      A larger one (an MLP) is fitted by a gradient method (`lbfgs`, `adam`), and the
      standard errors of `free` are then conditional on the fitted weights.
    - `weight_decay` [-] (with `learn`): adds 0.5 `weight_decay` ||w||^2 of the learned
      weights to the loss (as rows of the residual vector, so LM sees it too): a ridge that
      pulls the weights the data barely see towards zero (for `SaturationResidual`, a
      penalty on the curve's slope changes: where the data are sparse the curve goes on
      straight). With `weight_decay = 1e-2` a weight of 1 costs 0.005 in the loss (half the
      sum of squared scale-normalised errors); 0 (the default): no penalty.
    - `rel_std_max`, `corr_max`: the identifiability flags (see `FitResult`).
    - `progress(step, loss)` is called with every step's number and the loss after it (LM:
      for every step once the compiled solve returns).
    - `solve`: the `SolveConfig` of the predictions (ODE tolerances).
    - `rtol`, `atol`: the former names of `step_rtol`, `step_atol` (deprecated: they are not
      ODE tolerances).
    """
    step_rtol, step_atol = _step_tolerances(step_rtol, step_atol, rtol, atol)
    experiments = tuple(experiments)
    learn_attr, part, n_learn = _check_fit(model, experiments, method, loss, learn,
                                           weight_decay, segment)
    solve = solve_config(solve, "fit", {})
    problem, w0 = _problem(model, params, experiments, free, loss, segment, defect_weight,
                           learn, learn_attr, part, n_learn, weight_decay, solve)
    t0 = time.perf_counter()
    history: list[float] = []
    if method == "lm":
        w, n_steps, converged, losses = _least_squares(problem, w0, solve, float(step_rtol),
                                                       float(step_atol), int(steps))
        w, n_steps, success = jnp.asarray(w), int(n_steps), bool(converged)
        history += [float(v) for v in np.asarray(losses)[:n_steps + 1]]
        if progress is not None:
            for k, v in enumerate(history[1:], start=1):
                progress(k, v)
    else:
        w, n_steps = _optax_fit(problem, w0, method, learning_rate, steps, history, progress,
                                solve)
        success = True
    r, J = _residuals_and_jacobian(problem, w, solve)
    if method != "lm":
        history.append(0.5 * float(jnp.sum(r**2)))
        if progress is not None:
            progress(n_steps, history[-1])
    success = success and bool(np.isfinite(0.5 * float(jnp.sum(r**2))))
    seconds = time.perf_counter() - t0
    std, cov, corr, flag = _uncertainty(problem, w, r, J, rel_std_max, corr_max)
    fitted, fitted_model = problem.params(w), problem.model_at(w)
    run_fits = (_fits(problem, r) if loss == "output-error" else
                fits(fitted_model, fitted, experiments, solve=solve))
    transform = problem.transform
    caps = fit_caps(experiments, [np.asarray(s) for s in problem.scales])
    return FitResult(names=transform.names, values=np.asarray(transform.to_values(w[:problem.k])),
                     start=np.asarray(transform.start), params=fitted, std=std, covariance=cov,
                     correlation=corr, unidentifiable=flag, fit=run_fits, loss_history=history,
                     steps=n_steps, seconds=seconds, method=method, success=success,
                     loss=loss, model=fitted_model, fit_cap=caps)


def _step_tolerances(step_rtol, step_atol, rtol, atol):
    """`fit`'s optimiser tolerances, from their former names `rtol`, `atol` if given."""
    if rtol is None and atol is None:
        return step_rtol, step_atol
    import warnings

    warnings.warn("fit: rtol and atol are deprecated names of the optimiser's step "
                  "tolerances step_rtol and step_atol (ODE tolerances go in solve)",
                  DeprecationWarning, stacklevel=3)
    return (step_rtol if rtol is None else rtol), (step_atol if atol is None else atol)


def _check_fit(model, experiments, method, loss, learn, weight_decay, segment):
    """`fit`'s arguments checked: (the learned part's attribute, the part, its weight count)."""
    if method not in ("lm", "lbfgs", "adam"):
        raise InputError(f"fit: method must be 'lm', 'lbfgs' or 'adam', got {method!r}")
    if loss not in ("output-error", "multiple-shooting"):
        raise InputError(f"fit: loss must be 'output-error' or 'multiple-shooting', got "
                         f"{loss!r}")
    if not (np.isfinite(weight_decay) and weight_decay >= 0):
        raise InputError(f"fit: weight_decay must be a finite number >= 0 [-], got "
                         f"{weight_decay!r}")
    if loss == "multiple-shooting" and not segment > 0:
        raise InputError(f"fit: segment must be > 0 s, got {segment!r}")
    if not experiments:
        raise InputError("fit: no experiments")
    learn_attr = "learned" if learn is True else (learn or "learned")
    if learn_attr not in ("learned", "tyre"):
        raise InputError(f"fit: learn must be True, False or 'tyre', got {learn!r}")
    if not learn:
        return learn_attr, None, 0
    part = getattr(model, learn_attr)
    if part is None or not jax.tree_util.tree_leaves(eqx.filter(part, eqx.is_inexact_array)):
        raise InputError(f"fit: learn={learn!r} but the model has no learned residual there "
                         f"(TractorSemitrailer(learned=ResidualForces.mlp(key)), "
                         f"tyre=TyreResidual.mlp(key) or tyre=SaturationResidual.init())")
    n_learn = int(jax.flatten_util.ravel_pytree(
        eqx.filter(part, eqx.is_inexact_array))[0].shape[0])
    if method == "lm" and n_learn > LM_MAX_LEARN:
        raise InputError(f"fit: method 'lm' with learn={learn!r} needs a residual of at most "
                         f"{LM_MAX_LEARN} weights (one forward tangent each); this one has "
                         f"{n_learn}: use method 'lbfgs' or 'adam'")
    return learn_attr, part, n_learn


def _problem(model, params, experiments, free, loss, segment, defect_weight, learn,
             learn_attr, part, n_learn, weight_decay, solve):
    """The `Problem` of a fit and its start unknowns w0."""
    transform = (Transform.around(params, free) if free or not learn else
                 Transform((), jnp.zeros(0, jnp.result_type(float)), ()))
    scales = noise_levels(experiments)
    if loss == "output-error":
        runs = tuple(Segments.cut(e, None) for e in experiments)
    else:
        hist, state_scales = _shooting_nodes(model, params, experiments, solve)
        runs = tuple(Segments.cut(e, segment, h, s)
                     for e, h, s in zip(experiments, hist, state_scales))
    dtype = transform.start.dtype
    problem = Problem(model, params, transform, runs,
                      tuple(jnp.asarray(s, dtype) for s in scales), float(defect_weight),
                      n_learn, learn_attr, float(weight_decay))
    w0 = jnp.zeros(problem.n_unknowns, dtype)
    if n_learn:
        w0 = w0.at[problem.k:problem.k + n_learn].set(jax.flatten_util.ravel_pytree(
            eqx.filter(part, eqx.is_inexact_array))[0].astype(w0.dtype))
    return problem, w0


def _optax_fit(problem, w0, method, learning_rate, steps, history, progress, solve
               ) -> tuple[jax.Array, int]:
    """L-BFGS or Adam steps from w0: (w, steps). Each step evaluates the loss where it starts,
    appended to `history` (the caller appends the loss at the end)."""
    opt = _optimiser(method, float(learning_rate))
    w, state = w0, opt.init(w0)
    n_steps = 0
    for n_steps in range(1, steps + 1):
        w, state, value = _optax_step(problem, opt, method == "lbfgs", w, state, solve)
        history.append(to_float(value))
        if progress is not None and n_steps > 1:
            progress(n_steps - 1, history[-1])
        if len(history) > 1 and abs(history[-2] - history[-1]) <= 1e-14 * history[0]:
            break
    return jnp.asarray(w), n_steps
