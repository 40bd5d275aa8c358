"""The speed adaptation evaluated against true plants the supervisor does not know: each plant
without adaptation (the scenario as it is) and with it (`adapt`), compared (`Evaluation`)."""

import math
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..io import WARN
from ..model import TractorSemitrailer
from ..sim import Scenario, SolveConfig
from ..sim._config import solve_config
from ..uncertainty import AbstractDistribution, rollout
from ._adaptation import AdaptedRun, SpeedAdaptation, adapt
from ._indicators import (
    INDICATORS,
    OSCILLATION_RATE,
    Level,
    exceedance_events,
    oscillations,
    severity,
)


class Outcome(eqx.Module):
    """What happened to each of P true plants in one run, up to `t_complete`:

    - `t_complete` `(P,)` [s]: when the run reached the route's end (NaN if it did not);
    - `peak` `(P, 4)`: the largest ratio of each indicator (`warning.INDICATORS`);
    - `peak_roll_s` `(P,)` [rad]: the largest trailer roll magnitude;
    - `oscillations` `(P,)`: sign changes of the trailer roll rate above the threshold;
    - `lane_events` `(P,)`: lane-departure events (the lane ratio rising above 1);
    - `min_speed` `(P,)` [m/s]: the lowest longitudinal speed;
    - `failed` `(P,)`: the plant's solve failed before `t_complete`;
    - `lifted` `(P,)`: a wheel of the plant lifted off during the run (it left the model's
      regime, `sim.regime_exits`).
    """

    t_complete: np.ndarray
    peak: np.ndarray
    peak_roll_s: np.ndarray
    oscillations: np.ndarray
    lane_events: np.ndarray
    min_speed: np.ndarray
    failed: np.ndarray
    lifted: np.ndarray | None = None

    @property
    def exceeded(self) -> np.ndarray:
        """`(P, 4)` whether each indicator went above its limit."""
        return self.peak > 1.0

    @property
    def roll_exceeded(self) -> np.ndarray:
        """`(P,)` whether the tractor's or the semitrailer's roll went above the limit."""
        return self.exceeded[:, 0] | self.exceeded[:, 1]


def outcome(t, x, ratio, s, s_end, state_names, *, failed=None,
            oscillation_threshold: float = OSCILLATION_RATE) -> Outcome:
    """The `Outcome` of runs `x` `(P, T, n)` at times `t` `(T,)` with indicator ratios `ratio`
    `(P, T, 4)` and path arc lengths `s` `(P, T)` [m], complete when `s` reaches `s_end` `(P,)`
    [m]; `oscillation_threshold` [rad/s] for the roll-rate sign changes."""
    t, x, ratio, s = (np.asarray(a) for a in (t, x, ratio, s))
    s_end = np.asarray(s_end)
    reached = s >= s_end[:, None]
    i = np.argmax(reached, axis=1)
    done = reached.any(axis=1)
    j = np.maximum(i - 1, 0)
    rows = np.arange(len(i))
    ds = s[rows, i] - s[rows, j]
    frac = np.where(ds > 0, (s_end - s[rows, j]) / np.where(ds > 0, ds, 1.0), 1.0)
    t_complete = np.where(done, t[j] + frac * (t[i] - t[j]), np.nan)
    inside = t[None] <= np.where(done, t_complete, np.inf)[:, None] + 1e-12
    masked = np.where(inside[..., None], np.nan_to_num(ratio, nan=-np.inf), -np.inf)
    roll_s = np.abs(x[..., state_names.index("roll_s")])
    rate = np.where(inside, x[..., state_names.index("roll_rate_s")], 0.0)
    osc = jax.vmap(oscillations, in_axes=(0, None))(jnp.asarray(rate), oscillation_threshold)
    lane = np.where(inside, np.nan_to_num(ratio[..., INDICATORS.index("lane")], nan=0.0), 0.0)
    events = jax.vmap(exceedance_events)(jnp.asarray(lane))
    failed = np.zeros(len(i), bool) if failed is None else np.asarray(failed)
    return Outcome(t_complete=t_complete, peak=masked.max(axis=1),
                   peak_roll_s=np.where(inside, roll_s, -np.inf).max(axis=1),
                   oscillations=np.asarray(osc), lane_events=np.asarray(events),
                   min_speed=np.where(inside, x[..., 0], np.inf).min(axis=1), failed=failed)


