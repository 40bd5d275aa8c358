"""Forward sensitivities s_i(t) = dx(t)/dp_i of a scenario, by three methods, and the importance
ranking of parameters.

- `method="jacfwd"` (the default): `jax.jacfwd` through the whole Diffrax solve with
  `diffrax.ForwardMode()`, one pass batched over the parameters (the solve's tangents: what the
  solver computed, differentiated, including its step-size control).
- `method="ode"`: the paper's method (its eq. 12, after Maly & Petzold 1996): the sensitivity
  equations of the implicit residual F(y, y', p) = 0 of the composed system (`ClosedLoop`),

      dF/dy s_i + dF/dy' s_i' + dF/dp_i = 0,

  integrated as an augmented ODE beside the states. The Jacobian products come from JVPs of F,
  dF/dy' is the mass matrix; nothing is differentiated through the solver. To keep every
  component of the augmented state of comparable size the equations are integrated for the
  scaled sensitivities |p_i| s_i (s_i where p_i = 0).
- `method="central"`: central differences of 2 P perturbed solves (one batch), step `rel_step`
  relative to each value (absolute where the value is zero), for checks.

`open_loop=True` studies the vehicle with its steering fixed; `open_loop=False` (closed loop)
lets the scenario's controllers react to the parameter change (pure pursuit and PI slip control
on the path scenarios). What "open loop" means per scenario is in `sensitivities`.

Sensitivities are reported for `signals`: every state, the load-transfer ratios and, on path
scenarios, the lateral deviations from the path. `Sensitivities.normalised` is p_i ds/dp_i, the
paper's form: the first-order change for a 100 % perturbation, in the signal's own unit, and
therefore independent of the unit the parameter is expressed in.
"""

from collections.abc import Sequence

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from .._types import AnyArray, Float
from ..model import (
    OUTPUT_UNITS,
    PAPER_PARAMETERS,
    TractorSemitrailer,
    TruckParams,
    state_units,
)
from ..sim import (
    PATH_OUTPUT_UNITS,
    ClosedLoop,
    PathFollower,
    Sampled,
    Scenario,
    SolveConfig,
    SteerWithSpeedControl,
    path_outputs,
    simulate,
)
from ..sim._config import solve_config


SOLVE = SolveConfig(rtol=1e-8, atol=1e-10)
"""The default solves of a sensitivity study (Tsit5, rtol 1e-8, atol 1e-10): tighter than
`simulate`'s, because a derivative through an adaptive solve also differentiates its step-size
control, which is negligible only at tight tolerances."""

# outputs the importance ranking reports (the path deviations only on path scenarios)
RANKED_SIGNALS = ("y_t", "y_s", "yaw_t", "yaw_s", "roll_t", "roll_s", "LTR_t", "LTR_s",
                  "lateral_t", "lateral_s")

METHODS = ("jacfwd", "ode", "central")


class Sensitivities(eqx.Module):
    """Sensitivities of the `signals` of a run to the parameters `wrt`.

    - `t` `(T,)` [s]; `signals` `(T, m)` the nominal signals, named by `names` (units `units`);
    - `values` `(P,)` the nominal parameter values (SI);
    - `raw` `(P, T, m)`: d signal / d p_i [signal unit / parameter unit];
    - `normalised` `(P, T, m)`: p_i d signal / d p_i [signal unit], zero where p_i = 0;
    - `method`, `open_loop`: how they were computed.
    """

    t: Float[AnyArray, " time"]
    signals: Float[AnyArray, "time signals"]
    values: Float[AnyArray, " params"]
    raw: Float[AnyArray, "params time signals"]
    wrt: tuple[str, ...] = eqx.field(static=True)
    names: tuple[str, ...] = eqx.field(static=True)
    units: tuple[str, ...] = eqx.field(static=True)
    method: str = eqx.field(static=True)
    open_loop: bool = eqx.field(static=True)

    @property
    def normalised(self) -> Float[AnyArray, "params time signals"]:
        v = self.values[:, None, None]
        return jnp.where(v == 0, 0.0, v * self.raw)

    def series(self, signal: str, parameter: str, normalised: bool = True
               ) -> Float[AnyArray, " time"]:
        """The `(T,)` sensitivity of `signal` to `parameter`."""
        s = self.normalised if normalised else self.raw
        return s[self.wrt.index(parameter), :, self.names.index(signal)]

    def peak(self, normalised: bool = True) -> Float[AnyArray, "params signals"]:
        """`(P, m)` the peak over time of |sensitivity|."""
        return jnp.max(jnp.abs(self.normalised if normalised else self.raw), axis=1)

    def arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """Named NumPy arrays (the `jaxtruck sensitivity` npz layout): `t` `(T,)`, `wrt` `(P,)`,
        `values` `(P,)`, and for every signal `<name>` `(T,)` its nominal value,
        `d_<name>` `(P, T)` the raw and `n_<name>` `(P, T)` the normalised sensitivity. Every
        key after `t` gets `prefix` (to keep several studies in one file)."""
        raw, nrm, sig = (np.asarray(a) for a in (self.raw, self.normalised, self.signals))
        out = {"t": np.asarray(self.t), f"{prefix}wrt": np.array(self.wrt),
               f"{prefix}values": np.asarray(self.values)}
        for j, name in enumerate(self.names):
            out[f"{prefix}{name}"] = sig[:, j]
            out[f"{prefix}d_{name}"] = raw[:, :, j]
            out[f"{prefix}n_{name}"] = nrm[:, :, j]
        return out


