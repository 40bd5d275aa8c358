"""Every file layout jaxtruck writes, as data (`Layout`, `Entry`): the `jaxtruck simulate`,
`sensitivity`, `predict` and `warn` npz files, the fit report, recordings, and the files of
`jaxtruck paper`. `LAYOUTS` lists them; `python -m jaxtruck.io` prints them as the
documentation's Markdown.
"""

from ..model import INPUT_NAMES
from ._schema import Entry as E, Layout


def eps_prefix(eps) -> str:
    """The key prefix of one eps in the `predict` layout: `eps0.05_`, `eps0.1_`."""
    return f"eps{float(eps):g}_"


_PATH = "closed-loop scenarios"
_RUN = dict(scenario="the scenario's name", scenario_settings="its settings {name: value}",
            versions="jaxtruck, JAX and Diffrax versions", params_toml="the parameter set as TOML",
            solver="solver name and tolerances")

SIMULATE = Layout("simulate", "npz", "One run of `jaxtruck simulate --out`: every state, input "
                  "and output by name at the save times", {"T": "save times", "G": "path grid"}, (
    E("t", ("T",), "s", "save times"),
    E("<state>", ("T",), "state unit", "each state by name (metadata state_names, units)"),
    E("<input>", ("T",), "rad, -", "the inputs delta_f, kappa_left, kappa_right"),
    E("Fz_<station>", ("T",), "N", "normal load per tyre station (front_L, ..., left first)"),
    E("Fy_<station>", ("T",), "N", "lateral tyre force per station, wheel axes"),
    E("LTR_<unit>", ("T",), "-", "load-transfer ratio of the tractor (t) and semitrailer (s), "
      "> 0 in a left turn"),
    E("ay_<unit>", ("T",), "m/s^2", "lateral acceleration of each unit's CoG"),
    E("articulation", ("T",), "rad", "yaw_t - yaw_s"),
    E("hitch_x", ("T",), "m", "hitch ground position X"),
    E("hitch_y", ("T",), "m", "hitch ground position Y"),
    E("lift_off_<station>", ("T",), "-", "1 where the station's normal load has reached 0"),
    E("low_speed", ("T",), "-", "1 when a wheel's speed is below the relaxation floor"),
    E("s_path", ("T",), "m", "arc length of the tractor CoG along the path", when=_PATH),
    E("lateral_<unit>", ("T",), "m", "lateral deviation of each unit's CoG, > 0 left",
      when=_PATH),
    E("lane_margin_<unit>", ("T",), "m", "outermost outline corner to the lane edge, < 0 "
      "outside the lane", when=_PATH),
    E("path_s", ("G",), "m", "the path's arc-length grid", when=_PATH),
    E("path_x", ("G",), "m", "the path's X", when=_PATH),
    E("path_y", ("G",), "m", "the path's Y", when=_PATH),
    E("path_heading", ("G",), "rad", "the path's heading", when=_PATH),
), dict(_RUN, duration_s="the run's length [s]", dtype="float64 or float32",
        state_names="the states' names", input_names="the inputs' names",
        units="{key: unit} of every array"), vocab={"unit": ("t", "s"), "input": INPUT_NAMES})

_SENS = (
    E("<prefix>wrt", ("P",), "", "the parameters' dotted names", "U"),
    E("<prefix>values", ("P",), "parameter units", "their nominal values"),
    E("<prefix><signal>", ("T",), "signal unit", "the nominal signal: every state, LTR_t, "
      "LTR_s, and on path scenarios lateral_t, lateral_s"),
    E("<prefix>d_<signal>", ("P", "T"), "signal unit / parameter unit", "d signal / dp"),
    E("<prefix>n_<signal>", ("P", "T"), "signal unit", "p d signal / dp (normalised)"),
)
_RANK_SWEEP = (
    E("rank_wrt", ("R",), "", "every parameter of the model", "U", "with --rank"),
    E("rank_signals", ("S",), "", "the ranked signals", "U", "with --rank"),
    E("rank_peak", ("R", "S"), "signal unit", "peak |p d signal / dp|", when="with --rank"),
    E("sweep_speeds_kmh", ("V",), "km/h", "the sweep's speeds", when="with --sweep"),
    E("sweep_steer_deg", ("D",), "deg", "its final steering angles", when="with --sweep"),
    E("sweep_ratio_x_t_y_t", ("V", "D"), "-", "peak |p dx_t/dC_alpha,s| / peak |p dy_t/dC|",
      when="with --sweep"),
    E("sweep_lift_off", ("V", "D"), "", "a wheel of the nominal run lifted off", "b",
      "with --sweep"),
)
SENSITIVITY = Layout(
    "sensitivity", "npz", "Forward sensitivities of `jaxtruck sensitivity --out`; the "
    "open-loop study of `--closed-loop` under the prefix open_ (prefix empty otherwise)",
    {"P": "parameters", "T": "save times", "R": "ranked parameters", "S": "ranked signals",
     "V": "speeds", "D": "steering angles"},
    (E("t", ("T",), "s", "save times"), *_SENS, *_RANK_SWEEP),
    dict(_RUN, method="jacfwd, ode or central", loop="open or closed", wrt="the parameters",
         units="{signal: unit}", parameter_units="{parameter: unit}", layout="this layout",
         timings_s="wall times [s]"), vocab={"prefix": ("", "open_")})

