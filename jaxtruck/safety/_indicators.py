"""Early warning: rollover and lane-departure indicators of a trajectory, their risk over an
ensemble of predictions, and warning levels (the paper's section V-B-1).

**Indicators** (`severity`): each one a ratio to its limit, exceeded when it is above 1 (exactly
at the limit is not an exceedance):

- `roll_t`, `roll_s`: abs(roll angle) / roll limit (`Limits.roll`, 4 deg), tractor and
  semitrailer;
- `ltr`: max over the two units of abs(LTR) / LTR limit (`Limits.ltr`, 0.8; abs(LTR) = 1 is
  wheel lift-off);
- `lane`: max over the two units of 1 - m / m0, with m the distance of the unit's outermost
  outline corner to the lane edge (`PathOutputs.lane_margin`) and m0 = (lane width - unit
  width) / 2, its value for the unit centred and aligned on the lane: 0 centred, 1 a corner on
  the lane edge, above 1 a lane departure.

For an ensemble of predictions (`ensemble_risk`): the probability of exceedance within the
horizon (a model that failed to solve counts as exceeding: an unstable prediction is not a safe
one), the earliest time of exceedance over the models, and the worst case (largest ratio);
`level` turns that into a `Level` with a message.

The speed adaptation that acts on these warnings is in `adaptation`.
"""

import enum
import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core import as_float as _f, is_concrete as _concrete
from .._errors import InputError
from .._types import AnyArray, ArrayLike, Bool, Float, Int, RealScalar
from ..model import ROLL_LIMIT_DEG, ParameterError, TruckParams
from ..sim import Trajectory


INDICATORS = ("roll_t", "roll_s", "ltr", "lane")
"""The indicator names, in the order of the last axis of `severity`."""
ROLLOVER = ("roll_t", "roll_s", "ltr")
OSCILLATION_RATE = 0.02
"""The roll-rate magnitude [rad/s] (1.1 deg/s) above which sign changes count as oscillation
(`oscillations`): small wiggles and noise around zero are ignored."""
LANE_DEPARTURE = ("lane",)


class Limits(eqx.Module):
    """The limits of the indicators: `roll` [rad] (default 4 deg, the paper's rollover
    threshold of the trailer) for both units' roll angles, `ltr` [-] (default 0.8) for the
    load-transfer ratio. The lane edge is the lane's (the scenario path's `lane_width`)."""

    roll: jax.Array = eqx.field(converter=_f, default=math.radians(ROLL_LIMIT_DEG))  # [rad]
    ltr: jax.Array = eqx.field(converter=_f, default=0.8)  # [-]

    def __check_init__(self):
        if _concrete(self.roll) and not float(self.roll) > 0:
            raise ParameterError(f"Limits.roll = {float(self.roll)} [rad] must be > 0")
        if _concrete(self.ltr) and not 0 < float(self.ltr) <= 1:
            raise ParameterError(f"Limits.ltr = {float(self.ltr)} [-] must lie in (0, 1]")

    @classmethod
    def from_degrees(cls, roll_deg: float = 4.0, ltr: float = 0.8) -> "Limits":
        """Limits with the roll limit given in degrees."""
        if not roll_deg > 0:
            raise ParameterError(f"roll limit = {roll_deg} [deg] must be > 0")
        return cls(roll=math.radians(roll_deg), ltr=ltr)


def indicator_indices(indicators: Sequence[str]) -> tuple[int, ...]:
    """The columns of `severity` of the named indicators (checked)."""
    unknown = [i for i in indicators if i not in INDICATORS]
    if unknown or not indicators:
        raise InputError(f"indicators must be a non-empty selection of {INDICATORS}, got "
                         f"{tuple(indicators)}")
    return tuple(INDICATORS.index(i) for i in indicators)