# ------------------------------------------------------------------ parametrisation
def _parametrise(params: TruckParams, wrt: Sequence[str]):
    """(theta0, params_of(theta)): the values of `wrt` as a vector, and the parameter tree
    with them replaced."""
    wrt = params.checked_names(wrt, "sensitivities: wrt")
    theta0 = params.values(wrt)
    return theta0, lambda theta: params.with_values(wrt, theta)


# ------------------------------------------------------------------ the driver
def open_loop_driver(scenario: Scenario, params: TruckParams, model=None, *,
                     solve: SolveConfig | None = None, **legacy):
    """The driver of the open-loop study of a path scenario: the nominal closed-loop run's
    road-wheel angle replayed as a signal of time, and the PI slip controller holding the
    speed target that the nominal run saw, also as a signal of time. At the nominal parameters
    it reproduces the closed-loop run (to interpolation accuracy, 100 Hz cubic Hermite); under a
    parameter change the steering does not react and the speed is held to the same targets."""
    solve = solve_config(solve, "open_loop_driver", legacy)
    ctrl = scenario.controller
    if not isinstance(ctrl, PathFollower):
        raise InputError(f"scenario {scenario.name!r} has no path follower to open")
    model = TractorSemitrailer() if model is None else model
    traj = simulate(model, scenario, params, solve=solve)
    assert traj.u_rate is not None  # (simulate with outputs)
    target = jax.vmap(lambda x: ctrl.target_speed(x, params))(traj.x)
    return SteerWithSpeedControl(steer=Sampled(traj.t, traj.u[:, 0], traj.u_rate[:, 0]),
                                 target=Sampled(traj.t, target), pi=ctrl.pi)


def _signals(system: ClosedLoop, scenario: Scenario):
    """f(t, y, params) -> the `(m,)` signals (`signal_names`) of one saved point."""
    model, n = system.model, system.n

    def f(t, y, params):
        x = y[:n]
        out = model.outputs(x, system.inputs(t, y, params), params)
        parts = [x, out.LTR]
        if scenario.path is not None:
            parts.append(path_outputs(scenario.path, x, params).lateral)
        return jnp.concatenate(parts)

    return f


def signal_names(model, scenario: Scenario, params: TruckParams):
    """(names, units) of the signals a sensitivity study reports."""
    names = list(model.state_names(params)) + ["LTR_t", "LTR_s"]
    units = list(state_units(params.axles)) + [OUTPUT_UNITS["LTR"]] * 2
    if scenario.path is not None:
        names += ["lateral_t", "lateral_s"]
        units += [PATH_OUTPUT_UNITS["lateral_t"]] * 2
    return tuple(names), tuple(units)


# ------------------------------------------------------------------ the three methods
def _scale(theta0):
    """|p_i|, or 1 where p_i = 0: the size of each parameter's step or direction."""
    return jnp.where(theta0 == 0, 1.0, jnp.abs(theta0))


def _setup(model, scenario, controller, params, wrt):
    """(theta0, params_of, the composed system, its signal function)."""
    theta0, params_of = _parametrise(params, wrt)
    system = ClosedLoop(model, controller, scenario.initial_state(params).shape[0])
    return theta0, params_of, system, _signals(system, scenario)


