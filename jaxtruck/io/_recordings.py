"""Recordings (measured data): one run of the vehicle as a CSV or an npz file, read with
one-line errors that name the file and the column, and written atomically."""

import dataclasses
import functools
import json
import os
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..model import (
    INPUT_NAMES,
    INPUT_UNITS,
    OUTPUT_UNITS,
    TruckParams,
    output_names,
    state_names,
    state_units,
)
from ._checks import RecordingError, check_meta, check_values
from ._files import atomic_write, save_npz


RECORDING_DOC = """A recording: one run of the vehicle, as a CSV or an npz file.

- Columns by name: `t` [s] (strictly increasing, finite), the inputs, and any subset of the
  measurable signals (`recording_units()` lists every name with its unit: the states, e.g. `vx`,
  `yaw_rate_t`, `roll_s`, `x_t`, and the outputs, e.g. `ay_t`, `articulation`, `LTR_s`).
- Inputs: either `delta_f` [rad], `kappa_left` [-] and `kappa_right` [-] (drive slip), or
  `delta_f` and a speed profile `v_target` [m/s] (which the PI slip controller tracks). Inputs
  may not be missing.
- Missing measurements: NaN (an empty CSV field or `nan`); they are masked out of any loss.
  An infinite value is an error, in any column.
- Metadata (JSON, round-tripped by both formats): `v0` [m/s] the initial speed, `noise`
  {signal: white-noise standard deviation, SI}, `sensors` {`ay_t` or `ay_s`: {"x", "y", "z"}
  [m]} where the accelerometer sits, from that unit's CoG in its body frame (x forward, y
  left, z up, rolling and pitching with the unit; default: at the CoG), and any other keys
  (kept as they are).
- CSV: a header of `name [unit]` fields (e.g. `t [s],delta_f [rad],vx [m/s]`), then one row
  per sample; lines starting with `#` are comments, and a comment `# metadata: {...}` holds
  the metadata as one line of JSON. npz: one array per name and a JSON `metadata` entry whose
  `units` maps every name to its unit (`save_recording` writes both).
- Units must be the SI units of `recording_units()`; a wrong unit is an error, not a
  conversion. A column far outside its plausible range (`PLAUSIBLE`: e.g. |roll| <= 0.5 rad,
  |delta_f| <= 1 rad, vx <= 50 m/s, a median sample interval of 0.1 ms to 1 s) warns with the
  unit it is likely in.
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

@dataclasses.dataclass(frozen=True)
class Recording:
    """One run: `t` `(T,)` [s] and `columns` {name: `(T,)` array} (inputs and measurements, SI
    units, NaN where a measurement is missing); `name` (the file's stem), `meta` (JSON data:
    `v0`, `noise`, `sensors` as `RECORDING_DOC` describes them, and free keys; kept as JSON
    reads it back, so tuples become lists) and `source` (the file it was read from, which
    the messages name)."""

    t: np.ndarray
    columns: dict
    name: str = "run"
    meta: dict = dataclasses.field(default_factory=dict)
    source: str | None = dataclasses.field(default=None, compare=False)

    def __post_init__(self):
        where = self.source or f"recording {self.name!r}"
        try:
            t = np.asarray(self.t, float)
        except (TypeError, ValueError):
            raise RecordingError(f"{where}: t [s] is not numeric") from None
        if t.ndim != 1 or t.size < 2:
            raise RecordingError(f"{where}: t [s] needs at least 2 samples, got {t.size}")
        if not np.all(np.isfinite(t)):
            raise RecordingError(f"{where}: t [s] has missing or non-finite samples")
        if not np.all(np.diff(t) > 0):
            k = int(np.argmax(np.diff(t) <= 0))
            raise RecordingError(f"{where}: t [s] must increase strictly; it does not after "
                                 f"sample {k} (t = {t[k]:g} s)")
        cols = _checked_columns(where, t, self.columns)
        if "delta_f" not in cols or not ({"kappa_left", "kappa_right"} <= set(cols)
                                         or "v_target" in cols):
            raise RecordingError(f"{where}: inputs missing: needs delta_f [rad] and either "
                                 f"kappa_left, kappa_right [-] or v_target [m/s]")
        check_values(where, t, cols, recording_units(), INPUT_COLUMNS)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "columns", cols)
        if not self.measured:
            raise RecordingError(f"{where}: no measured signal (only inputs)")
        object.__setattr__(self, "meta", check_meta(where, self.meta, self.measured))

    @property
    def measured(self) -> tuple[str, ...]:
        """The measured signals' names (every column but `t` and the inputs)."""
        return tuple(n for n in self.columns if n not in INPUT_COLUMNS)

    @property
    def speed_controlled(self) -> bool:
        """True when the inputs are steering and a target speed (`v_target`)."""
        return "v_target" in self.columns and not {"kappa_left", "kappa_right"} <= set(
            self.columns)

    @property
    def sensors(self) -> dict[str, tuple[float, float, float]]:
        """{signal: (x, y, z) [m]} the sensor positions of `meta["sensors"]` (body frame of the
        signal's unit, from its CoG); a signal not named there is measured at the CoG."""
        return {k: (v["x"], v["y"], v["z"]) for k, v in self.meta.get("sensors", {}).items()}


