"""`simulate`: the one place where model, controller and scenario are composed into a Diffrax
solve, and the `Trajectory` it returns."""

import functools
from typing import Any

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from .._types import (
    AnyArray,
    Bool,
    Float,
    FloatLike,
    Inputs,
    Int,
    RealScalar,
    State,
    StateLike,
)
from ..model import (
    INPUT_NAMES,
    SL_ANGLES,
    SL_POS,
    Outputs,
    TractorSemitrailer,
    TruckParams,
    TruckState,
    _kinematics as kin,
    output_names,
)
from ._config import SolveConfig
from ._controllers import AbstractController
from ._paths import Path
from ._regime import RegimeExits, exits_from_flags, regime_exits
from ._scenario import Scenario
from ._solvers import rk4_scan


class PathOutputs(eqx.Module):
    """Outputs relative to the reference path, at the saved times (closed-loop scenarios).

    - `s`: arc length of the tractor CoG along the path [m];
    - `lateral`: signed lateral deviation of the (tractor, trailer) CoG from the path [m],
      positive to the left;
    - `lane_margin`: distance of the outermost outline corner of (tractor, trailer) to the lane
      edge [m] (the lane is the path +- lane_width / 2); < 0 is a lane departure.
    """

    s: Float[AnyArray, "*time"]
    lateral: Float[AnyArray, "*time 2"]
    lane_margin: Float[AnyArray, "*time 2"]


def path_outputs(path: Path, x: State, params: TruckParams) -> PathOutputs:
    """`PathOutputs` of one flat state."""
    yaw = x[SL_ANGLES][2::3]
    x_G = jnp.stack([params.tractor.x_G, params.trailer.x_G])
    hx, hy = kin.hitch_position(x[SL_POS], yaw, x_G)
    corners = [kin.outline_corners(hx, hy, yaw[b], unit.x_front, unit.x_rear, unit.width)
               for b, unit in enumerate((params.tractor, params.trailer))]
    # the two CoGs and the eight corners in one projection (one traced search, not four)
    px = jnp.concatenate([x[SL_POS][0::2], corners[0][0], corners[1][0]])
    py = jnp.concatenate([x[SL_POS][1::2], corners[0][1], corners[1][1]])
    s, off = jax.vmap(path.project)(px, py)
    margins = path.lane_width / 2 - jnp.max(jnp.abs(off[2:].reshape(2, 4)), axis=-1)
    return PathOutputs(s=s[0], lateral=off[:2], lane_margin=margins)


class Trajectory(eqx.Module):
    """A simulated run. Arrays have a leading time axis (and any batch axes in front of it
    under `vmap`).

    - `t` [s], `x` the flat states (`state_names`), `z` the controller states, `u` the inputs
      `(delta_f, kappa_left, kappa_right)` (sampled at the save times, 100 Hz by default, and
      replayable with `InputReplay(t, u, u_rate)`), `u_rate` their time derivatives (`None`
      with `outputs=False`), `outputs` an `Outputs` of arrays over time and
      `path` the `PathOutputs` of a closed-loop scenario (both `None` when
      `simulate(..., outputs=False)`, `path` also for scenarios without a path);
    - `result` the Diffrax `RESULTS` of the solve, `num_steps`, `num_accepted_steps`,
      `num_rejected_steps` the solver statistics;
    - `regime`: the `RegimeExits` recorded by a fixed-step solve without outputs that saves
      every step (`None` otherwise, and with `scan_stages` or the scalar form); `exits`
      reads it, or the outputs. It is what the solve saw: edit `x` and it is not updated.
    """

    t: Float[AnyArray, "*batch time"]
    x: Float[AnyArray, "*batch time states"]
    z: Float[AnyArray, "*batch time controller"]
    u: Float[AnyArray, "*batch time 3"]
    u_rate: Float[AnyArray, "*batch time 3"] | None
    outputs: Outputs | None
    path: PathOutputs | None
    result: dfx.RESULTS
    num_steps: Int[AnyArray, "*batch"]
    num_accepted_steps: Int[AnyArray, "*batch"]
    num_rejected_steps: Int[AnyArray, "*batch"]
    state_names: tuple[str, ...] = eqx.field(static=True)
    regime: RegimeExits | None = None

    @property
    def success(self) -> Bool[AnyArray, "*batch"]:
        """True where the solve succeeded and every saved state is finite."""
        ok = self.result == dfx.RESULTS.successful
        return ok & jnp.all(jnp.isfinite(self.x), axis=(-2, -1))

    @property
    def exits(self):
        """Where the run left the model's regime (a `RegimeExits`: first wheel lift-off per
        station, low speed, reversing [s]), from its outputs or what a fixed-step solve
        recorded (`regime`); None without either (then `regime_exits(traj, params)`)."""
        if self.outputs is None:
            return self.regime
        return regime_exits(self, None)  # from the outputs, which need no parameters

    def named(self) -> TruckState:
        """The states as a `TruckState` (arrays over time)."""
        return TruckState.unravel(self.x)

    def state(self, name: str) -> Float[AnyArray, "*batch time"]:
        """The time series of the state called `name`."""
        return self.x[..., self.state_names.index(name)]


