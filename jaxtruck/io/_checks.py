"""Checks of a recording's values and metadata. Plausible values of the signals in their SI
units: a value far outside them is most likely in another unit (degrees for radians, km/h for
m/s, milliseconds for seconds), and loading it warns with the likely unit; infinite values are
errors. The metadata is JSON data, its `v0`, `noise` and `sensors` checked."""

import json
import re
import warnings

import numpy as np

from .._errors import InputError


class RecordingError(InputError):
    """A recording that cannot be read: the message names the file and the column."""


SENSOR_SIGNALS = {"ay_t": "tractor", "ay_s": "trailer"}
"""The signals whose value depends on where the sensor sits on its unit (metadata `sensors`)."""

SENSOR_REACH = 20.0
"""[m] the largest plausible sensor offset from a unit's CoG (beyond: is it in mm?)."""


# (name pattern, largest plausible |value| or (low, high), SI unit, the likely unit beyond it)
PLAUSIBLE: tuple[tuple[str, float | tuple[float, float], str, str], ...] = (
    ("delta_f", 1.0, "rad", "degrees"),
    ("kappa_(left|right)", 1.0, "-", "percent"),
    ("v_target|vx", (-0.5, 50.0), "m/s", "km/h"),
    ("vy", 10.0, "m/s", "km/h"),
    ("(roll|pitch|yaw)_rate_[ts]", 2.0, "rad/s", "deg/s"),
    ("(roll|pitch)_[ts]", 0.5, "rad", "degrees"),
    ("alpha_.+", 0.5, "rad", "degrees"),
    ("articulation", 1.6, "rad", "degrees"),
    ("ay_[ts]", 15.0, "m/s^2", "ft/s^2 or cm/s^2"),
    ("LTR_[ts]", 1.5, "-", "percent"),
    ("(x|y)_[ts]|hitch_(x|y)", 1e6, "m", "mm"),
    ("Fz_.+", (-1e3, 5e5), "N", "a unit below N"),
    ("Fy_.+", 5e5, "N", "a unit below N"),
    ("lift_off_.+|low_speed", (0.0, 1.0), "-", "percent"),
)
"""The plausible range of each signal (a regular expression of its name; the yaw angles, which
accumulate over a run, have none): |delta_f| <= 1 rad, |kappa| <= 1, vx and v_target in
-0.5..50 m/s (noise about standstill included), |vy| <= 10 m/s, angular rates <= 2 rad/s,
roll and pitch <= 0.5 rad, slip angles <= 0.5 rad, |articulation| <= 1.6 rad, |ay| <= 15 m/s^2,
|LTR| <= 1.5, positions <= 1e6 m, normal loads -1e3..5e5 N, lateral forces <= 5e5 N, the
flags 0..1."""

SAMPLE_INTERVAL = (1e-4, 1.0)
"""The plausible median sample interval of `t` [s]: outside it, `t` is most likely in
milliseconds (above 1 s) or in minutes or hours (below 0.1 ms)."""


def plausible_range(name: str) -> tuple[float, float, str, str] | None:
    """(low, high, unit, the likely unit beyond) of the signal `name`, None if unbounded."""
    for pattern, bound, unit, other in PLAUSIBLE:
        if re.fullmatch(pattern, name):
            lo, hi = bound if isinstance(bound, tuple) else (-bound, bound)
            return lo, hi, unit, other
    return None