def _checked_columns(where: str, t: np.ndarray, columns: dict) -> dict:
    units = recording_units()
    cols = {}
    for name, v in columns.items():
        if name == "t":
            continue
        if name not in units:
            raise RecordingError(f"{where}: unknown column {name!r}; known: "
                                 f"{', '.join(units)}")
        try:
            v = np.asarray(v, float)
        except (TypeError, ValueError):
            raise RecordingError(f"{where}: column {name} [{units[name]}] is not numeric")\
                from None
        if v.shape != t.shape:
            raise RecordingError(f"{where}: column {name} has {v.size} samples"
                                 + (f" in {v.ndim} dimensions" if v.ndim != 1 else "")
                                 + f", t has {t.size}")
        cols[name] = v
    return cols


_NOT_NPZ = "not an npz archive (truncated or not a zip file)"


def _read_csv(path: Path) -> Recording:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise RecordingError(f"{path}: not a CSV text file (not UTF-8 text)") from None
    meta, lines = {}, []
    for k, ln in enumerate(text.splitlines(), start=1):
        if ln.startswith("#"):
            meta = _csv_comment_meta(path, k, ln, meta)
        elif ln.strip():
            lines.append((k, ln))
    if not lines:
        raise RecordingError(f"{path}: empty file (no header)")
    names = _csv_header(path, lines[0][1])
    units = recording_units()
    rows = []
    for k, ln in lines[1:]:
        fields = ln.split(",")
        if len(fields) != len(names):
            raise RecordingError(f"{path}: line {k} (data row {len(rows) + 1}) has "
                                 f"{len(fields)} fields, the header {len(names)}")
        row = []
        for name, f in zip(names, fields):
            try:
                row.append(float(f) if f.strip() else np.nan)
            except ValueError:
                raise RecordingError(f"{path}: line {k}, column {name} [{units[name]}]: "
                                     f"{f.strip()!r} is not a number") from None
        rows.append(row)
    if not rows:
        raise RecordingError(f"{path}: no data rows")
    data = np.array(rows)
    cols = {n: data[:, i] for i, n in enumerate(names)}
    return Recording(t=cols.pop("t"), columns=cols, name=path.stem, meta=meta,
                     source=str(path))


def _csv_comment_meta(path: Path, k: int, line: str, meta: dict) -> dict:
    """The metadata of a comment line: `# metadata: {...}`, or the JSON after the name in
    the first line that earlier versions wrote (`# jaxtruck recording NAME: {...}`)."""
    body = line[1:].strip()
    if body.startswith("metadata:"):
        text = body[len("metadata:"):]
    elif body.startswith("jaxtruck recording ") and ": {" in body and not meta:
        text = body[body.index(": {") + 1:]
    else:
        return meta
    try:
        out = json.loads(text)
    except ValueError as e:
        raise RecordingError(f"{path}: line {k}: the metadata comment is not JSON "
                             f"({getattr(e, 'msg', e)})") from None
    if not isinstance(out, dict):
        raise RecordingError(f"{path}: line {k}: the metadata comment is not a JSON object")
    return out