class ClosedLoop(eqx.Module):
    """The composed system of `model` and `controller`: the state y = (x, z) of the vehicle's
    flat state x (n entries) and the controller state z. `simulate` integrates `field`; the
    sensitivity equations use `implicit_form` and `residual`, the paper's implicit form
    F(y, y') = (M(x, u) x' - f(x, u), z' - g(t, x, z)) with u = u(t, x, z)."""

    model: TractorSemitrailer
    controller: AbstractController
    n: int = eqx.field(static=True)

    def initial(self, x0: State, params: TruckParams) -> Float[AnyArray, " y"]:
        """y(0) = (x0, the controller's initial state)."""
        return jnp.concatenate([x0, self.controller.init(x0, params)])

    def inputs(self, t: RealScalar, y: Float[AnyArray, " y"], params: TruckParams) -> Inputs:
        """u(t, x, z) `(delta_f, kappa_left, kappa_right)`."""
        return self.controller(t, y[:self.n], y[self.n:], params)[0]

    def field(self, t: RealScalar, y: Float[AnyArray, " y"], params: TruckParams
              ) -> Float[AnyArray, " y"]:
        """y' of the composed system."""
        x, z = y[:self.n], y[self.n:]
        u, dz = self.controller(t, x, z, params)
        return jnp.concatenate([self.model.vector_field(t, x, u, params), dz])

    def implicit_form(self, t: RealScalar, y: Float[AnyArray, " y"], params: TruckParams
                      ) -> tuple[Float[AnyArray, "y y"], Float[AnyArray, " y"]]:
        """(M, f) with M y' = f: the model's implicit form, and z' = g(t, x, z) (identity rows)
        for the controller states; M = dF/dy'."""
        x, z = y[:self.n], y[self.n:]
        u, dz = self.controller(t, x, z, params)
        M, f = self.model.implicit_form(x, u, params)
        nz = z.shape[0]
        M = jnp.block([[M, jnp.zeros((self.n, nz), y.dtype)],
                       [jnp.zeros((nz, self.n), y.dtype), jnp.eye(nz, dtype=y.dtype)]])
        return M, jnp.concatenate([f, dz])

    def residual(self, t: RealScalar, y: Float[AnyArray, " y"], ydot: Float[AnyArray, " y"],
                 params: TruckParams) -> Float[AnyArray, " y"]:
        """F(t, y, y', p) = M y' - f: zero exactly when y' = `field(t, y, p)`."""
        M, f = self.implicit_form(t, y, params)
        return M @ ydot - f


def _fixed_steps(model, controller, field, y0, n, ts, params, solve: SolveConfig,
                 with_outputs):
    """RK4 steps in a lax.scan; ts are read on the step grid t0 + k dt0 (nearest step, clipped
    to the last), so they must lie on it. When every step is saved, the outputs (or without
    them the regime flags) are observed beside each step's first stage (with y' itself, for
    the input rates), so XLA evaluates the model once for both; they are observed at the grid
    times t0 + k dt0, which the saved ts equal to rounding. Not with `scan_stages` (the stage
    is a loop of its own), the scalar form (its vector field shares nothing with them) or
    fewer saved times than steps: then they are evaluated at the saved states after."""
    dt0, fixed_steps = solve.dt0, solve.fixed_steps
    assert dt0 is not None and fixed_steps is not None  # (SolveConfig: fixed_steps needs dt0)

    def observe(t, y):
        x, z = y[:n], y[n:]
        u = controller(t, x, z, params)[0]
        if with_outputs:  # and y' for the input rates (the step's first stage itself)
            return model.outputs(x, u, params), field(t, y, params)
        return model.regime_flags(x, u, params)

    run = functools.partial(rk4_scan, field, y0, ts[0], dt0, fixed_steps, params,
                            scan_stages=solve.scan_stages, unroll=solve.unroll)
    # saved at fewer times than the steps, the observations would cost more than they save
    apart = model.form == "scalar" or solve.scan_stages or ts.shape[-1] != fixed_steps + 1
    every, seen = (run(), None) if apart else run(observe=observe)
    k = jnp.clip(jnp.round((ts - ts[0]) / dt0), 0, fixed_steps).astype(jnp.int32)
    # (a non-finite state is reported by `Trajectory.success` and the ensemble status)
    steps = jnp.asarray(fixed_steps)
    stats = {"num_steps": steps, "num_accepted_steps": steps,
             "num_rejected_steps": jnp.zeros_like(steps)}
    return ts, every[k], jax.tree.map(lambda a: a[k], seen), dfx.RESULTS.successful, stats