def severity(traj: Trajectory, params: TruckParams, limits: Limits,
             lane_width: RealScalar | None = None) -> Float[AnyArray, "*batch time 4"]:
    """`(T, 4)` the ratio of each indicator (`INDICATORS`) to its limit at each saved time of
    one trajectory (vmap for batches). Needs `simulate(..., outputs=True)`; the `lane` column
    is NaN without a path or a `lane_width` [m]."""
    if traj.outputs is None:
        raise InputError("severity needs the outputs (LTR): simulate(..., outputs=True)")
    names = traj.state_names
    roll = jnp.abs(traj.x[..., [names.index("roll_t"), names.index("roll_s")]]) / limits.roll
    ltr = jnp.max(jnp.abs(traj.outputs.LTR), axis=-1) / limits.ltr
    if traj.path is None or lane_width is None:
        lane = jnp.full_like(ltr, jnp.nan)
    else:
        lane = jnp.max(unit_lane_ratios(traj, params, lane_width), axis=-1)
    return jnp.concatenate([roll, ltr[..., None], lane[..., None]], axis=-1)


def unit_lane_ratios(traj: Trajectory, params: TruckParams, lane_width: RealScalar
                     ) -> Float[AnyArray, "*batch time 2"]:
    """`(T, 2)` the tractor's and the semitrailer's lane ratio 1 - m / m0 along a closed-loop
    trajectory (m the distance of the unit's outermost outline corner to the lane edge, m0
    its value centred in a lane `lane_width` [m] wide); `severity`'s lane column is their
    maximum."""
    assert traj.path is not None
    return lane_ratios(traj.path.lane_margin, params, lane_width)


def lane_ratios(lane_margin: Float[ArrayLike, "*shape 2"], params: TruckParams,
                lane_width: RealScalar) -> Float[AnyArray, "*shape 2"]:
    """The lane ratio 1 - m / m0 of the tractor and the semitrailer from their lane margins
    `m` [m] (`PathOutputs.lane_margin`, the outermost outline corner's distance to the lane
    edge): 0 centred in a lane `lane_width` [m] wide, 1 at its edge, > 1 outside it."""
    width = jnp.stack([params.tractor.width, params.trailer.width])
    return 1.0 - jnp.asarray(lane_margin) / ((lane_width - width) / 2)


def first_exceedance(t: Float[ArrayLike, " time"], ratio: Float[ArrayLike, "time ..."]
                     ) -> Float[AnyArray, "..."]:
    """The first time in `t` `(T,)` at which `ratio` `(T, ...)` is above 1 (NaN if never)."""
    hit = jnp.asarray(ratio) > 1.0
    i = jnp.argmax(hit, axis=0)
    return jnp.where(jnp.any(hit, axis=0), jnp.asarray(t)[i], jnp.nan)


class Risk(eqx.Module):
    """The risk predicted by an ensemble over one horizon (`ensemble_risk`); the last axis is
    `INDICATORS`.

    - `probability` `(4,)`: fraction of the models exceeding each indicator within the horizon;
    - `exceedance` `()`: fraction exceeding any of the chosen indicators;
    - `earliest` `(4,)` [s]: the earliest exceedance over the models (NaN if none);
    - `worst` `(4,)`: the largest ratio over the models and the horizon (inf if one failed);
    - `worst_selected` `()`: the largest of `worst` over the chosen indicators (the S of the
      speed law);
    - `nominal_exceeds` `()`: whether the nominal model (member 0) exceeds a chosen indicator.
    """

    probability: Float[AnyArray, "*batch 4"]
    exceedance: Float[AnyArray, "*batch"]
    earliest: Float[AnyArray, "*batch 4"]
    worst: Float[AnyArray, "*batch 4"]
    worst_selected: Float[AnyArray, "*batch"]
    nominal_exceeds: Bool[AnyArray, "*batch"]


