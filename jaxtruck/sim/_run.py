"""`run_scenario`: one simulated run with what the command line writes and says of it, the
named arrays of the `simulate` layout (`arrays`), their units and a `summary`."""

import dataclasses
import functools
import time

import diffrax as dfx
import jax
import numpy as np

from ..model import (
    INPUT_NAMES,
    INPUT_UNITS,
    OUTPUT_UNITS,
    TractorSemitrailer,
    TruckParams,
    output_names,
    state_units,
)
from ._config import SolveConfig
from ._regime import RegimeExits, regime_exits
from ._scenario import Scenario
from ._simulate import PATH_OUTPUT_UNITS, Trajectory, simulate, trajectory_columns


@dataclasses.dataclass
class ScenarioRun:
    """One run: the `trajectory` of `scenario` with `params`, and its wall time `seconds`
    (compilation included)."""

    trajectory: Trajectory
    scenario: Scenario
    params: TruckParams
    seconds: float

    @property
    def success(self) -> bool:
        """The solve succeeded (whether or not the run left the model's regime)."""
        return bool(self.trajectory.success)

    @functools.cached_property
    def exits(self) -> RegimeExits:
        """Where the run left the model's regime (wheel lift-off, low speed, reversing)."""
        return regime_exits(self.trajectory, self.params)

    @property
    def outcome(self) -> str:
        """`ok`, `FAILED` (the solve), or `left the model's regime` (solved, with a wheel
        lift-off, low speed or reversing: see `exits`)."""
        if not self.success:
            return "FAILED"
        return "ok" if not self.exits.describe(self.params) else "left the model's regime"

    def arrays(self) -> dict[str, np.ndarray]:
        """The `simulate` npz layout: t, every state, input and output by name, and on a
        closed-loop scenario the path outputs and the path itself."""
        out = trajectory_columns(self.trajectory, self.params)
        path = self.scenario.path
        if path is not None:
            out.update({f"path_{k}": np.asarray(getattr(path, k))
                        for k in ("s", "x", "y", "heading")})
        return out

    def units(self) -> dict[str, str]:
        """{array: unit} of `arrays()`."""
        p, names = self.params, self.trajectory.state_names
        units = {"t": "s", **dict(zip(names, state_units(p.axles))),
                 **dict(zip(INPUT_NAMES, INPUT_UNITS)),
                 **{n: OUTPUT_UNITS[f] for f, ns in output_names(p).items() for n in ns}}
        if self.scenario.path is not None:
            units.update(PATH_OUTPUT_UNITS, path_s="m", path_x="m", path_y="m",
                         path_heading="rad")
        return units

    def summary(self) -> dict:
        """JSON-ready numbers: success, the outcome and the regime exits (`RegimeExits.summary`:
        first lift-off per station, low speed, reversing [s]), solver steps, speed range
        [km/h], peak |LTR|, and on a closed-loop scenario the tractor's lateral deviation (RMS,
        max) [m]."""
        tr, cols = self.trajectory, trajectory_columns(self.trajectory, self.params)
        exits = self.exits
        out = {"scenario": self.scenario.name, "success": self.success,
               "outcome": self.outcome, "regime": exits.summary(self.params),
               "regime_exits": exits.describe(self.params),
               "num_steps": int(tr.num_steps), "num_rejected_steps": int(tr.num_rejected_steps),
               "result": _result(tr),
               "seconds": self.seconds, "speed_kmh": [float(cols["vx"].min() * 3.6),
                                                      float(cols["vx"].max() * 3.6)],
               "peak_abs_LTR": float(max(abs(cols["LTR_t"]).max(), abs(cols["LTR_s"]).max()))}
        if self.scenario.path is not None:
            lat = cols["lateral_t"]
            out["lateral_t_m"] = {"rms": float(np.sqrt(np.mean(lat**2))),
                                  "max": float(np.abs(lat).max())}
        return out


def _result(tr: Trajectory) -> str:
    """The solve's outcome in words."""
    if bool(tr.success):
        return "successful"
    if tr.result == dfx.RESULTS.max_steps_reached:
        return "the maximum number of solver steps was reached"
    if tr.result == dfx.RESULTS.successful:
        return "a state became non-finite"
    return "the solver failed (step size too small or another diffrax error)"


def run_scenario(scenario: Scenario, params: TruckParams, *,
                 model: TractorSemitrailer | None = None,
                 solve: SolveConfig | None = None) -> ScenarioRun:
    """Simulate `scenario` (outputs at every save time; a failed solve is reported, not
    raised: `ScenarioRun.success`)."""
    model = TractorSemitrailer() if model is None else model
    t0 = time.perf_counter()
    tr = simulate(model, scenario, params, solve=solve, throw=False)
    jax.block_until_ready(tr.x)
    return ScenarioRun(tr, scenario, params, time.perf_counter() - t0)
