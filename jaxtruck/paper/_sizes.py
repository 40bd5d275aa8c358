"""The paper's studies, each as one function that computes what its figures show and the numbers
its text claims (`jaxtruck paper` runs them, draws the figures and writes the report; see
`_claims` for the claims and their verdicts).

Every study returns a `Study`: the named arrays its figures read (the layouts of the
`jaxtruck sensitivity` / `predict` / `warn` / `fit` npz files) and `measured`, the
quantities the claims are judged on (plain floats, lists and dicts, JSON-ready). Sizes come
from `QUICK` or `FULL` (the paper's: 100 disturbance models per eps; 50 true plants in the
speed adaptation).

Choices (where the paper is silent):
- sensitivities are normalised, p dx/dp (the paper's "multiplied by their respective
  parameter"), by `jax.jacfwd` through the solve at rtol 1e-8;
- "displacement" of a prediction is the offset [m] of a sampled model's trailer CoG from the
  nominal model's at the same time in the same window, across the nominal direction of
  travel (the paper's "+-"; the distance, which also counts being ahead or behind, is
  reported beside it), its worst over windows and samples;
- an "oscillation" is a roll-rate sign change between samples above 0.02 rad/s
  (`warning.oscillations`, the threshold of `adaptation.evaluate`); a sample "oscillates"
  with at least 2 in one window (a full cycle), and Fig 7's predicted envelopes are checked
  the same way on their time derivative;
- the estimation example fits the eight parameters in which the shipped data set's "true"
  truck differs from the nominal one (`TRUTH`, as `data/make_synthetic.sh`), from nominal,
  by Levenberg-Marquardt, on synthetic recordings with the documented noise; its
  "prediction accuracy" is the fit % on held-out runs against the noise-free truth (the
  paper's reference, TruckMaker, was noise-free) and against the noisy recording.
"""

import dataclasses
import time

import jax
import numpy as np

from ..safety import OSCILLATION_RATE, oscillations
from ..uncertainty import SWEEP_SPEEDS_KMH, SWEEP_STEER_DEG


EPS = (0.05, 0.10, 0.15)
SETTLE = 1.5  # [s] after a restart: about one roll period of the trailer (1.1 s), the
# transient of a sampled model started from the nominal state, not its own equilibrium
# coordinates of the geometry, whose p dx/dp depends on where their origin is (left out of
# the ranking judged for "other parameters have less impact"; the CoG heights stay in)
COORDINATES = ("x_G", "x", "x_a", "h_a", "x_front", "x_rear", "width", "b", "w", "h_H")

# the shipped data set's truth (data/make_synthetic.sh): factor on the nominal value
TRUTH = {"axles.front.C_alpha": 0.9, "axles.drive.C_alpha": 1.1, "axles.trailer.C_alpha": 0.92,
         "trailer.h": 1.05, "trailer.Ixx": 1.15, "trailer.Izz": 0.9, "tractor.Izz": 1.1,
         "axles.trailer.k_arb": 0.85}


@dataclasses.dataclass(frozen=True)
class Sizes:
    """How big each study is.

    `samples`: disturbance models per eps (Figs 5-6); `mc_samples`: Monte Carlo samples of the
    propagation comparison; `plants`, `adaptation_samples`: true plants and the supervisor's
    models of the speed adaptation (Fig 7); `sweep_speeds_kmh`, `sweep_steer_deg`: the grid of
    the x_t / y_t sensitivity ratio; `rank`: rank every parameter of the model by its
    sensitivity (a jacfwd in every direction, 61 in the nominal layout); `closed_loop`:
    closed- against open-loop sensitivities on IC; `train`, `held_out`: the estimation
    example's manoeuvres;
    `fit_steps`: most Levenberg-Marquardt steps (it converged in 8 on the quick example);
    `worst_case`: the gradient-ascent worst-case search beside the propagation;
    `limit_speeds_kmh`: the speed grid [km/h] of the limits study (`_limits.py`);
    `plan_plants`, `plan_samples`, `plan_iterations`, `plan_methods`: true plants, models,
    Adam steps a decision and the methods of the robust planning study (`_planning.py`)."""

    name: str
    samples: int
    mc_samples: int
    plants: int
    adaptation_samples: int
    sweep_speeds_kmh: tuple[float, ...]
    sweep_steer_deg: tuple[float, ...]
    rank: bool
    closed_loop: bool
    train: tuple[str, ...]
    held_out: tuple[str, ...]
    fit_steps: int
    worst_case: bool
    limit_speeds_kmh: tuple[float, ...] = tuple(25.0 + 5.0 * k for k in range(12))
    plan_plants: int = 2
    plan_samples: int = 3
    plan_iterations: int = 3
    plan_methods: tuple[str, ...] = ("none", "rule", "plan-speed-offset")