def ensemble_risk(ratio: Float[ArrayLike, "models time 4"], t: Float[ArrayLike, " time"],
                  ok: Bool[ArrayLike, " models"],
                  indicators: Sequence[str] = ROLLOVER) -> Risk:
    """The `Risk` of an ensemble's ratios `(N, T, 4)` (`severity` per model) at times `t`
    `(T,)`; `ok` `(N,)` marks the models that solved (the others count as exceeding every
    indicator at the first time). Member 0 is taken as the nominal model."""
    sel = np.asarray(indicator_indices(indicators))
    ok = jnp.asarray(ok)
    ratio = jnp.where(ok[:, None, None], jnp.nan_to_num(ratio, nan=0.0), jnp.inf)
    peak = jnp.max(ratio, axis=1)  # (N, 4)
    exceeds = peak > 1.0
    first = jax.vmap(lambda r: first_exceedance(t, r))(ratio)  # (N, 4)
    any_sel = jnp.any(exceeds[:, sel], axis=1)
    dtype = ratio.dtype
    return Risk(probability=jnp.mean(exceeds.astype(dtype), axis=0),
                exceedance=jnp.mean(any_sel.astype(dtype)),
                earliest=jnp.nanmin(jnp.where(exceeds, first, jnp.nan), axis=0),
                worst=jnp.max(peak, axis=0), worst_selected=jnp.max(peak[:, sel]),
                nominal_exceeds=any_sel[0])


class Level(enum.IntEnum):
    """Warning levels, from an ensemble's `Risk` (`level`)."""

    NONE = 0
    CAUTION = 1
    WARNING = 2
    CRITICAL = 3

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    Level.NONE: "no exceedance predicted: every model stays below the caution ratio of the limits",
    Level.CAUTION: "approaching a limit: the worst model comes within the caution ratio of it",
    Level.WARNING: "some models predict exceeding a limit within the horizon: reduce speed",
    Level.CRITICAL: "the nominal model or most models predict exceeding a limit: reduce speed "
                    "now",
}


def level(risk: Risk, *, caution: RealScalar = 0.9, critical: RealScalar = 0.5
          ) -> Int[AnyArray, "*batch"]:
    """The `Level` (as an integer array; traceable) of `risk`: CRITICAL when the nominal model
    exceeds or the probability of exceedance is at least `critical`, WARNING when any model
    exceeds, CAUTION when the worst ratio is at least `caution`, else NONE."""
    return jnp.select(
        [risk.nominal_exceeds | (risk.exceedance >= critical), risk.exceedance > 0,
         risk.worst_selected >= caution],
        [int(Level.CRITICAL), int(Level.WARNING), int(Level.CAUTION)], int(Level.NONE))


def exceedance_events(ratio: Float[ArrayLike, " time"]) -> Int[AnyArray, ""]:
    """The number of exceedance events in the series `ratio` `(T,)`: the times it goes from at
    or below 1 to above it (a series that starts above 1 counts one at its start)."""
    hit = jnp.asarray(ratio) > 1.0
    return jnp.sum(hit[1:] & ~hit[:-1]) + hit[0]


def oscillations(rate: Float[ArrayLike, " time"], threshold: RealScalar) -> Int[AnyArray, ""]:
    """The number of sign changes of `rate` `(T,)` counted only between samples whose
    magnitude exceeds `threshold` (a signal that reverses without reaching the threshold in
    between does not count: small wiggles and noise around zero are ignored). For a roll rate
    [rad/s], twice the number of roll oscillation cycles above that rate."""
    rate = jnp.asarray(rate)
    big = jnp.abs(rate) > threshold
    sign = jnp.where(big, jnp.sign(rate), 0.0)
    idx = jnp.arange(rate.shape[0])
    last = jax.lax.cummax(jnp.where(big, idx, -1))  # last big sample at or before each one
    prev = jnp.concatenate([jnp.array([-1]), last[:-1]])
    prev_sign = jnp.where(prev >= 0, sign[jnp.maximum(prev, 0)], 0.0)
    return jnp.sum(big & (prev_sign != 0) & (sign != prev_sign))