def _csv_header(path: Path, line: str) -> list[str]:
    units = recording_units()
    names = []
    for h in (h.strip() for h in line.split(",")):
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
        dup = next(n for n in names if names.count(n) > 1)
        raise RecordingError(f"{path}: column {dup} appears twice in the header")
    if "t" not in names:
        raise RecordingError(f"{path}: no time column 't [s]'")
    return names


def _npz_arrays(path: Path) -> dict[str, np.ndarray]:
    """Every entry of an npz file (never unpickling), or a one-line error."""
    with path.open("rb") as fh:
        magic = fh.read(4)
    if magic[:2] != b"PK":
        raise RecordingError(f"{path}: {_NOT_NPZ}")
    try:
        with np.load(path, allow_pickle=False) as f:
            return {k: np.asarray(f[k]) for k in f.files}
    except ValueError as e:
        if "pickle" in str(e):
            raise RecordingError(f"{path}: an entry holds Python objects (pickled data), "
                                 f"which jaxtruck never loads: store numeric arrays and the "
                                 f"metadata as a JSON string") from None
        raise RecordingError(f"{path}: {_NOT_NPZ}: " + str(e).replace("\n", " ")) from None
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, KeyError) as e:
        raise RecordingError(f"{path}: {_NOT_NPZ}: " + str(e).replace("\n", " ")) from None


def _read_npz(path: Path) -> Recording:
    arrays = _npz_arrays(path)
    if "metadata" not in arrays:
        raise RecordingError(f"{path}: no 'metadata' entry (JSON with the units of every "
                             f"column)")
    try:
        meta = json.loads(str(arrays.pop("metadata")))
    except ValueError as e:
        raise RecordingError(f"{path}: the metadata entry is not JSON "
                             f"({getattr(e, 'msg', e)})") from None
    if not isinstance(meta, dict):
        raise RecordingError(f"{path}: the metadata entry is not a JSON object")
    given = meta.get("units", {})
    given = given if isinstance(given, dict) else {}
    units = recording_units()
    for name in arrays:
        if name not in units:
            raise RecordingError(f"{path}: unknown column {name!r}; known: {', '.join(units)}")
        if given.get(name) != units[name]:
            raise RecordingError(f"{path}: column {name} has unit [{given.get(name)}], "
                                 f"expected [{units[name]}] (SI units only)")
    if "t" not in arrays:
        raise RecordingError(f"{path}: no time column 't'")
    return Recording(t=arrays.pop("t"), columns=arrays, name=path.stem, meta=meta,
                     source=str(path))


def load_recording(path: str | os.PathLike) -> Recording:
    """Read one recording (`.csv` or `.npz`, see `RECORDING_DOC`); any file that cannot be
    read is a `RecordingError` naming it and what is wrong."""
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
    """Write `rec` as `.csv` (17 significant digits, empty fields for NaN, the metadata as a
    `# metadata:` JSON comment) or `.npz`, atomically; either reads back equal, metadata
    included."""
    path = Path(path)
    units = recording_units()
    names = ["t", *rec.columns]
    cols = [rec.t, *rec.columns.values()]
    if path.suffix == ".npz":
        return save_npz(path, dict(zip(names, cols)),
                        {**rec.meta, "units": {n: units[n] for n in names}})
    if path.suffix != ".csv":
        raise RecordingError(f"{path}: a recording is written as .csv or .npz")
    lines = [f"# jaxtruck recording {rec.name}"]
    if rec.meta:
        lines.append("# metadata: " + json.dumps(rec.meta, sort_keys=True))
    lines.append(",".join(f"{n} [{units[n]}]" for n in names))
    data = np.stack(cols, axis=1)
    lines += [",".join("" if np.isnan(v) else f"{v:.17g}" for v in row) for row in data]
    text = "\n".join(lines) + "\n"
    return atomic_write(path, lambda fh: fh.write(text.encode()))