_PRED = (
    E("t0", ("W",), "s", "window starts"),
    E("t", ("T",), "s", "time within a window"),
    E("eps", ("E",), "-", "the relative half-widths of the uniform distributions"),
    E("wrt", ("P",), "", "the perturbed parameters", "U"),
    E("run_t", ("Tr",), "s", "the nominal closed-loop run's times"),
    E("run_<state>", ("Tr",), "state unit", "the nominal closed-loop run"),
    E("path_x", ("G",), "m", "the path's X", when=_PATH),
    E("path_y", ("G",), "m", "the path's Y", when=_PATH),
    E("nominal_<state>", ("W", "T"), "state unit", "the nominal model's predictions"),
    E("eps<eps>_values", ("N", "P"), "parameter units", "the sampled models"),
    E("eps<eps>_status", ("W", "N"), "", "per window and sample, 0 ok (metadata "
      "status_codes)", "i"),
    E("eps<eps>_regime", ("W", "N"), "", "per window and sample, where it left the model's "
      "regime: bits 1 wheel lift-off, 2 low speed, 4 reversing (0 none)", "i"),
    E("eps<eps>_<state>", ("W", "N", "T"), "state unit", "the samples' predictions (NaN "
      "where failed)", when="for --states"),
    E("eps<eps>_min_<state>", ("W", "T"), "state unit", "min over the samples",
      when="for --states"),
    E("eps<eps>_max_<state>", ("W", "T"), "state unit", "max over the samples",
      when="for --states"),
    E("eps<eps>_q_<state>", ("Q", "W", "T"), "state unit", "the quantiles", when="for --states"),
)
_BEYOND = (
    E("beyond_window", (), "", "the window of the largest nominal peak trailer roll", "i",
      "with --beyond"),
    E("beyond_t0", (), "s", "its start", when="with --beyond"),
    E("beyond_eps<eps>_mc_risk", ("M",), "rad", "Monte Carlo peak |trailer roll| per sample "
      "(NaN where failed)", when="with --beyond"),
    E("beyond_eps<eps>_lin_mean", (), "rad", "linearised mean", when="with --beyond"),
    E("beyond_eps<eps>_lin_std", (), "rad", "linearised standard deviation",
      when="with --beyond"),
    E("beyond_eps<eps>_ut_mean", (), "rad", "sigma-point mean", when="with --beyond"),
    E("beyond_eps<eps>_ut_std", (), "rad", "sigma-point standard deviation",
      when="with --beyond"),
    E("beyond_eps<eps>_worst_risk", (), "rad", "the worst case found",
      when="with --beyond (and the worst-case search)"),
    E("beyond_eps<eps>_worst_values", ("P",), "parameter units", "its parameters",
      when="with --beyond (and the worst-case search)"),
)
PREDICT = Layout(
    "predict", "npz", "The re-initialised horizon predictions of `jaxtruck predict --out`, per "
    "eps under the prefix eps<eps>_ (e.g. eps0.05_)",
    {"W": "windows", "T": "times in a window", "E": "eps values", "P": "parameters",
     "N": "samples", "Q": "quantiles", "Tr": "times of the nominal run", "G": "path grid",
     "M": "Monte Carlo samples"},
    (*_PRED, E("quantiles", ("Q",), "-", "the envelope quantiles"), *_BEYOND),
    dict(_RUN, wrt="the parameters", eps="the eps values", samples="samples per eps",
         seed="the seed", reinit_s="time between restarts [s]", horizon_s="horizon [s]",
         dt_s="save step [s]", quantiles="envelope quantiles", states="states written",
         state_names="every state", distribution="the distribution", layout="this layout",
         status_codes="the meaning of each status", summary="per eps: peak roll, failures",
         dtype="float64 or float32", devices="the devices", timings_s="wall times [s]"))

