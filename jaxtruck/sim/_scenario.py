"""A scenario as a pure description (`Scenario`: duration, initial speed and pose, the driver,
the reference path), and the parameterised form of a named scenario (`ScenarioSpec`: its
settings with unit, default and rule, checked before anything is built).

Geometry of the path scenarios: the hitch starts at the route's first point heading along it
(the origin and +X for the built-in roads); the path starts `LEAD` metres behind it, so that
the whole combination starts on the path, and continues the last segment's curvature for
`TAIL` metres beyond the manoeuvre, so that the look-ahead and preview always find the same
road and the run ends without an artificial change of curvature.
"""

import dataclasses
import math
import numbers
from collections.abc import Callable

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._core import as_float
from .._types import AnyArray, Float, State
from ..model import SL_ANGLES, SL_POS, straight_running
from ._controllers import AbstractController
from ._paths import Path
from ._routes import ScenarioError


LEAD = 20.0
"""[m] length of path before the start of a manoeuvre."""
TAIL = 80.0
"""[m] length of path beyond the end of a manoeuvre."""


class Scenario(eqx.Module):
    """A manoeuvre: `duration` [s], initial `speed` [m/s] in straight running, the `controller`
    that produces the inputs, the output sample interval `dt_save` [s] (100 Hz by default: the
    stored inputs are replayable), and the reference `path` of a closed-loop scenario.

    `start` = (x [m], y [m], heading [rad]) is where the hitch starts and where it heads (the
    origin along +X by default); `settings` the named settings it was built with (`SCENARIOS`).
    """

    name: str = eqx.field(static=True)
    duration: float = eqx.field(static=True)
    speed: Float[AnyArray, "*batch"] = eqx.field(converter=as_float)
    controller: AbstractController
    dt_save: float = eqx.field(static=True, default=0.01)
    path: Path | None = None
    start: tuple[float, float, float] = eqx.field(static=True, default=(0.0, 0.0, 0.0))
    settings: tuple[tuple[str, float], ...] = eqx.field(static=True, default=())

    def __check_init__(self):
        if not self.duration > 0:
            raise ScenarioError(f"scenario duration = {self.duration} [s] must be > 0")
        if not self.dt_save > 0:
            raise ScenarioError(f"scenario dt_save = {self.dt_save} [s] must be > 0")

    def initial_state(self, params) -> State:
        """The flat initial state: straight running at `speed` (`straight_running`), moved to
        `start`."""
        x = jnp.asarray(straight_running(params, self.speed))
        if self.start == (0.0, 0.0, 0.0):
            return x
        x0, y0, heading = self.start
        c, s = math.cos(heading), math.sin(heading)
        pos = x[SL_POS]  # (x_t, y_t, x_s, y_s) along +X from the origin
        moved = jnp.stack([x0 + c * pos[0] - s * pos[1], y0 + s * pos[0] + c * pos[1],
                           x0 + c * pos[2] - s * pos[3], y0 + s * pos[2] + c * pos[3]])
        yaw = np.array([SL_ANGLES.start + 2, SL_ANGLES.start + 5])
        return x.at[SL_POS].set(moved).at[yaw].set(heading)

    @property
    def route_end(self) -> float | None:
        """Arc length [m] along `path` where the manoeuvre's road ends (the path goes on `TAIL`
        metres beyond it, for the look-ahead); None without a path. Host-side (concrete)."""
        return None if self.path is None else self.path.length - TAIL

    def save_times(self) -> Float[np.ndarray, " time"]:
        """Output times [s], from 0 to `duration` every `dt_save`."""
        n = int(round(self.duration / self.dt_save)) + 1
        return np.linspace(0.0, self.duration, n)


@dataclasses.dataclass(frozen=True)
class Setting:
    """A setting of a named scenario: `name`, `unit`, meaning `doc`, `default`, and its range
    `low` <= value <= `high` (None: unbounded; `positive`: also > 0)."""

    name: str
    unit: str
    doc: str
    default: float
    low: float | None = None
    high: float | None = None
    positive: bool = True

    def check(self, scenario: str, value) -> float:
        """The value as a float; `ScenarioError` naming the setting and its unit if it is not
        a finite number in range."""
        what = f"{scenario}: {self.name}"
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ScenarioError(f"{what} must be a number [{self.unit}], got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise ScenarioError(f"{what} = {v} [{self.unit}] is not finite")
        if self.positive and not v > 0:
            raise ScenarioError(f"{what} = {v:g} [{self.unit}] must be > 0")
        if self.low is not None and v < self.low:
            raise ScenarioError(f"{what} = {v:g} [{self.unit}] must be >= {self.low:g}")
        if self.high is not None and v > self.high:
            raise ScenarioError(f"{what} = {v:g} [{self.unit}] must be <= {self.high:g}")
        return v


@dataclasses.dataclass(frozen=True)
class ScenarioSpec:
    """A named scenario with settings: `spec(**settings)` checks them and builds the
    `Scenario` (`build(**every setting)`); `doc` says what it is."""

    name: str
    doc: str
    settings: tuple[Setting, ...]
    build: Callable[..., Scenario]
    closed_loop: bool = False

    def defaults(self) -> dict[str, float]:
        """{setting: default value}."""
        return {s.name: s.default for s in self.settings}

    def __call__(self, **values) -> Scenario:
        known = {s.name: s for s in self.settings}
        unknown = [k for k in values if k not in known]
        if unknown:
            raise ScenarioError(f"{self.name} has no setting {unknown[0]!r}; its settings: "
                                + ", ".join(f"{s.name} [{s.unit}]" for s in self.settings))
        checked = {**self.defaults(),
                   **{k: known[k].check(self.name, v) for k, v in values.items()}}
        scenario = self.build(**checked)
        return dataclasses.replace(scenario, settings=tuple(checked.items()))

    def help(self) -> str:
        """One paragraph: what the scenario is and each setting with unit and default."""
        rows = "; ".join(f"{s.name} [{s.unit}] {s.default:g} ({s.doc})" for s in self.settings)
        return f"{self.name}: {self.doc} Settings: {rows}."
