"""Recorded runs as arrays (`Experiment`), their prediction by simulation from the start (output
error, the recorded inputs replayed), the signals' scales, and MATLAB `compare`'s fit %."""

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from .._types import AnyArray, ArrayLike, Bool, Float, FloatLike
from ..model import (
    TractorSemitrailer,
    TruckParams,
    output_names,
    point_acceleration_offset,
    straight_running,
)
from ..sim import (
    InputReplay,
    Resumed,
    Sampled,
    Scenario,
    SolveConfig,
    SteerWithSpeedControl,
    simulate,
)
from ..sim._config import solve_config


class Experiment(eqx.Module):
    """One run as arrays: `t` `(T,)` [s], `u` `(T, 3)` the inputs (delta_f [rad], kappa_left,
    kappa_right [-]; with `speed_controlled` the columns are delta_f, v_target [m/s], unused),
    `y` `(T, m)` the measured signals `measured` (SI units, 0 where masked), `mask` `(T, m)`,
    `v0` [m/s] the initial speed; `noise` `(m,)` the recording's noise standard deviation of
    each signal (SI; NaN where it gives none), `sensors` `(m, 3)` [m] where each signal's
    sensor sits (body frame of its unit from the unit's CoG, see `io.RECORDING_DOC`), and
    `sensed` the signals with a sensor position (the others are measured at the CoG)."""

    t: Float[AnyArray, " time"]
    u: Float[AnyArray, "time 3"]
    y: Float[AnyArray, "time signals"]
    mask: Bool[AnyArray, "time signals"]
    v0: Float[AnyArray, ""]
    measured: tuple[str, ...] = eqx.field(static=True)
    speed_controlled: bool = eqx.field(static=True)
    name: str = eqx.field(static=True, default="run")
    noise: Float[AnyArray, " signals"] | None = None
    sensors: Float[AnyArray, "signals 3"] | None = None
    sensed: tuple[str, ...] = eqx.field(static=True, default=())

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
            raise InputError(f"recording {rec.name!r}: the initial speed is unknown: measure vx "
                             f"at t[0], or give meta['v0'] [m/s]")
        dtype = jnp.result_type(float)
        given = rec.meta.get("noise", {})
        noise = [float(given.get(n, np.nan)) for n in rec.measured]
        sensors = [rec.sensors.get(n, (0.0, 0.0, 0.0)) for n in rec.measured]
        return cls(t=jnp.asarray(rec.t, dtype), u=jnp.asarray(u, dtype),
                   y=jnp.asarray(np.nan_to_num(y), dtype), mask=jnp.asarray(np.isfinite(y)),
                   v0=jnp.asarray(v0, dtype), measured=rec.measured,
                   speed_controlled=rec.speed_controlled, name=rec.name,
                   noise=jnp.asarray(noise, dtype), sensors=jnp.asarray(sensors, dtype),
                   sensed=tuple(n for n in rec.measured if n in rec.sensors))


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


def initial_state(params: TruckParams, exp: Experiment) -> Float[AnyArray, " y"]:
    """y(t0) `(n_x + n_z,)`: straight running at the run's initial speed, and the driver's
    initial state (the shooting node of a run's first segment)."""
    x0 = straight_running(params, exp.v0)
    return jnp.concatenate([x0, _driver(exp).init(x0, params)])