_RUNS = "<run>: without_ (the scenario as it is) or with_ (speed adaptation)"
WARN = Layout(
    "warn", "npz", "Warning and speed adaptation on unknown plants (`jaxtruck warn --out`)",
    {"P": "true plants", "k": "uncertain parameters", "K": "decisions", "Tp": "times of a "
     "prediction", "T0": "times without adaptation", "T1": "times with adaptation",
     "I": "indicators", "R": "table rows", "C": "checks", "A": "acting indicators"},
    (E("t_decision", ("K",), "s", "decision times"),
     E("t_prediction", ("Tp",), "s", "time after a decision of the predictions"),
     E("plant_values", ("P", "k"), "parameter units", "the true plants' values of wrt"),
     E("wrt", ("k",), "", "the uncertain parameters", "U"),
     E("indicators", ("I",), "", "the indicator names (roll_t, roll_s, ltr, lane)", "U"),
     E("active_indicators", ("A",), "", "those the supervisor acted on", "U"),
     E("level", ("P", "K"), "", "warning level per decision (0 none, 1 caution, 2 warning, "
       "3 critical)", "i"),
     E("command", ("P", "K"), "m/s", "the speed limit commanded (v_free: none)"),
     E("v_free", ("P",), "m/s", "the no-limit command"),
     E("exceedance", ("P", "K"), "-", "the predicted probability of exceeding a limit"),
     E("worst", ("P", "K"), "-", "the worst predicted indicator ratio"),
     E("without_t", ("T0",), "s", "times without adaptation"),
     E("with_t", ("T1",), "s", "times with adaptation"),
     E("without_roll_s", ("P", "T0"), "rad", "trailer roll without adaptation"),
     E("without_vx", ("P", "T0"), "m/s", "speed without adaptation"),
     E("with_<state>", ("P", "T1"), "state unit", "roll_t, roll_s, roll_rate_s, vx with "
       "adaptation"),
     E("with_target", ("P", "T1"), "m/s", "the target speed with adaptation"),
     E("with_s_path", ("P", "T1"), "m", "arc length along the path with adaptation"),
     E("ratio_<indicator>", ("P", "T1"), "-", "the adapted plants' indicator ratios"),
     E("<run>t_complete", ("P",), "s", "when the run completed the route (" + _RUNS + ")"),
     E("<run>peak", ("P", "I"), "-", "largest ratio of each indicator"),
     E("<run>peak_roll_s", ("P",), "rad", "largest trailer roll"),
     E("<run>oscillations", ("P",), "", "roll-rate sign changes above the threshold", "i"),
     E("<run>lane_events", ("P",), "", "lane-departure events", "i"),
     E("<run>min_speed", ("P",), "m/s", "lowest speed"),
     E("<run>failed", ("P",), "", "the run's solve failed", "b"),
     E("table_names", ("R",), "", "the comparison's rows", "U"),
     E("table_without", ("R",), "row unit", "without adaptation"),
     E("table_with", ("R",), "row unit", "with adaptation"),
     E("check_names", ("C",), "", "the checks", "U"),
     E("check_passed", ("C",), "", "whether each passed", "b"),
     E("nominal_<run>t", ("T1",), "s", "the nominal plant's times"),
     E("nominal_<run>roll_s", ("T1",), "rad", "the nominal plant's trailer roll"),
     E("nominal_<run>vx", ("T1",), "m/s", "the nominal plant's speed"),
     E("nominal_<run>target", ("T1",), "m/s", "its target speed"),
     E("nominal_<run>level", ("K",), "", "its warning levels", "i"),
     E("nominal_<run>roll_s_lower", ("K", "Tp"), "rad", "predicted trailer roll, min over the "
       "models"),
     E("nominal_<run>roll_s_upper", ("K", "Tp"), "rad", "the same, max"),
     E("nominal_<run>roll_s_nominal", ("K", "Tp"), "rad", "the same, nominal model"),
     E("nominal_<run>t_end", (), "s", "when it reached the route's end")),
    dict(_RUN, eps="the distribution's half-width", wrt="the parameters", plants="plants",
         samples="the supervisor's models", seed="the seed", roll_limit_deg="[deg]",
         ltr_limit="[-]", indicators="acting indicators", interval_s="[s]", horizon_s="[s]",
         duration_s="[s]", route_end_m="[m]", law="the speed law", adaptation="its settings",
         distribution="the distribution", layout="this layout", levels="level names",
         table="the comparison", checks="the checks", dtype="float64 or float32",
         devices="the devices", timings_s="wall times [s]", roll_limit_rad="[rad]"),
    vocab={"run": ("without_", "with_"),
           "state": ("roll_t", "roll_s", "roll_rate_s", "vx"),
           "indicator": ("roll_t", "roll_s", "ltr", "lane")})