def _runner(model, scenario, controller, params_of, sig, solve, throw):
    """theta -> the `(T, m)` signals of one solve with the parameters `params_of(theta)`."""
    def run(theta):
        p = params_of(theta)
        traj = simulate(model, scenario, p, solve=solve, controller=controller, outputs=False,
                        validate=False, throw=throw)
        y = jnp.concatenate([traj.x, traj.z], axis=1)
        return jax.vmap(lambda t, y_: sig(t, y_, p))(traj.t, y)

    return run


@eqx.filter_jit
def _jacfwd(model, scenario, controller, params, wrt, solve, throw=True):
    theta0, params_of, _, sig = _setup(model, scenario, controller, params, wrt)
    run = _runner(model, scenario, controller, params_of, sig,
                  solve.replace(adjoint=dfx.ForwardMode()), throw)
    # jacfwd, keeping the primal: one solve, its tangents batched over the parameters
    eye = jnp.eye(theta0.shape[0], dtype=theta0.dtype)
    signals, raw = jax.vmap(lambda v: jax.jvp(run, (theta0,), (v,)), out_axes=(None, 0))(eye)
    return signals, raw, theta0


@eqx.filter_jit
def _central(model, scenario, controller, params, wrt, solve, rel_step):
    theta0, params_of, _, sig = _setup(model, scenario, controller, params, wrt)
    run = _runner(model, scenario, controller, params_of, sig, solve, True)
    h = rel_step * _scale(theta0)
    step = jnp.diag(h)
    out = jax.vmap(run)(jnp.concatenate([theta0 + step, theta0 - step, theta0[None]]))
    P = theta0.shape[0]
    raw = (out[:P] - out[P:2 * P]) / (2 * h[:, None, None])
    return out[-1], raw, theta0


@eqx.filter_jit
def _ode(model, scenario, controller, params, wrt, solve):
    theta0, params_of, system, sig = _setup(model, scenario, controller, params, wrt)
    scale = _scale(theta0)
    dirs = jnp.diag(scale)  # direction i: parameter i changed by |p_i|
    y0_of = lambda theta: system.initial(scenario.initial_state(params_of(theta)),
                                         params_of(theta))
    y0, S0 = y0_of(theta0), jax.vmap(lambda d: jax.jvp(y0_of, (theta0,), (d,))[1])(dirs)

    def field(t, Y, args):
        y, S = Y
        M, f = system.implicit_form(t, y, params)
        lu = jax.scipy.linalg.lu_factor(M)  # M = dF/dy', factored once for y' and every s'
        ydot = jax.scipy.linalg.lu_solve(lu, f)
        F = lambda y_, th: system.residual(t, y_, ydot, params_of(th))
        dF = jax.vmap(lambda s, d: jax.jvp(F, (y, theta0), (s, d))[1])(S, dirs)  # (P, N)
        return ydot, -jax.scipy.linalg.lu_solve(lu, dF.T).T

    ts = jnp.asarray(scenario.save_times(), y0.dtype)
    sol = dfx.diffeqsolve(dfx.ODETerm(field), solve.solver, t0=ts[0], t1=ts[-1], dt0=None,
                          y0=(y0, S0), saveat=dfx.SaveAt(ts=ts), max_steps=solve.max_steps,
                          stepsize_controller=dfx.PIDController(rtol=solve.rtol,
                                                                atol=solve.atol),
                          adjoint=dfx.ForwardMode())
    ys, Ss = sol.ys  # pyright: ignore[reportGeneralTypeIssues] (T, N), (T, P, N)

    def point(t, y, S):
        g = lambda y_, th: sig(t, y_, params_of(th))
        return g(y, theta0), jax.vmap(lambda s, d: jax.jvp(g, (y, theta0), (s, d))[1])(S, dirs)

    signals, dsig = jax.vmap(point)(ts, ys, Ss)  # (T, m), (T, P, m)
    raw = jnp.moveaxis(dsig, 1, 0) / scale[:, None, None]
    return signals, raw, theta0


