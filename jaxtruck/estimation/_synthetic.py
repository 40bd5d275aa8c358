"""Synthetic recordings of identification runs (the model as the "true" truck, white noise on
the measured signals), and the names of the free parameters (groups such as `tyres`)."""

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..io import SENSOR_SIGNALS, Recording
from ..model import TractorSemitrailer, TruckParams
from ..sim import IDENTIFICATION, Scenario, get_scenario, simulate, trajectory_columns
from ._experiment import _jitted_offsets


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


def manoeuvre(name: str, *, speed_kmh: float = 60.0) -> Scenario:
    """The identification run `name` of `IDENTIFICATION`: `ramp-steer` (delta_f 0 to 4 deg over
    5 s), `sine-steer` (1.7 deg at 0.5 Hz for 6 s), `lane-change` (one 0.4 Hz period of
    2.3 deg, 8 s), `slalom` (4 deg at 0.3 Hz for 10 s: lateral acceleration up to about
    2.9 m/s^2, the trailer rolling 2.9 deg, well below rollover), `acceleration` (straight,
    target speed up 20 km/h over 6 s, 8 s), each at `speed_kmh` with the PI slip controller;
    `increasing-curve` and `overtake` (the closed-loop scenarios at their own speeds)."""
    if name not in IDENTIFICATION:
        raise InputError(f"unknown manoeuvre {name!r}; known: {', '.join(MANOEUVRES)}")
    scenario, settings = IDENTIFICATION[name]
    if scenario in ("increasing-curve", "overtake"):
        return get_scenario(scenario, **settings)
    return get_scenario(scenario, **{**settings, "speed_kmh": speed_kmh})


MANOEUVRES = tuple(IDENTIFICATION)
"""The names of the identification runs (`IDENTIFICATION`)."""


def synthetic_recording(model: TractorSemitrailer, params: TruckParams,
                        name: str | Scenario, *, key, dt: float = 0.02,
                        measured: Sequence[str] | None = None, noise: dict | None = None,
                        speed_kmh: float = 60.0, sensors: dict | None = None):
    """Simulate the manoeuvre `name` (or any `Scenario`) with the "true" `params` and record
    it: the applied inputs (delta_f, drive slips) sampled every `dt` [s], and the `measured`
    signals (default `MEASURED[name]`, every one of `RECORDED` for a scenario) with white
    noise of `noise` (default `NOISE`; `{}` for none), drawn with `key`. `sensors`
    ({`ay_t` or `ay_s`: {"x", "y", "z"} [m]}, the recording metadata's form): the lateral
    accelerations are measured there, off the unit's CoG (default: at the CoG). Returns an
    `io.Recording` named after the manoeuvre, whose `meta` names it, the noise levels, the
    initial speed and the sensor positions."""
    noise = NOISE if noise is None else noise
    sc = name if isinstance(name, Scenario) else manoeuvre(name, speed_kmh=speed_kmh)
    name = sc.name
    measured = MEASURED.get(name, RECORDED) if measured is None else tuple(measured)
    ts = np.arange(0.0, sc.duration + 1e-9, dt)
    tr = simulate(model, sc, params, ts=ts)
    cols = trajectory_columns(tr, params)
    out = {k: cols[k] for k in ("delta_f", "kappa_left", "kappa_right")}
    sensors = dict(sensors or {})
    unknown = [k for k in sensors if k not in SENSOR_SIGNALS or k not in measured]
    if unknown:
        raise InputError(f"synthetic_recording: sensors {unknown} are not measured lateral "
                         f"accelerations ({', '.join(SENSOR_SIGNALS)} of {measured})")
    at = {k: jnp.asarray([float(p.get(c, 0.0)) for c in "xyz"]) for k, p in sensors.items()}
    cols.update({k: cols[k] + np.asarray(v) for k, v in _jitted_offsets(
        model, params, tr.x, tr.u, at).items()} if at else {})
    keys = jax.random.split(key, len(measured))
    for k, m in zip(keys, measured):
        sd = float(noise.get(m, 0.0))
        e = np.asarray(jax.random.normal(k, (len(ts),))) * sd if sd else 0.0
        out[m] = cols[m] + e
    meta = {"manoeuvre": name, "noise": {m: float(noise.get(m, 0.0)) for m in measured},
            "v0": float(cols["vx"][0]), "dt": dt, "settings": dict(sc.settings)}
    if sensors:
        meta["sensors"] = sensors
    return Recording(t=cols["t"], columns=out, name=name, meta=meta)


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