@eqx.filter_jit
def _solve(model, scenario, controller, params, x0, ts, solve: SolveConfig, throw,
           with_outputs) -> tuple[Any, ...]:
    x0 = scenario.initial_state(params) if x0 is None else x0
    ts = jnp.asarray(scenario.save_times() if ts is None else ts, dtype=x0.dtype)
    n = x0.shape[0]
    system = ClosedLoop(model, controller, n)
    field = system.field

    y0 = system.initial(x0, params)
    if solve.fixed_steps is None:
        sol = dfx.diffeqsolve(
            dfx.ODETerm(field), solve.solver, t0=ts[0], t1=ts[-1], dt0=solve.dt0, y0=y0,
            args=params, saveat=dfx.SaveAt(ts=ts), stepsize_controller=solve.controller,
            max_steps=solve.max_steps, adjoint=solve.resolved_adjoint, throw=throw)
        sol_ts, ys, result, stats, seen = sol.ts, sol.ys, sol.result, sol.stats, None
        assert sol_ts is not None and ys is not None  # (saved at ts)
    else:
        sol_ts, ys, seen, result, stats = _fixed_steps(model, controller, field, y0, n, ts,
                                                       params, solve, with_outputs)
    xs, zs = ys[:, :n], ys[:, n:]
    us = jax.vmap(lambda t, x, z: controller(t, x, z, params)[0])(sol_ts, xs, zs)
    outs = path_outs = u_rate = exits = None
    if seen is not None and not with_outputs:
        lift, low = seen
        exits = exits_from_flags(sol_ts, xs, lift, low, params)
    if with_outputs:
        outs, ydot = seen if seen is not None else (jax.vmap(
            lambda x, u: model.outputs(x, u, params))(xs, us), jax.vmap(
            lambda t, y: field(t, y, params))(sol_ts, ys))

        # d u / dt along the solution (for exact Hermite replay of the inputs)
        def rate(t, y, dy):
            inputs = lambda t_, y_: controller(t_, y_[:n], y_[n:], params)[0]
            return jax.jvp(inputs, (t, y), (jnp.ones_like(t), dy))[1]

        u_rate = jax.vmap(rate)(sol_ts, ys, ydot)
        if scenario.path is not None:
            path_outs = jax.vmap(lambda x: path_outputs(scenario.path, x, params))(xs)
    return sol_ts, xs, zs, us, u_rate, outs, path_outs, exits, result, stats


def check_fixed_steps(ts: FloatLike, dt0: RealScalar, fixed_steps: int) -> None:
    """Raise `ValueError` unless the save times `ts` [s] (any leading batch axes) lie on the
    step grid ts[0] + k dt0, k = 0 ... fixed_steps, of `simulate(..., fixed_steps=...)`.
    Traced `ts` are not checked (they cannot be read while tracing)."""
    try:
        t = np.asarray(ts)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return
    # times held in float32 are off the grid by their rounding, |t| eps / 2 each (about 4e-6
    # steps at t = 5 s, dt0 = 0.05 s); capped at a quarter step, which no grid survives
    eps = np.finfo(t.dtype).eps if np.issubdtype(t.dtype, np.floating) else 0.0
    t = t.astype(float).reshape(-1, t.shape[-1])
    tol = min(0.25, max(1e-6, 4.0 * eps * (fixed_steps + 2.0 * np.abs(t).max() / dt0)))
    k = (t - t[:, :1]) / dt0
    off = np.abs(k - np.round(k)).max()
    if off > tol or k.max() > fixed_steps + tol or k.min() < -tol:
        raise InputError(
            f"simulate: with fixed_steps={fixed_steps} and dt0={dt0} s the save times ts [s] "
            f"must lie on the step grid ts[0] + k dt0, k = 0..{fixed_steps} (got times "
            f"{float(t.min()):g}..{float(t.max()):g} s, {off:.3g} steps off the grid); pass "
            "ts on that grid, e.g. ts[0] + dt0 * arange(fixed_steps + 1)")