_METHOD = "<method>: none_, rule_, plan_speed_ or plan_speed_offset_ (those compared)"
_PLANNER = "<planner>: plan_speed_ or plan_speed_offset_ (those compared)"
PLAN = Layout(
    "plan", "npz", "The robust planner against the paper's rule on unknown plants "
    "(`jaxtruck plan --out`)",
    {"P": "true plants", "k": "uncertain parameters", "K": "decisions", "N": "plan knots",
     "T": "save times of a planner's run", "I": "indicators", "J": "the planner's indicators",
     "M": "methods", "R": "table rows", "C": "checks"},
    (E("methods", ("M",), "", "the methods compared (none, rule, plan-speed, "
       "plan-speed-offset)", "U"),
     E("plant_values", ("P", "k"), "parameter units", "the true plants' values of wrt"),
     E("wrt", ("k",), "", "the uncertain parameters", "U"),
     E("indicators", ("I",), "", "the indicator names (roll_t, roll_s, ltr, lane)", "U"),
     E("plan_indicators", ("J",), "", "the planner's (roll_t, roll_s, ltr, lane_t, lane_s)",
       "U"),
     E("<method>t_complete", ("P",), "s", "when the run completed the route (NaN: it did "
       "not; " + _METHOD + ")"),
     E("<method>peak", ("P", "I"), "-", "largest ratio of each indicator"),
     E("<method>margin_s", ("P",), "m", "the trailer's worst lane margin (< 0 outside)"),
     E("<method>margin_t", ("P",), "m", "the tractor's worst lane margin"),
     E("<method>mean_speed", ("P",), "m/s", "mean speed over the route"),
     E("<method>min_speed", ("P",), "m/s", "lowest speed"),
     E("<method>failed", ("P",), "", "the run's solve failed", "b"),
     E("t", ("T",), "s", "save times of the planners' runs", when="with a planner"),
     E("t_decision", ("K",), "s", "decision times", when="with a planner"),
     E("<planner>speed_plan", ("P", "K", "N"), "m/s", "the speed plan kept at each decision "
       "(" + _PLANNER + ")", when="with a planner"),
     E("<planner>offset_plan", ("P", "K", "N"), "m", "the lateral offset plan kept",
       when="with a planner"),
     E("<planner>risk", ("P", "K", "J"), "-", "its risk (CVaR of each indicator's ratio)",
       when="with a planner"),
     E("<planner>risk_start", ("P", "K", "J"), "-", "the risk of the plan it started from",
       when="with a planner"),
     E("<planner>safe", ("P", "K"), "", "a safe plan was found", "b", when="with a planner"),
     E("<planner>vx", ("P", "T"), "m/s", "speed", when="with a planner"),
     E("<planner>target", ("P", "T"), "m/s", "target speed", when="with a planner"),
     E("<planner>offset", ("P", "T"), "m", "planned lateral offset", when="with a planner"),
     E("<planner>s_path", ("P", "T"), "m", "arc length along the path", when="with a planner"),
     E("<planner>lane_margin_s", ("P", "T"), "m", "the trailer's lane margin",
       when="with a planner"),
     E("table_names", ("R",), "", "the comparison's rows", "U"),
     E("table_values", ("R", "M"), "row unit", "one column per method"),
     E("check_names", ("C",), "", "the targets", "U"),
     E("check_passed", ("C",), "", "whether each was met", "b")),
    dict(_RUN, eps="the distribution's half-width", wrt="the parameters", plants="plants",
         samples="the supervisors' models", seed="the seed", methods="the methods",
         planner="the planner's settings", rule="the rule's settings",
         distribution="the distribution", layout="this layout", table="the comparison",
         checks="the targets", dtype="float64 or float32", devices="the devices",
         timings_s="wall times [s]"),
    vocab={"method": ("none_", "rule_", "plan_speed_", "plan_speed_offset_"),
           "planner": ("plan_speed_", "plan_speed_offset_")})