class Evaluation(eqx.Module):
    """The comparison of `evaluate`: the same true plants without (`baseline`) and with
    (`adapted`) speed adaptation, as `Outcome`s, and the adapted loop's `run`; the nominal
    plant through the same loop with adaptation and warning only (`nominal_with`,
    `nominal_without`, one-plant `AdaptedRun`s, the paper's Fig 7 against Fig 5). Also the
    baseline runs' `t`, `roll_s` `(P, T)` [rad] and `vx` `(P, T)` [m/s] (for the figures), the
    plants' parameter `values` `(P, k)` of `names`, and the settings used."""

    baseline: Outcome
    adapted: Outcome
    run: AdaptedRun
    nominal_with: AdaptedRun
    nominal_without: AdaptedRun
    baseline_t: np.ndarray
    baseline_roll_s: np.ndarray
    baseline_vx: np.ndarray
    values: np.ndarray
    names: tuple[str, ...] = eqx.field(static=True)
    scenario: str = eqx.field(static=True)
    duration: float = eqx.field(static=True)
    limits: tuple[float, float] = eqx.field(static=True)  # (roll [rad], LTR [-])
    oscillation_threshold: float = eqx.field(static=True)

    @property
    def ok(self) -> np.ndarray:
        """`(P,)` plants whose runs both solved (the statistics use only these)."""
        return ~self.baseline.failed & ~self.adapted.failed

    @property
    def time_lost(self) -> np.ndarray:
        """`(P,)` [s] how much later the adapted run completed the route."""
        return self.adapted.t_complete - self.baseline.t_complete

    @property
    def warned(self) -> np.ndarray:
        """`(P,)` whether the supervisor raised WARNING or CRITICAL before completing."""
        before = self.run.t_decision[None] <= np.nan_to_num(self.adapted.t_complete,
                                                            nan=np.inf)[:, None]
        return np.asarray(((self.run.level >= int(Level.WARNING)) & before).any(axis=1))

    def table(self) -> list[tuple[str, float, float]]:
        """(quantity, without adaptation, with adaptation) rows over the plants that solved
        (NaN where a quantity does not apply)."""
        ok = self.ok
        b, a = self.baseline, self.adapted
        deg = math.degrees(1.0)

        def pct(v):
            return 100.0 * float(np.mean(v[ok])) if ok.any() else np.nan

        def both(f):
            return f(b), f(a)

        lost = self.time_lost[ok] / self.duration * 100
        rows = [
            ("plants (both runs solved)", float(ok.sum()), float(ok.sum())),
            ("peak trailer roll, mean [deg]", *both(lambda o: deg * np.mean(o.peak_roll_s[ok]))),
            ("peak trailer roll, max [deg]", *both(lambda o: deg * np.max(o.peak_roll_s[ok]))),
            ("plants exceeding the roll limit [%]", *both(lambda o: pct(o.roll_exceeded))),
            ("plants exceeding the LTR limit [%]", *both(lambda o: pct(o.exceeded[:, 2]))),
            ("plants with a wheel lift-off [%]", *both(
                lambda o: np.nan if o.lifted is None else pct(o.lifted))),
            ("peak |LTR| / limit, mean [-]", *both(lambda o: np.mean(o.peak[ok, 2]))),
            (f"roll-rate sign changes above {deg * self.oscillation_threshold:.3g} deg/s, "
             f"mean [-]", *both(lambda o: np.mean(o.oscillations[ok]))),
            ("plants with a lane departure [%]", *both(lambda o: pct(o.lane_events > 0))),
            ("lane-departure events, total [-]", *both(lambda o: float(o.lane_events[ok].sum()))),
            ("lowest speed, mean [km/h]", *both(lambda o: 3.6 * np.mean(o.min_speed[ok]))),
            ("time to complete, mean [s]", *both(lambda o: np.mean(o.t_complete[ok]))),
            ("time lost, mean [%]", 0.0, float(np.mean(lost)) if lost.size else np.nan),
            ("time lost, max [%]", 0.0, float(np.max(lost)) if lost.size else np.nan),
            ("plants warned (WARNING or above) [%]", np.nan, pct(self.warned)),
        ]
        return [(n, float(x), float(y)) for n, x, y in rows]

    def checks(self, max_delay: float = 0.2, tol: float = 1e-6) -> dict[str, bool]:
        """The acceptance checks: no plant exceeds the roll limit with adaptation that did not
        without; the fraction exceeding it drops (or stays 0 when none did); the target speed
        never rises in an interval after a WARNING or CRITICAL decision (`tol` [m/s]); every
        adapted run completes the route within `max_delay` of the unadapted time; no solve
        failed."""
        ok = self.ok
        b, a = self.baseline.roll_exceeded[ok], self.adapted.roll_exceeded[ok]
        lost = self.time_lost[ok] / self.duration
        return {
            "no new roll exceedance": bool(not np.any(a & ~b)),
            "fewer roll exceedances": bool(a.mean() < b.mean() or (b.sum() == 0 and a.sum() == 0)),
            "speed not raised while warning": bool(not np.any(self.raised_while_warning(tol))),
            "completes within the delay": bool(np.all(np.isfinite(lost))
                                               and np.all(lost <= max_delay)),
            "no failed solve": bool(ok.all()),
        }

    def arrays(self, route_end: float | None) -> dict[str, np.ndarray]:
        """Named NumPy arrays of the `jaxtruck warn` npz layout (`WARN_LAYOUT`); `route_end`
        [m] the scenario's (`Scenario.route_end`), for the nominal plant's `t_end`."""
        ev, rows, checks = self, self.table(), self.checks()
        arrays = {"t_decision": ev.run.t_decision, "t_prediction": ev.run.t_prediction,
                  "plant_values": ev.values, "wrt": np.array(ev.names),
                  "indicators": np.array(INDICATORS),
                  "level": ev.run.level, "command": ev.run.command, "v_free": ev.run.v_free,
                  "exceedance": ev.run.risk.exceedance, "worst": ev.run.risk.worst_selected,
                  "without_t": ev.baseline_t, "with_t": ev.run.t,
                  "table_names": np.array([r[0] for r in rows]),
                  "table_without": np.array([r[1] for r in rows]),
                  "table_with": np.array([r[2] for r in rows]),
                  "check_names": np.array(list(checks)),
                  "check_passed": np.array(list(checks.values())),
                  "active_indicators": np.array(ev.run.indicators)}
        base_x = {"roll_s": ev.baseline_roll_s, "vx": ev.baseline_vx}
        for name in ("roll_t", "roll_s", "roll_rate_s", "vx"):
            arrays[f"with_{name}"] = ev.run.state(name)
            if name in base_x:
                arrays[f"without_{name}"] = base_x[name]
        arrays["with_target"], arrays["with_s_path"] = ev.run.target, ev.run.s
        for i, name in enumerate(INDICATORS):
            arrays[f"ratio_{name}"] = ev.run.ratio[..., i]
        for prefix, o in (("without_", ev.baseline), ("with_", ev.adapted)):
            for field in ("t_complete", "peak", "peak_roll_s", "oscillations", "lane_events",
                          "min_speed", "failed"):
                arrays[prefix + field] = getattr(o, field)
        for flag, run in (("without", ev.nominal_without), ("with", ev.nominal_with)):
            pre = f"nominal_{flag}_"
            arrays.update({pre + "t": run.t, pre + "roll_s": run.state("roll_s")[0],
                           pre + "vx": run.state("vx")[0], pre + "target": run.target[0],
                           pre + "level": run.level[0],
                           pre + "roll_s_lower": run.roll_s_lower[0],
                           pre + "roll_s_upper": run.roll_s_upper[0],
                           pre + "roll_s_nominal": run.roll_s_nominal[0],
                           pre + "t_end": time_at(run.t, run.s[0], route_end)})
        return arrays

    def summary(self) -> dict:
        """JSON-ready: the comparison (`table`, {row: {without, with}}), the `checks`, and
        the nominal plant's first WARNING or CRITICAL decision (`first_warning`: level, time
        [s], message; None if it had none)."""
        first = np.flatnonzero(self.nominal_with.level[0] >= int(Level.WARNING))
        warning = None
        if first.size:
            lvl = Level(int(self.nominal_with.level[0, first[0]]))
            warning = {"level": lvl.name, "t_s": float(self.nominal_with.t_decision[first[0]]),
                       "message": lvl.message}
        return {"table": {r[0]: {"without": r[1], "with": r[2]} for r in self.table()},
                "checks": self.checks(), "first_warning": warning}

    def raised_while_warning(self, tol: float = 1e-6) -> np.ndarray:
        """`(P, K)` True where the target speed rose by more than `tol` [m/s] during the
        interval after a WARNING or CRITICAL decision (its end sample included)."""
        run = self.run
        P, K = run.level.shape
        m = run.t.shape[0] // K
        v = run.target
        nxt = np.concatenate([v[:, m::m], v[:, -1:]], axis=1)  # the sample after each interval
        seg = np.concatenate([v.reshape(P, K, m), nxt[:, :, None]], axis=2)
        rise = np.max(np.diff(seg, axis=2), axis=2) > tol
        return rise & (run.level >= int(Level.WARNING))