def _simulate_from(model, params, exp: Experiment, ts, y0, solve: SolveConfig):
    """(`(len(ts), m)` the signals `exp.measured`, y at ts[-1]) of a simulation from y0 at
    ts[0] (traceable; ts may repeat its last value, as padding)."""
    n = len(model.state_names(params))
    ctrl = Resumed(_driver(exp), y0[n:])
    sc = Scenario(name="recording", duration=1.0, speed=exp.v0, controller=ctrl)
    idx = _signal_index(params, model)
    need_outputs = any(idx[name][0] != "x" for name in exp.measured)
    tr = simulate(model, sc, params, solve=solve, x0=y0[:n], ts=ts, validate=False,
                  throw=False, outputs=need_outputs)
    cols = []
    for name in exp.measured:
        field, j = idx[name]
        a = tr.x if field == "x" else getattr(tr.outputs, field)
        cols.append(a.reshape(a.shape[0], -1)[:, j])
    if exp.sensed:  # accelerations at the sensors, off the CoG
        assert exp.sensors is not None
        offset = sensor_offsets(model, params, tr.x, tr.u,
                                {n: exp.sensors[exp.measured.index(n)] for n in exp.sensed})
        cols = [c + offset[n] if n in offset else c for n, c in zip(exp.measured, cols)]
    return jnp.stack(cols, axis=1), jnp.concatenate([tr.x[-1], tr.z[-1]])


def sensor_offsets(model: TractorSemitrailer, params: TruckParams, xs, us,
                   sensors: dict) -> dict[str, jax.Array]:
    """{signal: `(T,)` [m/s^2]} what the sensors of `sensors` ({`ay_t` or `ay_s`: `(3,)` [m]
    from the unit's CoG in its body frame}) add to the CoG's lateral acceleration, over the
    states `xs` `(T, n_x)` and inputs `us` `(T, 3)` (`jaxtruck.model.point_acceleration_offset`:
    exactly 0 for a sensor at the CoG)."""
    xdot = jax.vmap(lambda x, u: model.vector_field(0.0, x, u, params))(xs, us)
    out = {}
    for name, r in sensors.items():
        unit = ("ay_t", "ay_s").index(name)
        da = jax.vmap(lambda x, xd: point_acceleration_offset(x, xd, unit, r))(xs, xdot)
        out[name] = da[:, 1]
    return out


_jitted_offsets = eqx.filter_jit(sensor_offsets)


def predict(model: TractorSemitrailer, params: TruckParams, exp: Experiment, *,
            solve: SolveConfig | None = None, **legacy) -> Float[AnyArray, "time signals"]:
    """`(T, m)` the predicted signals `exp.measured` of one run, simulated from its start
    (output error; traceable). `solve`: a `SolveConfig`."""
    solve = solve_config(solve, "predict", legacy)
    return _simulate_from(model, params, exp, exp.t, initial_state(params, exp), solve)[0]


def signal_scales(experiments: Sequence[Experiment]) -> dict[str, float]:
    """{signal: its spread}: the standard deviation of its measured samples over every run
    (a floor of 1e-9 of the signal's RMS, and 1 for a signal that is identically 0). The
    fit weights by the noise level instead (`noise_levels`): the spread over runs of
    different speeds says how the runs differ, not how precise the signal is."""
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


def fit_percent(y: FloatLike, yhat: FloatLike, mask: ArrayLike) -> Float[np.ndarray, " signals"]:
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


def predictions(model: TractorSemitrailer, params: TruckParams,
                experiments: Sequence[Experiment], *, solve: SolveConfig | None = None,
                **legacy) -> list[np.ndarray]:
    """`[(T, m)]` the predicted signals of every run (one compiled function for all)."""
    solve = solve_config(solve, "predictions", legacy)
    return [np.asarray(y) for y in _predictions(model, params, tuple(experiments), solve)]


@eqx.filter_jit
def _predictions(model, params, experiments, solve):
    return [predict(model, params, e, solve=solve) for e in experiments]


def fits(model: TractorSemitrailer, params: TruckParams, experiments: Sequence[Experiment], *,
         solve: SolveConfig | None = None, **legacy) -> dict:
    """{run: {signal: fit %}} of `params` on `experiments` (e.g. held-out runs)."""
    solve = solve_config(solve, "fits", legacy)
    return {e.name: dict(zip(e.measured, fit_percent(e.y, yhat, e.mask).tolist()))
            for e, yhat in zip(experiments, predictions(model, params, experiments,
                                                        solve=solve))}