FIT_REPORT = Layout(
    "fit-report", "json", "The report of `jaxtruck fit --report`", {"k": "free parameters",
                                                                    "H": "the start and each step"},
    (E("names", ("k",), "", "the free parameters", "U"),
     E("start", ("k",), "parameter units", "start values"),
     E("values", ("k",), "parameter units", "the estimate"),
     E("std", ("k",), "parameter units", "standard errors (Gauss-Newton sandwich)"),
     E("correlation", ("k", "k"), "-", "correlations"),
     E("covariance", ("k", "k"), "parameter units squared", "covariance"),
     E("unidentifiable", ("k",), "", "flagged: the data cannot pin it down", "b"),
     E("units", (), "", "{parameter: unit}", "J"),
     E("fit_train", (), "%", "{run: {signal: fit %}} of the training runs", "J"),
     E("fit_holdout", (), "%", "the same for the held-out runs", "J"),
     E("fit_cap_holdout", (), "%", "the noise-limited caps of the held-out runs", "J",
       when="written by jaxtruck fit"),
     E("fit_cap_train", (), "%", "{run: {signal: noise-limited cap of the fit %}}: "
       "100 (1 - sigma sqrt(N) / norm(y - mean y)), what the noise-free signal would score",
       "J"),
     E("loss_history", ("H",), "-", "the loss at the start and after each step (steps + 1)"),
     E("steps", (), "", "optimiser steps", "i"),
     E("method", (), "", "lm, lbfgs or adam", "U"),
     E("loss", (), "", "output-error or multiple-shooting", "U"),
     E("segment_s", (), "s", "multiple-shooting segment length (null for output error)", "J"),
     E("success", (), "", "converged", "b"),
     E("seconds", (), "s", "wall time of the fit"),
     E("data", (), "", "the data set", "U"),
     E("holdout", (), "", "held-out runs", "J"),
     E("solver", (), "", "solver name and tolerances", "J"),
     E("tyres", (), "", "the tyre model (--tyres)", "U", when="written by jaxtruck fit"),
     E("versions", (), "", "jaxtruck, JAX and Diffrax versions", "J")))

RECORDING = Layout(
    "recording", "csv or npz", "A recording: one run of the vehicle (`jaxtruck make-data`, or "
    "measured). CSV: a header of `name [unit]` fields, `#` comment lines, the metadata as "
    "the JSON of a `# metadata:` comment; npz: one array per name and a JSON metadata entry "
    "with the units. Metadata (both formats, optional): `v0` the initial speed [m/s], `noise` "
    "{signal: white-noise standard deviation, SI}, `sensors` {`ay_t` or `ay_s`: {x, y, z} "
    "[m]} the accelerometer's position in the unit's body frame (x forward, y left, z up) "
    "from its CoG, and free keys", {"T": "samples"},
    (E("t", ("T",), "s", "strictly increasing times"),
     E("delta_f", ("T",), "rad", "front steering angle (input, never NaN)"),
     E("kappa_left", ("T",), "-", "left drive slip (input)", when="with the drive slips"),
     E("kappa_right", ("T",), "-", "right drive slip (input)", when="with the drive slips"),
     E("v_target", ("T",), "m/s", "target speed the PI slip controller tracks (input)",
       when="speed-controlled runs"),
     E("<signal>", ("T",), "signal unit", "a measured signal (a state or an output; NaN where "
       "missing)")),
    {"units": "{column: unit} (npz)"})

_CL = tuple(E("cl_" + e.key, tuple("Tc" if d == "T" else d for d in e.shape), e.unit,
              e.meaning + " (closed-loop sensitivities on IC; cl_open_: open loop)", e.dtype,
              "at the full size") for e in _SENS)
PAPER_SENSITIVITY = Layout(
    "paper-sensitivity", "npz", "sensitivity.npz of `jaxtruck paper`: the `sensitivity` "
    "layout of the ramp steer, the sweep, and at the full size the ranking and the closed-loop "
    "study on IC", {**SENSITIVITY.dims, "Tc": "save times on IC"},
    (E("t", ("T",), "s", "save times"), *_SENS, *_RANK_SWEEP,
     E("cl_t", ("Tc",), "s", "save times on IC", when="at the full size"), *_CL),
    {"study": "sensitivity", "sizes": "the run's sizes", "measured": "what the claims read"},
    vocab={"prefix": ("", "open_")})

