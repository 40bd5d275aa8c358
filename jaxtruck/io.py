"""Host-side I/O: parameter files (TOML) and result files (npz without pickle), written atomically.

Parameter file layout (every value in SI units; `jaxtruck params` prints the nominal set):

    g = 9.81            # top-level scalars: g, rho, h_H, c1, c2, mu
    [tractor]           # Unit fields: m, x_G, h, Ixx, Iyy, Izz, Ixz, cdA, x_a, h_a,
                        # x_front, x_rear, width
    [trailer]
    [fifth_wheel]       # k5, c5
    [[axles]]           # one table per axle group, in order: name, unit ("tractor" or
                        # "trailer"), steered, driven, then x, b, w, k, c, k_arb, C_alpha,
                        # C_kappa, sigma

Scalars and unit fields left out take their nominal value; if `[[axles]]` is given, every group is
given in full (it defines the layout). Unknown keys are errors.
"""

import dataclasses
import functools
import json
import os
import tempfile
import tomllib
from pathlib import Path

import numpy as np

from .params import (
    UNIT_NAMES,
    AxleGroups,
    ParameterError,
    TruckParams,
    _numeric_fields,
    source_of,
)


def _fmt(v: float) -> str:
    """A float as a TOML number with 12 significant digits (round-trips any float32 value and
    every hand-written float64 value)."""
    text = f"{v:.12g}"
    return text if any(c in text for c in ".en") else text + ".0"


_AXLE_STRUCT = ("name", "unit", "steered", "driven")


def params_to_toml(params: TruckParams) -> str:
    """The parameter set as TOML text, with unit, source and meaning of every value."""
    p = params

    def line(f, v, name):
        return (f"{f.name} = {_fmt(float(v))}  # [{f.metadata['unit']}] {f.metadata['doc']}"
                f" ({source_of(name)})")

    out = ["# jaxtruck parameter set, SI units. Source of the nominal values: S the paper's",
           "# Table II, C chosen (model.md 3.3).", ""]
    out += [line(f, getattr(p, f.name), f.name) for f in _numeric_fields(p)]
    for section in ("tractor", "trailer", "fifth_wheel"):
        mod = getattr(p, section)
        out += ["", f"[{section}]"] + [line(f, getattr(mod, f.name), f"{section}.{f.name}")
                                       for f in _numeric_fields(mod)]
    a = p.axles
    for i, name in enumerate(a.names):
        out += ["", "[[axles]]", f'name = "{name}"', f'unit = "{UNIT_NAMES[a.unit[i]]}"',
                f"steered = {str(a.steered[i]).lower()}", f"driven = {str(a.driven[i]).lower()}"]
        out += [line(f, np.asarray(getattr(a, f.name))[i], f"axles.{name}.{f.name}")
                for f in _numeric_fields(a)]
    return "\n".join(out) + "\n"