def check_values(where: str, t: np.ndarray, columns: dict, units: dict,
                 inputs: tuple[str, ...]) -> None:
    """For the `columns` {name: `(T,)`} (SI `units`) at times `t` [s] (checked finite and
    increasing): errors for non-finite `inputs` and for infinite measurements (a missing
    sample is NaN); a warning for each column outside its plausible range (`PLAUSIBLE`) and
    for a median sample interval outside `SAMPLE_INTERVAL`."""
    dt = float(np.median(np.diff(t)))
    if dt > SAMPLE_INTERVAL[1]:
        warnings.warn(f"{where}: column t: median sample interval {dt:.4g} exceeds "
                      f"{SAMPLE_INTERVAL[1]:g} s; is it in ms?", stacklevel=4)
    elif dt < SAMPLE_INTERVAL[0]:
        warnings.warn(f"{where}: column t: median sample interval {dt:.4g} is below "
                      f"{SAMPLE_INTERVAL[0]:g} s; is it in minutes or hours?", stacklevel=4)
    for name, v in columns.items():
        rng, unit = plausible_range(name), units[name]
        if name in inputs and not np.all(np.isfinite(v)):
            k = int(np.argmax(~np.isfinite(v)))
            raise RecordingError(f"{where}: input {name} [{unit}] has a missing or non-finite "
                             f"sample at t = {t[k]:g} s (inputs may not be NaN or inf)")
        if np.any(np.isinf(v)):
            k = int(np.argmax(np.isinf(v)))
            raise RecordingError(f"{where}: column {name} [{unit}] has an infinite sample at "
                             f"t = {t[k]:g} s (write a missing sample as NaN)")
        finite = v[np.isfinite(v)]
        if rng is None or finite.size == 0:
            continue
        lo, hi, unit, other = rng
        vmin, vmax = float(finite.min()), float(finite.max())
        if lo == -hi and max(-vmin, vmax) > hi:
            warnings.warn(f"{where}: column {name}: max |value| {max(-vmin, vmax):.4g} "
                          f"exceeds {hi:g} {unit}; is it in {other}?", stacklevel=4)
        elif lo != -hi and (vmax > hi or vmin < lo):
            bad, edge, word = (vmax, hi, "exceeds") if vmax > hi else (vmin, lo, "is below")
            warnings.warn(f"{where}: column {name}: {'max' if vmax > hi else 'min'} value "
                          f"{bad:.4g} {word} {edge:g} {unit}; is it in {other}?", stacklevel=4)


def _jsonable(obj):
    if isinstance(obj, np.ndarray | np.generic):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON data")


def check_meta(where: str, meta, measured: tuple[str, ...]) -> dict:
    """The metadata as JSON reads it back (`units` dropped: the file's own key), its `v0`,
    `noise` and `sensors` checked."""
    if not isinstance(meta, dict):
        raise RecordingError(f"{where}: metadata must be a JSON object, got "
                             f"{type(meta).__name__}")
    try:
        meta = json.loads(json.dumps({k: v for k, v in meta.items() if k != "units"},
                                     default=_jsonable))
    except (TypeError, ValueError) as e:
        raise RecordingError(f"{where}: metadata is not JSON data ({e})") from None
    number = lambda v: isinstance(v, int | float) and not isinstance(v, bool)  # noqa: E731
    if "v0" in meta and not (number(meta["v0"]) and np.isfinite(meta["v0"])):
        raise RecordingError(f"{where}: metadata v0 [m/s] must be a finite number, got "
                             f"{meta['v0']!r}")
    noise = meta.get("noise", {})
    if not isinstance(noise, dict) or not all(
            number(v) and np.isfinite(v) and v >= 0 for v in noise.values()):
        raise RecordingError(f"{where}: metadata noise must be {{signal: standard deviation "
                             f">= 0 in the signal's SI unit}}, got {noise!r}")
    if "sensors" in meta:
        meta["sensors"] = _check_sensors(where, meta["sensors"], measured, number)
    return meta


def _check_sensors(where, sensors, measured, number) -> dict:
    if not isinstance(sensors, dict):
        raise RecordingError(f"{where}: metadata sensors must be {{signal: {{x, y, z}} [m]}}")
    out = {}
    for name, pos in sensors.items():
        if name not in SENSOR_SIGNALS:
            raise RecordingError(f"{where}: metadata sensors: {name!r} has no sensor position "
                                 f"(only {', '.join(SENSOR_SIGNALS)} depend on it)")
        if name not in measured:
            raise RecordingError(f"{where}: metadata sensors: {name} is not measured")
        if not (isinstance(pos, dict) and set(pos) <= {"x", "y", "z"}
                and all(number(v) and np.isfinite(v) for v in pos.values())):
            raise RecordingError(f"{where}: metadata sensors {name} must be {{'x': .., 'y': .., "
                                 f"'z': ..}} finite numbers [m], got {pos!r}")
        out[name] = {c: float(pos.get(c, 0.0)) for c in "xyz"}
        reach = max(abs(v) for v in out[name].values())
        if reach > SENSOR_REACH:
            warnings.warn(f"{where}: metadata sensors {name}: offset {reach:g} m from the "
                          f"{SENSOR_SIGNALS[name]}'s CoG exceeds {SENSOR_REACH:g} m; is it in "
                          f"mm?", stacklevel=5)
    return out