PAPER_ESTIMATION = Layout(
    "paper-estimation", "npz", "estimation.npz of `jaxtruck paper`: the fitted parameters and "
    "every run's measured, start and fitted signals", {"k": "fitted parameters",
                                                       "T_<run>": "samples of a run",
                                                       "m_<run>": "signals of a run"},
    (E("names", ("k",), "", "the fitted parameters", "U"),
     E("truth", ("k",), "parameter units", "the true values"),
     E("start", ("k",), "parameter units", "start values"),
     E("values", ("k",), "parameter units", "the estimate"),
     E("std", ("k",), "parameter units", "standard errors"),
     E("correlation", ("k", "k"), "-", "correlations"),
     E("covariance", ("k", "k"), "parameter units squared", "covariance"),
     E("<run>_t", ("T_<run>",), "s", "a run's times"),
     E("<run>_measured", ("T_<run>", "m_<run>"), "signal units", "measured (NaN: missing)"),
     E("<run>_start", ("T_<run>", "m_<run>"), "signal units", "predicted by the start values"),
     E("<run>_fitted", ("T_<run>", "m_<run>"), "signal units", "predicted by the estimate"),
     E("<run>_signals", ("m_<run>",), "", "the signals' names", "U")),
    {"study": "estimation", "sizes": "the run's sizes", "measured": "what the claims read"})

PAPER_LIMITS = Layout(
    "paper-limits", "npz", "limits.npz of `jaxtruck paper`: on the increasing curve over a grid "
    "of speeds, when the trailer lifts a wheel and when the tractor leaves its lane, for each "
    "<case> (linear_all: the linear tyre, any mu; magic_formula_<mu>: the Magic Formula tyre on "
    "a road of friction mu)", {"S": "speeds of the grid"},
    (E("speeds_kmh", ("S",), "km/h", "the speed grid"),
     E("<case>_lift_off_t", ("S",), "s", "first trailer wheel lift-off before the route's "
       "end (inf: none)"),
     E("<case>_lane_departure_t", ("S",), "s", "first time the tractor's outline is over a "
       "lane edge before the route's end (inf: never)"),
     E("<case>_success", ("S",), "", "the solve succeeded", "b")),
    {"study": "limits", "sizes": "the run's sizes", "measured": "the limit speeds [km/h]"})

PAPER_REPORT = Layout(
    "paper-report", "json", "report.json of `jaxtruck paper`: the claims with their verdicts, "
    "what was measured, and the run's settings", {},
    (E("meta", (), "", "size, sizes, stages, command, date (UTC), figures, timings_s, versions, "
       "devices, machine, params_toml, files", "J"),
     E("claims", (), "", "per claim: id, where, paper, how, jaxtruck, verdict", "J"),
     E("measured", (), "", "{study: what its claims read}", "J")))

LAYOUTS = (SIMULATE, SENSITIVITY, PREDICT, WARN, PLAN, FIT_REPORT, RECORDING, PAPER_SENSITIVITY,
           PAPER_ESTIMATION, PAPER_LIMITS, PAPER_REPORT)
"""Every layout, in the order of the documentation."""

PAPER_STUDY = {"sensitivity": PAPER_SENSITIVITY, "prediction_increasing-curve": PREDICT,
               "prediction_overtake": PREDICT, "adaptation": WARN,
               "estimation": PAPER_ESTIMATION, "limits": PAPER_LIMITS, "planning": PLAN}
"""The layout of each `jaxtruck paper` stage's npz."""


def markdown() -> str:
    """Every layout as the documentation's Markdown."""
    head = ("# File layouts\n\nEvery file jaxtruck writes, key by key (made from "
            "`jaxtruck.io.LAYOUTS`; a test checks every written file against them). Keys "
            "with `<placeholders>` stand for one key per name: `<state>` every state "
            "(`STATE_NAMES`), `<station>` every tyre station (`front_L`, ...), `<signal>` a "
            "measured or sensitivity signal, `<eps>` an eps value as `%g` (0.05, 0.1).\n\n")
    return head + "\n".join(layout.markdown() for layout in LAYOUTS)
