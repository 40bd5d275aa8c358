"""Scenarios from files: a route of one's own as a CSV of x, y points, and a scenario file
(TOML) that names a scenario and its settings.

Route CSV (`load_route`): one point per line, `x,y` in metres; a header line (`x [m],y [m]`
or `x,y`) and lines starting with `#` are skipped. The truck starts at the first point,
heading towards the next.

Scenario file (`load_scenario`):

    scenario = "increasing-curve"   # a name of jaxtruck.SCENARIOS, or "route"
    route = "road.csv"              # with scenario = "route": the points (relative to this file)
    [settings]                      # any of the scenario's settings, in their units
    speed_kmh = 60.0
"""

import os
import tomllib
from pathlib import Path

import numpy as np

from ..sim import SCENARIOS, Scenario, ScenarioError, get_scenario, route


def load_route(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """The points `(x, y)` [m] of a route CSV (see the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ScenarioError(f"cannot read route file {path}: {e.strerror}") from None
    rows = []
    for k, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = [f.strip() for f in line.split(",")]
        if not rows and fields and fields[0].lower().startswith("x"):
            if len(fields) != 2 or not fields[1].lower().startswith("y"):
                raise ScenarioError(f"{path}: the header must be 'x [m],y [m]', got {line!r}")
            if any("[" in f and f.split("[", 1)[1].strip(" ]") != "m" for f in fields):
                raise ScenarioError(f"{path}: x and y must be in metres [m], got {line!r}")
            continue
        if len(fields) != 2:
            raise ScenarioError(f"{path}: line {k} has {len(fields)} value(s); a route has two "
                                f"columns, x [m] and y [m]")
        try:
            rows.append((float(fields[0]), float(fields[1])))
        except ValueError:
            raise ScenarioError(f"{path}: line {k} is not two numbers (x [m], y [m]): "
                                f"{line!r}") from None
    if len(rows) < 2:
        raise ScenarioError(f"{path}: a route needs at least 2 points, got {len(rows)}")
    xy = np.array(rows)
    return xy[:, 0], xy[:, 1]


def load_scenario(path: str | os.PathLike, **settings) -> Scenario:
    """The scenario of a scenario file (see the module docstring); `settings` override the
    file's."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise ScenarioError(f"cannot read scenario file {path}: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: not valid TOML: {e}") from None
    unknown = sorted(set(data) - {"scenario", "route", "settings"})
    if unknown:
        raise ScenarioError(f"{path}: unknown key {unknown[0]!r}; a scenario file has "
                            f"scenario, route and [settings]")
    name = data.get("scenario")
    if not isinstance(name, str):
        raise ScenarioError(f"{path}: scenario = \"<name>\" is missing (one of "
                            f"{', '.join(SCENARIOS)}, or \"route\")")
    given = data.get("settings", {})
    if not isinstance(given, dict):
        raise ScenarioError(f"{path}: [settings] must be a table")
    given = {**given, **settings}
    if name == "route":
        if not isinstance(data.get("route"), str):
            raise ScenarioError(f"{path}: scenario = \"route\" needs route = \"<points.csv>\"")
        x, y = load_route(path.parent / data["route"])
        return route(x, y, name=path.stem, **given)
    if "route" in data:
        raise ScenarioError(f"{path}: route is only for scenario = \"route\"")
    return get_scenario(name, **given)


def scenario_from(spec: str, **settings) -> Scenario:
    """A scenario by name (`SCENARIOS`), from a scenario file (`.toml`) or a route (`.csv`),
    with `settings`: what the command line's `--scenario` takes."""
    if spec.endswith(".toml"):
        return load_scenario(spec, **settings)
    if spec.endswith(".csv"):
        x, y = load_route(spec)
        return route(x, y, name=Path(spec).stem, **settings)
    return get_scenario(spec, **settings)
