"""Recordings (measured data): one run of the vehicle as a CSV or an npz file, read with
one-line errors that name the file and the column, and written atomically."""

import dataclasses
import functools
import json
import os
from pathlib import Path

import numpy as np

from .._errors import InputError
from ..model import (
    INPUT_NAMES,
    INPUT_UNITS,
    OUTPUT_UNITS,
    TruckParams,
    output_names,
    state_names,
    state_units,
)
from ._files import atomic_write, save_npz


RECORDING_DOC = """A recording: one run of the vehicle, as a CSV or an npz file.

- Columns by name: `t` [s] (strictly increasing, finite), the inputs, and any subset of the
  measurable signals (`recording_units()` lists every name with its unit: the states, e.g. `vx`,
  `yaw_rate_t`, `roll_s`, `x_t`, and the outputs, e.g. `ay_t`, `articulation`, `LTR_s`).
- Inputs: either `delta_f` [rad], `kappa_left` [-] and `kappa_right` [-] (drive slip), or
  `delta_f` and a speed profile `v_target` [m/s] (which the PI slip controller tracks). Inputs
  may not be missing.
- Missing measurements: NaN (an empty CSV field or `nan`); they are masked out of any loss.
- CSV: a header of `name [unit]` fields (e.g. `t [s],delta_f [rad],vx [m/s]`), then one row
  per sample; lines starting with `#` are comments. npz: one array per name and a JSON
  `metadata` entry whose `units` maps every name to its unit (`save_recording` writes both).
- Units must be the SI units of `recording_units()`; a wrong unit is an error, not a
  conversion.
- A data set is a file (one run) or a directory of such files (one run each, in name order).
"""


def recording_units(params: TruckParams | None = None) -> dict[str, str]:
    """{name: unit} of every column a recording may hold (for the axle layout of `params`,
    default the nominal one)."""
    if params is None:
        return dict(_nominal_units())
    return _units(params)


@functools.cache
def _nominal_units() -> tuple:
    return tuple(_units(TruckParams.nominal()).items())


def _units(p: TruckParams) -> dict[str, str]:
    units = {"t": "s", **dict(zip(INPUT_NAMES, INPUT_UNITS)), "v_target": "m/s"}
    units.update(zip(state_names(p.axles), state_units(p.axles)))
    for field, names in output_names(p).items():
        units.update({n: OUTPUT_UNITS[field] for n in names})
    return units


INPUT_COLUMNS = ("delta_f", "kappa_left", "kappa_right", "v_target")


class RecordingError(InputError):
    """A recording that cannot be read: the message names the file and the column."""


@dataclasses.dataclass(frozen=True)
class Recording:
    """One run: `t` `(T,)` [s] and `columns` {name: `(T,)` array} (inputs and measurements, SI
    units, NaN where a measurement is missing); `name` (the file's stem) and `meta` (free)."""

    t: np.ndarray
    columns: dict
    name: str = "run"
    meta: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        where = f"recording {self.name!r}"
        t = np.asarray(self.t, float)
        if t.ndim != 1 or t.size < 2:
            raise RecordingError(f"{where}: t [s] needs at least 2 samples, got {t.size}")
        if not np.all(np.isfinite(t)):
            raise RecordingError(f"{where}: t [s] has missing or non-finite samples")
        if not np.all(np.diff(t) > 0):
            k = int(np.argmax(np.diff(t) <= 0))
            raise RecordingError(f"{where}: t [s] must increase strictly; it does not after "
                                 f"sample {k} (t = {t[k]:g} s)")
        units = recording_units()
        cols = {}
        for name, v in self.columns.items():
            if name == "t":
                continue
            if name not in units:
                raise RecordingError(f"{where}: unknown column {name!r}; known: "
                                     f"{', '.join(units)}")
            v = np.asarray(v, float)
            if v.shape != t.shape:
                raise RecordingError(f"{where}: column {name} has {v.size} samples, t has "
                                     f"{t.size}")
            cols[name] = v
        if "delta_f" not in cols or not ({"kappa_left", "kappa_right"} <= set(cols)
                                         or "v_target" in cols):
            raise RecordingError(f"{where}: inputs missing: needs delta_f [rad] and either "
                                 f"kappa_left, kappa_right [-] or v_target [m/s]")
        for name in INPUT_COLUMNS:
            if name in cols and not np.all(np.isfinite(cols[name])):
                raise RecordingError(f"{where}: input {name} [{units[name]}] has missing "
                                     f"samples (inputs may not be NaN)")
        if not self.measured:
            raise RecordingError(f"{where}: no measured signal (only inputs)")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "columns", cols)

    @property
    def measured(self) -> tuple[str, ...]:
        """The measured signals' names (every column but `t` and the inputs)."""
        return tuple(n for n in self.columns if n not in INPUT_COLUMNS)

    @property
    def speed_controlled(self) -> bool:
        """True when the inputs are steering and a target speed (`v_target`)."""
        return "v_target" in self.columns and not {"kappa_left", "kappa_right"} <= set(
            self.columns)