def time_at(t, s, s_end: float | None) -> float:
    """The first time [s] at which the arc length `s` [m] reaches `s_end` [m] (the last time
    if never, or without an end)."""
    hit = np.flatnonzero(np.asarray(s) >= (np.inf if s_end is None else s_end))
    return float(np.asarray(t)[hit[0]] if hit.size else np.asarray(t)[-1])


WARN_LAYOUT = WARN.text()
"""The npz layout of `Evaluation.arrays` (and `jaxtruck warn --out`) in words:
`jaxtruck.io.WARN`."""


@eqx.filter_jit
def _lifted(model, x, u, params):
    """`(P,)` whether a wheel is off the ground at any saved time of each plant's run."""
    per_time = jax.vmap(model.regime_flags, in_axes=(0, 0, None))
    lift, _ = jax.vmap(per_time)(x, u, params)
    return jnp.any(lift, axis=(-2, -1))


def draws(distribution: AbstractDistribution, plants: int, samples: int, seed: int):
    """(the plants' parameter values `(plants, k)`, their `TruckParams`, the supervisor's
    `samples` models): separate draws of `distribution` from `seed`, the plants first."""
    key_plants, key_models = jax.random.split(jax.random.key(seed))
    values = distribution.sample_values(key_plants, plants)
    return (values, jax.vmap(distribution.params_of)(values),
            distribution.sample(key_models, samples))