QUICK = Sizes(name="quick", samples=20, mc_samples=500, plants=4, adaptation_samples=20,
              rank=False, closed_loop=False, train=("sine-steer",), held_out=("slalom",),
              fit_steps=8, worst_case=False, sweep_speeds_kmh=SWEEP_SPEEDS_KMH,
              sweep_steer_deg=SWEEP_STEER_DEG)
FULL = Sizes(name="full", samples=100, mc_samples=10_000, plants=50, adaptation_samples=100,
             rank=True, closed_loop=True,
             train=("ramp-steer", "sine-steer", "lane-change", "increasing-curve", "overtake"),
             held_out=("slalom", "acceleration"), fit_steps=100, worst_case=True,
             limit_speeds_kmh=tuple(25.0 + 2.5 * k for k in range(23)), plan_plants=50,
             plan_samples=20, plan_iterations=8,
             plan_methods=("none", "rule", "plan-speed", "plan-speed-offset"),
             sweep_speeds_kmh=SWEEP_SPEEDS_KMH, sweep_steer_deg=SWEEP_STEER_DEG)


@dataclasses.dataclass
class Study:
    """One study's result: `arrays` for the figures (npz layout of the matching subcommand),
    `measured` for the claims, `seconds` its wall time (compilation included)."""

    name: str
    arrays: dict
    measured: dict
    seconds: float = 0.0


def timed(fn):
    """`fn` returning a `Study` whose `seconds` is its wall time."""
    def run(*args, **kwargs):
        t0 = time.perf_counter()
        study = fn(*args, **kwargs)
        study.seconds = time.perf_counter() - t0
        return study

    run.__doc__, run.__name__ = fn.__doc__, fn.__name__
    return run


def oscillation_count(rate) -> np.ndarray:
    """Sign changes of `rate` [rad/s] above `OSCILLATION_RATE` along the last axis (NaN, e.g.
    beyond a route's end, counts as below it)."""
    r = np.asarray(rate)
    flat = r.reshape(-1, r.shape[-1])
    count = jax.vmap(lambda v: oscillations(v, OSCILLATION_RATE))(np.nan_to_num(flat))
    return np.asarray(count).reshape(r.shape[:-1])


def envelope_oscillations(envelope, dt: float) -> np.ndarray:
    """Sign changes of the rate of a predicted envelope `(..., T)` [rad] sampled every `dt`
    [s] (above `OSCILLATION_RATE`); NaN samples (beyond a route's end) are left out, never
    read as a drop to zero."""
    return oscillation_count(np.diff(np.asarray(envelope, dtype=float), axis=-1) / dt)


def lateral_offset(x, y, x_nom, y_nom) -> np.ndarray:
    """The offset [m] of points `(x, y)` `(W, N, T)` from the nominal ones `(W, T)` at the same
    times, across the nominal direction of travel (positive to its left)."""
    hx, hy = np.gradient(np.asarray(x_nom), axis=-1), np.gradient(np.asarray(y_nom), axis=-1)
    norm = np.hypot(hx, hy)
    dx, dy = np.asarray(x) - x_nom[:, None], np.asarray(y) - y_nom[:, None]
    return (hx[:, None] * dy - hy[:, None] * dx) / norm[:, None]