def _read_csv(path: Path) -> Recording:
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    if not lines:
        raise RecordingError(f"{path}: empty file (no header)")
    header = [h.strip() for h in lines[0].split(",")]
    units = recording_units()
    names = []
    for h in header:
        if "[" not in h or not h.endswith("]"):
            raise RecordingError(f"{path}: header field {h!r} must be 'name [unit]'")
        name, unit = h[:-1].split("[", 1)
        name, unit = name.strip(), unit.strip()
        if name not in units:
            raise RecordingError(f"{path}: unknown column {name!r}; known: {', '.join(units)}")
        if unit != units[name]:
            raise RecordingError(f"{path}: column {name} has unit [{unit}], expected "
                                 f"[{units[name]}] (SI units only)")
        names.append(name)
    if len(set(names)) != len(names):
        raise RecordingError(f"{path}: a column appears twice in the header")
    if "t" not in names:
        raise RecordingError(f"{path}: no time column 't [s]'")
    rows = []
    for k, ln in enumerate(lines[1:], start=2):
        fields = ln.split(",")
        if len(fields) != len(names):
            raise RecordingError(f"{path}: data row {k - 1} has {len(fields)} fields, the "
                                 f"header {len(names)}")
        try:
            rows.append([float(f) if f.strip() else np.nan for f in fields])
        except ValueError:
            raise RecordingError(f"{path}: data row {k - 1} has a field that is not a number")\
                from None
    if not rows:
        raise RecordingError(f"{path}: no data rows")
    data = np.array(rows)
    cols = {n: data[:, i] for i, n in enumerate(names)}
    return Recording(t=cols.pop("t"), columns=cols, name=path.stem)


def _read_npz(path: Path) -> Recording:
    with np.load(path, allow_pickle=False) as f:
        arrays = {k: np.asarray(f[k]) for k in f.files}
    if "metadata" not in arrays:
        raise RecordingError(f"{path}: no 'metadata' entry (JSON with the units of every "
                             f"column)")
    meta = json.loads(str(arrays.pop("metadata")))
    given = meta.get("units", {})
    units = recording_units()
    for name in arrays:
        if name not in units:
            raise RecordingError(f"{path}: unknown column {name!r}; known: {', '.join(units)}")
        if given.get(name) != units[name]:
            raise RecordingError(f"{path}: column {name} has unit [{given.get(name)}], "
                                 f"expected [{units[name]}] (SI units only)")
    if "t" not in arrays:
        raise RecordingError(f"{path}: no time column 't'")
    return Recording(t=arrays.pop("t"), columns=arrays, name=path.stem,
                     meta={k: v for k, v in meta.items() if k != "units"})


def load_recording(path: str | os.PathLike) -> Recording:
    """Read one recording (`.csv` or `.npz`, see `RECORDING_DOC`)."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    if path.suffix == ".csv":
        return _read_csv(path)
    if path.suffix == ".npz":
        return _read_npz(path)
    raise RecordingError(f"{path}: a recording is a .csv or an .npz file")


def load_dataset(path: str | os.PathLike) -> list[Recording]:
    """The runs of a data set: one file, or every `.csv` / `.npz` in a directory (name order)."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix in (".csv", ".npz"))
        if not files:
            raise RecordingError(f"{path}: no .csv or .npz recordings in the directory")
        return [load_recording(f) for f in files]
    return [load_recording(path)]


def save_recording(rec: Recording, path: str | os.PathLike) -> Path:
    """Write `rec` as `.csv` (17 significant digits, empty fields for NaN) or `.npz`,
    atomically."""
    path = Path(path)
    units = recording_units()
    names = ["t", *rec.columns]
    cols = [rec.t, *rec.columns.values()]
    if path.suffix == ".npz":
        return save_npz(path, dict(zip(names, cols)),
                        {**rec.meta, "units": {n: units[n] for n in names}})
    if path.suffix != ".csv":
        raise RecordingError(f"{path}: a recording is written as .csv or .npz")
    lines = [f"# jaxtruck recording {rec.name}" + (f": {json.dumps(rec.meta)}" if rec.meta
                                                   else "")]
    lines.append(",".join(f"{n} [{units[n]}]" for n in names))
    data = np.stack(cols, axis=1)
    lines += [",".join("" if np.isnan(v) else f"{v:.17g}" for v in row) for row in data]
    text = "\n".join(lines) + "\n"
    return atomic_write(path, lambda fh: fh.write(text.encode()))