def sensitivities(scenario: Scenario, params: TruckParams,
                  wrt: Sequence[str] = PAPER_PARAMETERS, *, model=None, open_loop: bool = True,
                  method: str = "jacfwd", solve: SolveConfig | None = None,
                  rel_step: float = 1e-4, **legacy) -> Sensitivities:
    """Sensitivities of `scenario` to the parameters named `wrt` (dotted names, see
    `TruckParams.leaf_names`).

    **Arguments:**
    - `open_loop`: `True` studies the vehicle with the driver's inputs fixed; `False` lets the
      scenario's controllers react (closed loop). On `ramp-steer` (no path) the steering is open
      loop by definition and the PI controller holds 50 km/h as in the paper, for either value.
      On a path scenario the open-loop driver is `open_loop_driver` (the nominal steering
      replayed, the speed held by the PI controller to the nominal run's targets); closed loop
      is the scenario's `PathFollower` (pure pursuit and PI).
    - `method`: `"jacfwd"`, `"ode"` or `"central"` (see the module docstring).
    - `solve`: the `SolveConfig` of the solves (all methods; default `SOLVE`, rtol 1e-8 and
      atol 1e-10, tighter than `simulate`'s: a derivative through an adaptive solve also
      differentiates its step-size control, which is negligible only at tight tolerances).
      The `"ode"` method uses its solver, tolerances and step limit.
    - `rel_step`: the relative step of `"central"`.

    **Returns:** `Sensitivities`.
    """
    solve = solve_config(solve, "sensitivities", legacy, default=SOLVE)
    if method not in METHODS:
        raise InputError(f"sensitivities: method must be one of {METHODS}, got {method!r}")
    params.validate()
    wrt = tuple(wrt)
    _parametrise(params, wrt)  # name errors before any solve
    model = TractorSemitrailer() if model is None else model
    controller = scenario.controller
    if open_loop and scenario.path is not None:
        controller = open_loop_driver(scenario, params, model, solve=solve)
    if method == "jacfwd":
        signals, raw, values = _jacfwd(model, scenario, controller, params, wrt, solve)
    elif method == "central":
        signals, raw, values = _central(model, scenario, controller, params, wrt, solve,
                                        rel_step)
    else:
        signals, raw, values = _ode(model, scenario, controller, params, wrt, solve)
    names, units = signal_names(model, scenario, params)
    t = jnp.asarray(scenario.save_times(), values.dtype)
    return Sensitivities(t=t, signals=signals, values=values, raw=raw, wrt=wrt, names=names,
                         units=units, method=method, open_loop=open_loop)


# ------------------------------------------------------------------ importance ranking
class Importance(eqx.Module):
    """`peak` `(P, k)`: the peak over time of |p_i d signal / d p_i| for each parameter (rows,
    `wrt`) and ranked signal (columns, `signals`), in the signal's unit; `relative` the same
    divided by the largest parameter's peak for that signal (1 = the most important)."""

    peak: Float[AnyArray, "params signals"]
    wrt: tuple[str, ...] = eqx.field(static=True)
    signals: tuple[str, ...] = eqx.field(static=True)

    @property
    def relative(self) -> Float[AnyArray, "params signals"]:
        top = jnp.max(self.peak, axis=0, keepdims=True)
        return jnp.where(top > 0, self.peak / jnp.where(top > 0, top, 1.0), 0.0)

    def ranking(self, signal: str) -> list[tuple[str, float]]:
        """(parameter, peak) pairs for `signal`, most important first."""
        col = np.asarray(self.peak[:, self.signals.index(signal)])
        order = np.argsort(-col, kind="stable")
        return [(self.wrt[i], float(col[i])) for i in order]

    def order(self) -> list[str]:
        """Parameters by their largest relative importance over the signals."""
        score = np.asarray(jnp.max(self.relative, axis=1))
        return [self.wrt[i] for i in np.argsort(-score, kind="stable")]


def importance(sens: Sensitivities, signals: Sequence[str] | None = None) -> Importance:
    """Rank the parameters of `sens` by the peak of |p_i d signal / d p_i| for each signal of
    `signals` (default `RANKED_SIGNALS` that `sens` has). Being normalised by the value, the
    ranking does not depend on the units the parameters are expressed in."""
    signals = tuple(s for s in RANKED_SIGNALS if s in sens.names) if signals is None else \
        tuple(signals)
    for s in signals:
        if s not in sens.names:
            raise ValueError(f"importance: unknown signal {s!r}; known: {', '.join(sens.names)}")
    idx = np.array([sens.names.index(s) for s in signals])
    return Importance(peak=sens.peak()[:, idx], wrt=sens.wrt, signals=signals)