def params_from_toml(text: str, *, source: str = "<string>") -> TruckParams:
    """Parse a parameter file (see the module docstring) and validate it."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"{source}: not valid TOML: {e}") from None
    p = TruckParams.nominal()
    known_top = {f.name for f in _numeric_fields(p)} | {"tractor", "trailer", "fifth_wheel",
                                                        "axles"}
    for key in data:
        if key not in known_top:
            raise ParameterError(f"{source}: unknown key {key!r}")
    for f in _numeric_fields(p):
        if f.name in data:
            p = p.set(f.name, _number(data[f.name], f.name, f.metadata["unit"], source))
    for section in ("tractor", "trailer", "fifth_wheel"):
        table = data.get(section, {})
        if not isinstance(table, dict):
            raise ParameterError(f"{source}: [{section}] must be a table")
        fields = {f.name: f for f in _numeric_fields(getattr(p, section))}
        for key, value in table.items():
            if key not in fields:
                raise ParameterError(f"{source}: unknown key {section}.{key}")
            p = p.set(f"{section}.{key}", _number(value, f"{section}.{key}",
                                                  fields[key].metadata["unit"], source))
    if "axles" in data:
        p = dataclasses.replace(p, axles=_axles_from_tables(data["axles"], source))
    return p.validate()


def _number(v, name, unit, source):
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ParameterError(f"{source}: {name} must be a number [{unit}], got {v!r}")
    return float(v)


def _axles_from_tables(tables, source) -> AxleGroups:
    if not isinstance(tables, list) or not tables:
        raise ParameterError(f"{source}: [[axles]] must be a non-empty array of tables")
    fields = {f.name: f for f in _numeric_fields(TruckParams.nominal().axles)}
    cols = {k: [] for k in (*_AXLE_STRUCT, *fields)}
    for i, t in enumerate(tables):
        where = f"{source}: axle group {i + 1} ({t.get('name', '?')})"
        for key in t:
            if key not in cols:
                raise ParameterError(f"{where}: unknown key {key!r}")
        missing = [k for k in cols if k not in t]
        if missing:
            raise ParameterError(f"{where}: missing {', '.join(missing)}")
        if t["unit"] not in UNIT_NAMES:
            raise ParameterError(f"{where}: unit must be 'tractor' or 'trailer', got {t['unit']!r}")
        for key in ("steered", "driven"):
            if not isinstance(t[key], bool):
                raise ParameterError(f"{where}: {key} must be true or false")
        cols["name"].append(str(t["name"]))
        cols["unit"].append(UNIT_NAMES.index(t["unit"]))
        cols["steered"].append(t["steered"])
        cols["driven"].append(t["driven"])
        for key, f in fields.items():
            cols[key].append(_number(t[key], f"axles.{t['name']}.{key}", f.metadata["unit"],
                                     source))
    return AxleGroups(names=tuple(cols.pop("name")), unit=tuple(cols.pop("unit")),
                      steered=tuple(cols.pop("steered")), driven=tuple(cols.pop("driven")),
                      **{k: np.asarray(v) for k, v in cols.items()})


def load_params(path: str | os.PathLike) -> TruckParams:
    """Read and validate a TOML parameter file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ParameterError(f"cannot read parameter file {path}: {e.strerror}") from None
    return params_from_toml(text, source=str(path))


def _atomic(path: str | os.PathLike, write) -> Path:
    """Write through a temporary file in the same folder, then rename: a reader never sees a
    half-written file, and an interrupted write leaves the old file (or none)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file normal permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def save_params(params: TruckParams, path: str | os.PathLike) -> Path:
    """Write the parameter set as TOML (atomically)."""
    text = params_to_toml(params).encode()
    return _atomic(path, lambda fh: fh.write(text))


def save_npz(path: str | os.PathLike, columns: dict[str, np.ndarray], metadata: dict) -> Path:
    """Write named arrays and a JSON `metadata` entry to an npz file (atomically, no pickle:
    read back with `np.load(path)` and `json.loads(str(f["metadata"]))`)."""
    arrays = {k: np.asarray(v) for k, v in columns.items()}
    if "metadata" in arrays:
        raise ValueError("'metadata' is reserved for the JSON metadata entry")
    arrays["metadata"] = np.asarray(json.dumps(metadata, indent=1, sort_keys=True))
    return _atomic(path, lambda fh: np.savez_compressed(fh, **arrays))


def save_json(path: str | os.PathLike, obj) -> Path:
    """Write `obj` as indented JSON (atomically)."""
    text = json.dumps(obj, indent=1, sort_keys=True, default=float)
    return _atomic(path, lambda fh: fh.write(text.encode()))


def save_figure(fig, path: str | os.PathLike, **kwargs) -> Path:
    """Save a matplotlib figure atomically (format from the suffix)."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    return _atomic(path, lambda fh: fig.savefig(fh, format=fmt, **kwargs))


# ------------------------------------------------------------------ recordings (measured data)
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
    from .model import OUTPUT_UNITS, output_names
    from .state import INPUT_NAMES, INPUT_UNITS, state_names, state_units

    units = {"t": "s", **dict(zip(INPUT_NAMES, INPUT_UNITS)), "v_target": "m/s"}
    units.update(zip(state_names(p.axles), state_units(p.axles)))
    for field, names in output_names(p).items():
        units.update({n: OUTPUT_UNITS[field] for n in names})
    return units


INPUT_COLUMNS = ("delta_f", "kappa_left", "kappa_right", "v_target")


class RecordingError(ValueError):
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
    return _atomic(path, lambda fh: fh.write(text.encode()))