def simulate(model: TractorSemitrailer, scenario: Scenario, params: TruckParams, *,
             solve: SolveConfig | None = None, x0: StateLike | None = None,
             controller: AbstractController | None = None, ts: FloatLike | None = None,
             throw: bool = True, validate: bool = True, outputs: bool = True,
             solver: dfx.AbstractSolver | None = None, rtol: RealScalar | None = None,
             atol: RealScalar | None = None,
             stepsize_controller: dfx.AbstractStepSizeController | None = None,
             dt0: RealScalar | None = None, max_steps: int | None = None,
             adjoint: dfx.AbstractAdjoint | None = None,
             fixed_steps: int | None = None) -> Trajectory:
    """Simulate `scenario` with `model` and `params`.

    **Arguments:**
    - `model`: a `TractorSemitrailer`.
    - `scenario`: a `Scenario` (e.g. `ramp_steer()`), giving duration, initial speed and driver.
    - `params`: a `TruckParams` (SI units). Validated here when its values are concrete.
    - `solve`: a `SolveConfig` (default `SolveConfig()`: Tsit5, rtol 1e-6, atol 1e-8).
    - `x0`: initial flat state; default `scenario.initial_state(params)`.
    - `controller`: replaces the scenario's driver.
    - `ts`: output times [s]; default `scenario.save_times()`.
    - `throw`: raise on solver failure. Under `vmap` pass `throw=False` and read
      `Trajectory.success`, so one failed sample never fails the batch.
    - `outputs`: compute the `Outputs` at every saved time (one more model evaluation per
      saved point: about as much work as the solve itself for 501 points; large ensembles that
      need only states pass `False`, and `Trajectory.outputs` is then `None`).
    - `validate`: check `params` first (skipped for traced values). `False` admits idealised
      sets that validation rejects, such as zero tyre stiffness for an energy test.
    - `solver`, `rtol`, `atol`, `stepsize_controller`, `dt0`, `max_steps`, `adjoint`,
      `fixed_steps`: shorthands for the fields of `solve` of the same names (see
      `SolveConfig`), e.g. `adjoint=diffrax.ForwardMode()` for `jax.jacfwd`. With
      `fixed_steps`, `ts` must lie on the step grid and within it (`check_fixed_steps`: an
      error when ts is concrete; traced ts are read at their nearest step).

    **Returns:** a `Trajectory`.
    """
    given = {k: v for k, v in (("solver", solver), ("rtol", rtol), ("atol", atol),
                               ("stepsize_controller", stepsize_controller), ("dt0", dt0),
                               ("max_steps", max_steps), ("adjoint", adjoint),
                               ("fixed_steps", fixed_steps)) if v is not None}
    solve = SolveConfig() if solve is None else solve
    if given:
        solve = solve.replace(**given)
    if validate:
        params.validate()
    if solve.fixed_steps is not None and solve.dt0 is not None:
        check_fixed_steps(scenario.save_times() if ts is None else ts, solve.dt0,
                          solve.fixed_steps)
    controller = scenario.controller if controller is None else controller
    t, xs, zs, us, u_rate, outs, path_outs, exits, result, stats = _solve(
        model, scenario, controller, params, x0, ts, solve, throw, outputs)
    return Trajectory(t=t, x=xs, z=zs, u=us, u_rate=u_rate, outputs=outs, path=path_outs,
                      regime=exits, result=result,
                      num_steps=stats["num_steps"],
                      num_accepted_steps=stats["num_accepted_steps"],
                      num_rejected_steps=stats["num_rejected_steps"],
                      state_names=model.state_names(params))


def trajectory_columns(traj: Trajectory, params: TruckParams) -> dict[str, np.ndarray]:
    """Every state, input and output (when computed) of a (single) trajectory as named NumPy
    columns."""
    cols = {"t": np.asarray(traj.t)}
    x = np.asarray(traj.x)
    for i, name in enumerate(traj.state_names):
        cols[name] = x[:, i]
    u = np.asarray(traj.u)
    for i, name in enumerate(INPUT_NAMES):
        cols[name] = u[:, i]
    if traj.outputs is not None:  # None after simulate(..., outputs=False)
        for field, names in output_names(params).items():
            v = np.asarray(getattr(traj.outputs, field)).reshape(len(cols["t"]), -1)
            for i, name in enumerate(names):
                cols[name] = v[:, i]
    if traj.path is not None:
        cols["s_path"] = np.asarray(traj.path.s)
        for i, unit in enumerate(("t", "s")):
            cols[f"lateral_{unit}"] = np.asarray(traj.path.lateral)[:, i]
            cols[f"lane_margin_{unit}"] = np.asarray(traj.path.lane_margin)[:, i]
    return cols


PATH_OUTPUT_UNITS = {"s_path": "m", "lateral_t": "m", "lateral_s": "m", "lane_margin_t": "m",
                     "lane_margin_s": "m"}