def evaluate(model: TractorSemitrailer, scenario: Scenario,
             distribution: AbstractDistribution, *, plants: int = 50, samples: int = 100,
             seed: int = 0, adaptation: SpeedAdaptation | None = None,
             oscillation_threshold: float = OSCILLATION_RATE, devices: Sequence | None = None,
             solve: SolveConfig | None = None, log: Callable[[str], None] | None = None,
             **legacy) -> Evaluation:
    """Draw `plants` true vehicles and `samples` disturbance models (other draws, the
    supervisor's) from `distribution` (seeded by `seed`) and run each plant through `scenario`
    without and with speed adaptation (`adapt`); see `Evaluation`.
    `oscillation_threshold` [rad/s]: roll-rate magnitude for counting sign changes (0.02 rad/s
    = 1.1 deg/s). `solve`: the `SolveConfig` of the true plants. `log(stage)` is called as
    each of the two stages starts (progress for a command line)."""
    solve = solve_config(solve, "evaluate", legacy)
    for name, v in (("plants", plants), ("samples", samples)):
        if v < 1:
            raise InputError(f"evaluate: {name} must be >= 1, got {v}")
    adaptation = SpeedAdaptation() if adaptation is None else adaptation
    values, true, models = draws(distribution, plants, samples, seed)
    nominal = distribution.params
    if log is not None:
        log(f"{plants} plants without adaptation")
    base = rollout(model, scenario, true, outputs=True, devices=devices, solve=solve)
    tr = base.trajectory
    if scenario.path is None:
        raise InputError(f"evaluate needs a closed-loop scenario; {scenario.name!r} has no path")
    lane_width = scenario.path.lane_width
    base_ratio = eqx.filter_vmap(lambda tr, p: severity(tr, p, adaptation.limits, lane_width))(
        tr, true)
    names = model.state_names(nominal)
    base_out = outcome(tr.t[0], tr.x, base_ratio, tr.path.s, np.asarray(tr.path.s)[:, -1],
                       names, failed=np.asarray(base.status) != 0,
                       oscillation_threshold=oscillation_threshold)
    # the nominal plant rides along, with and without adaptation (Fig 7): two more lanes of
    # the same compiled batch
    both = jax.tree.map(lambda a, b: np.concatenate([np.asarray(a), np.stack([b, b])]), true,
                        jax.tree.map(np.asarray, nominal))
    on = np.r_[np.ones(plants, bool), True, False]
    if log is not None:
        log(f"{plants} plants and the nominal one with adaptation ({samples} models predicted "
            f"at every decision)")
    full = adapt(model, scenario, both, models, nominal=nominal, adaptation=adaptation,
                 enabled=on, devices=devices, solve=solve)

    run, nominal_with, nominal_without = (full.select(slice(0, plants)),
                                          full.select(slice(plants, plants + 1)),
                                          full.select(slice(plants + 1, plants + 2)))
    adapted = outcome(run.t, run.x, run.ratio, run.s, np.asarray(tr.path.s)[:, -1], names,
                      oscillation_threshold=oscillation_threshold)
    # a failure counts when it comes before the route is complete
    t_fail = np.where(run.step_status != 0, run.t_decision[None], np.inf).min(axis=1)
    failed = t_fail <= np.nan_to_num(adapted.t_complete, nan=np.inf)
    lifted = np.asarray(_lifted(model, jnp.asarray(run.x), jnp.asarray(run.u), true))
    adapted = eqx.tree_at(lambda o: (o.failed, o.lifted), adapted, (failed, lifted),
                          is_leaf=lambda v: v is None)
    base_out = eqx.tree_at(lambda o: o.lifted, base_out, base.lifted,
                           is_leaf=lambda v: v is None)
    return Evaluation(baseline=base_out, adapted=adapted, run=run, nominal_with=nominal_with,
                      nominal_without=nominal_without, baseline_t=np.asarray(tr.t[0]),
                      baseline_roll_s=np.asarray(tr.x[..., names.index("roll_s")]),
                      baseline_vx=np.asarray(tr.x[..., 0]), values=np.asarray(values),
                      names=distribution.names, scenario=scenario.name,
                      duration=float(scenario.duration),
                      limits=(float(adaptation.limits.roll), float(adaptation.limits.ltr)),
                      oscillation_threshold=float(oscillation_threshold))
