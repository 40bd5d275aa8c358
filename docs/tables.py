"""The documentation's tables of measured numbers, made from committed JSON files only:

- `docs/data/bench-suite.json`: written by `python benchmarks/run.py --out FILE`;
- `docs/data/paper-report.json`: the `report.json` of a full-size `jaxtruck paper` run;
- `docs/data/paper-report-quick-linear.json`, `paper-report-quick-mf.json`: the `report.json`
  of `jaxtruck paper --quick` with the linear tyre and with `--tyres mf`;
- `docs/data/plan-ic.json`, `plan-ot.json`: written by `jaxtruck plan --summary FILE` (the
  planner against the rule on the increasing curve and on the overtake, eps 15 %), and
  `plan-ic-eps10.json` and the like: the same at another eps;
- `docs/data/bench-planning.json`: written by `python benchmarks/bench_planning.py --out FILE`;
- `docs/data/bench-env.json`: written by `python benchmarks/bench_env.py --out FILE`;
- `docs/data/learn-apg.json`: written by `jaxtruck learn --summary FILE`;
- `docs/data/learn-compare.json`: written by `python benchmarks/learn_compare.py --out FILE`;
- `docs/data/bench-stages.json`: written by `python benchmarks/bench_stages.py --out FILE`;
- `docs/data/bench-form.json`, `bench-form-mof-mlir.json`: written by
  `python benchmarks/bench_form.py --out FILE`, with XLA's settings of `configure_host` and
  with `--fusion-emitters --multi-output-fusion`;
- `docs/data/bench-layout.json`: written by `python benchmarks/bench_layout.py --out FILE`;
- `docs/data/bench-suite-forward-default.json`, `bench-suite-forward-scalar.json`,
  `bench-suite-forward-fused.json`, `bench-suite-forward-fused-mlir.json`: written by
  `python benchmarks/run.py --cases window,throughput --sizes 1e2,1e3,1e4,1e5 --out FILE`, the
  second with `--form scalar --fusion-emitters --multi-output-fusion`, the third with
  `--form scalar --multi-output-fusion --fused-loops --scan-stages --chunk-size 128`, the
  fourth with `--fusion-emitters` as well;
- `docs/data/bench-suite-derivatives-default.json`, `bench-suite-derivatives-fused.json`:
  written by `python benchmarks/run.py --cases sensitivities,pem --out FILE`, the second with
  `--fused-loops`.

Each table says which file and which command its numbers come from. The site's build hook
(`docs/hooks.py`) puts a table where a page has the line `<!-- generated: NAME -->`;
`python docs/tables.py [NAME ...]` prints them (all by default), which is how a new JSON is
checked before it is committed.
"""

import json
import sys
from collections.abc import Callable
from functools import cache
from pathlib import Path


DATA = Path(__file__).resolve().parent / "data"
BENCH = DATA / "bench-suite.json"
PAPER = DATA / "paper-report.json"
PAPER_QUICK_LINEAR = DATA / "paper-report-quick-linear.json"
PAPER_QUICK_MF = DATA / "paper-report-quick-mf.json"
PLAN_IC = DATA / "plan-ic.json"
PLAN_OT = DATA / "plan-ot.json"
BENCH_PLANNING = DATA / "bench-planning.json"
BENCH_ENV = DATA / "bench-env.json"
LEARN_APG = DATA / "learn-apg.json"
LEARN_COMPARE = DATA / "learn-compare.json"
BENCH_STAGES = DATA / "bench-stages.json"
BENCH_FORM = DATA / "bench-form.json"
BENCH_FORM_MOF = DATA / "bench-form-mof-mlir.json"
BENCH_LAYOUT = DATA / "bench-layout.json"
SUITE_FORWARD = (DATA / "bench-suite-forward-default.json",
                 DATA / "bench-suite-forward-scalar.json",
                 DATA / "bench-suite-forward-fused.json",
                 DATA / "bench-suite-forward-fused-mlir.json")
SUITE_FUSED = (DATA / "bench-suite-derivatives-default.json",
               DATA / "bench-suite-derivatives-fused.json")


@cache
def _load(path: Path) -> dict:
    return json.loads(path.read_text())


def _g(x: float | None, digits: int = 2) -> str:
    """A number to `digits` significant digits, thousands spaced (1 234), or a dash."""
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if abs(x) >= 1000:
        return f"{x:,.0f}".replace(",", " ")
    if x == 0 or 1e-3 <= abs(x):
        return f"{x:.{digits}g}" if abs(x) < 10 ** digits else f"{x:.0f}"
    return f"{x:.{max(digits - 1, 0)}e}"


def _ms(seconds: float | None) -> str:
    return "-" if seconds is None else _g(1e3 * seconds, 3)


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _source(path: Path, command: str, date: str | None) -> str:
    when = f", {date}" if date else ""
    return f"*From `docs/data/{path.name}`, written by `{command}`{when}.*"


# ------------------------------------------------------------------ the paper's report
def paper_run() -> str:
    r = _load(PAPER)
    m = r["meta"]
    v = m["versions"]
    counts: dict[str, int] = {}
    for c in r["claims"]:
        counts[c["verdict"]] = counts.get(c["verdict"], 0) + 1
    verdicts = ", ".join(f"{n} {k}" for k, n in counts.items())
    rows = [[stage, _g(t, 3)] for stage, t in m["timings_s"].items()]
    return "\n".join([
        f"- command: `{m.get('command', 'jaxtruck paper')}` ({m['size']} size, seed 0)",
        f"- machine: {m['machine']}, devices {', '.join(m['devices'])}",
        f"- versions: jaxtruck {v.get('jaxtruck')}, JAX {v.get('jax')}, Diffrax "
        f"{v.get('diffrax')}" + (f", commit `{v['commit'][:10]}`" if v.get("commit") else ""),
        f"- the paper's {len(r['claims'])} claims: {verdicts}",
        "",
        _table(["stage", "wall time [s]"], rows),
        "",
        "The stages run side by side in worker processes (`--jobs`), so the total is less "
        "than their sum.",
        "",
        _source(PAPER, m.get("command", "jaxtruck paper"), m.get("date")),
    ])


def paper_claims() -> str:
    r = _load(PAPER)
    rows = [[f"`{c['id']}`", c["where"], c["jaxtruck"].replace("|", "\\|"),
             f"**{c['verdict']}**"] for c in r["claims"]]
    out = [_table(["claim", "paper", f"jaxtruck ({r['meta']['size']} size)", "verdict"], rows),
           "", "What each claim says, and how jaxtruck turns it into a number and a verdict:", ""]
    for c in r["claims"]:
        out += [f'??? note "`{c["id"]}` ({c["where"]})"', "",
                f"    **The paper:** {c['paper']}", "",
                f"    **Measured as:** {c['how']}", ""]
    out.append(_source(PAPER, r["meta"].get("command", "jaxtruck paper"), r["meta"].get("date")))
    return "\n".join(out)


def paper_claims_by_tyre() -> str:
    """The claims of the quick runs with the linear and the Magic Formula tyre, side by side."""
    lin, mf = _load(PAPER_QUICK_LINEAR), _load(PAPER_QUICK_MF)
    other = {c["id"]: c for c in mf["claims"]}
    rows = []
    for c in lin["claims"]:
        m = other.get(c["id"])
        if m is None:
            continue
        changed = "**changed**" if m["verdict"] != c["verdict"] else ""
        rows.append([f"`{c['id']}`", c["jaxtruck"].replace("|", "\\|"), c["verdict"],
                     m["jaxtruck"].replace("|", "\\|"), m["verdict"], changed])
    head = ["claim", "linear tyre", "verdict", "Magic Formula tyre (`mf`)", "verdict", ""]
    return "\n".join([_table(head, rows), "",
                      _source(PAPER_QUICK_LINEAR, lin["meta"].get("command", "jaxtruck paper"),
                              lin["meta"].get("date")),
                      _source(PAPER_QUICK_MF, mf["meta"].get("command", "jaxtruck paper"),
                              mf["meta"].get("date"))])


# ------------------------------------------------------------------ robust planning
_METHOD_NAMES = {"none": "(i) no adaptation", "rule": "(ii) the rule",
                 "plan-speed": "(iii) planner, speed", "plan-speed-offset":
                 "(iv) planner, speed and offset"}


_PLAN_ROWS = ("plants (all runs solved)", "plants exceeding the roll limit [%]",
              "plants exceeding the LTR limit [%]",
              "plants with the trailer outside its lane [%]",
              "plants with the tractor outside its lane [%]",
              "trailer's worst lane margin, min [m]", "trailer's worst lane margin, mean [m]",
              "peak trailer roll, max [deg]", "peak |LTR| / limit, max [-]",
              "plants that completed the route [%]", "time to complete, mean [s]",
              "time to complete, max [s]", "mean speed, mean [km/h]",
              "lowest speed, mean [km/h]")  # the order of `PlanningComparison.table`


def _without_paths(command: str) -> str:
    """A command line without the values of its output flags (where the files went)."""
    words, out = command.split(), []
    for w in words:
        if out and out[-1] in ("--out", "--summary", "--plot"):
            out.pop()
            continue
        out.append(w)
    return " ".join(out)


def _predictions(planner: dict) -> str:
    """The planner's predictions: fixed RK4 steps, or (`step` None, or a file written before
    the setting existed) the adaptive solver."""
    if planner.get("step") is None:
        return f"adaptive predictions (Tsit5, rtol {planner['rtol']:g})"
    if "step_used" in planner:
        return f"predictions in RK4 steps of {planner['step_used']:g} s"
    return f"predictions in RK4 steps of at most {planner['step']:g} s"


def plan_comparison(path: Path = PLAN_IC) -> str:
    """The four methods on the same unknown plants, one column each, and the targets."""
    d = _load(path)
    methods = d["methods"]
    order = sorted(d["table"], key=lambda n: _PLAN_ROWS.index(n) if n in _PLAN_ROWS else 99)
    rows = [[name.replace("|", "\\|")] + [_g(d["table"][name][m], 3) for m in methods]
            for name in order]
    targets = "; ".join(f"{k}: **{'met' if v else 'not met'}**" for k, v in d["checks"].items())
    meta = d["machine"]
    head = (f"{d['plants']} plants and {d['samples']} models from U(mu -+ "
            f"{100 * d['eps']:g} % mu) over the paper's six parameters, seed {d['seed']}, "
            f"{d['scenario']}; planner: {d['planner']['iterations']} Adam steps a decision, "
            f"horizon {d['planner']['horizon']:g} s, tail {d['planner']['tail']:g} s, "
            f"offset at most {d['planner']['offset_max']:g} m, {_predictions(d['planner'])}; "
            f"{_g(d['timings_s']['comparison'], 3)} s on {meta['cpu_count']} CPU cores.")
    return "\n".join([head, "", _table([""] + [_METHOD_NAMES[m] for m in methods], rows), "",
                      f"Targets for (iv): {targets}.", "",
                      _source(path, _without_paths(meta["command"]), meta["date"])])


def plan_by_eps() -> str:
    """Every committed comparison (`plan-*.json`), one row per scenario and eps: the rule
    against the planners on the limits, the trailer's lane and speed."""
    files = sorted(DATA.glob("plan-*.json"),
                   key=lambda p: (_load(p)["scenario"] != "increasing-curve", _load(p)["eps"]))
    rows = []
    for path in files:
        d = _load(path)
        t = d["table"]
        rows.append([d["scenario"], f"{100 * d['eps']:g}", str(d["plants"]), str(d["samples"]),
                     _methods(t["plants exceeding the roll limit [%]"], "none", "rule", "iv"),
                     _methods(t["plants exceeding the LTR limit [%]"], "none", "rule", "iv"),
                     _methods(t["plants with the trailer outside its lane [%]"],
                              "rule", "plan-speed", "iv"),
                     _methods(t["trailer's worst lane margin, min [m]"], "rule", "iv"),
                     _methods(t["mean speed, mean [km/h]"], "rule", "iv"),
                     _methods(t["plants that completed the route [%]"], "iv"),
                     _predictions(d["planner"]), f"`{path.name}`"])
    head = ["scenario", "eps [%]", "plants", "models", "roll exceeded [%], (i) / (ii) / (iv)",
            "LTR exceeded [%], (i) / (ii) / (iv)", "trailer out of lane [%], (ii) / (iii) / (iv)",
            "trailer's worst margin [m], (ii) / (iv)", "mean speed [km/h], (ii) / (iv)",
            "(iv) completed [%]", "planner's predictions", "file"]
    return (_table(head, rows) + "\n\n*Each row from its file in `docs/data/`, written by "
            "`jaxtruck plan --scenario NAME --plants P --samples N --eps EPS --summary FILE` "
            "with the row's values (the file's own command line is in its `machine` entry).*")


def _methods(row: dict, *methods: str) -> str:
    """One table row's values for `methods` ("iv": the planner with offset), a / b / c."""
    return " / ".join(_g(row["plan-speed-offset" if m == "iv" else m], 3) for m in methods)


def plan_realtime() -> str:
    """One decision's compute time against the 1 s period, per number of models."""
    d = _load(BENCH_PLANNING)
    rows = [[str(c["models"]), _g(c["compile_s"], 3), _ms(c["forward_risk_median_s"]),
             _ms(c["iteration_median_s"]), _g(c["gradient_over_forward"], 3),
             _ms(c["decision_median_s"]), _g(c["realtime_ratio"], 3), str(c["iterations_in_1s"]),
             _ms(c["adaptive"]["iteration_median_s"]), _g(c["adaptive"]["compile_s"], 3),
             _g(c["iteration_vs_adaptive"], 2)]
            for c in d["cases"].values()]
    head = ["models (N + nominal)", "compile [s]", "risk, forward [ms]", "one iteration [ms]",
            "iteration / forward", f"decision ({d['settings']['iterations']} iterations) [ms]",
            "decision / 1 s", "iterations in 1 s", "adaptive: one iteration [ms]",
            "adaptive: compile [s]", "iteration, fixed / adaptive"]
    m = d["machine"]
    return "\n".join([_table(head, rows), "",
                      f"*{m['processor']}, {m['cpu_count']} cores, {m['devices']} device(s), "
                      f"{m['dtype']}; predictions in fixed RK4 steps of "
                      f"{d['settings']['step_s']:g} s, the adaptive baseline Tsit5 at rtol "
                      f"{d['settings']['rtol']:g}.*", _source(BENCH_PLANNING, m["command"],
                                                             m["date"])])


def env_throughput() -> str:
    """Batched environment steps per second, with and without the gradient."""
    d = _load(BENCH_ENV)
    rows = [[str(r["trucks"]), str(r["devices"]), _g(r["compile_s"]["forward"], 3),
             _g(r["compile_s"]["gradient"], 3), _g(r["steps_per_s"], 3),
             _g(r["steps_per_s_with_gradient"], 3), _g(r["gradient_over_forward"], 3)]
            for r in d["sizes"].values()]
    head = ["trucks", "devices", "compile [s]", "compile, gradient [s]", "truck steps / s",
            "with gradient", "gradient / forward"]
    m = d["machine"]
    return "\n".join([_table(head, rows), "",
                      f"*{m['processor']}, {m['cpu_count']} cores, {m['dtype']}; "
                      f"a step of {d['env']['dt']:g} s is {d['env']['substeps']} RK4 steps; the "
                      f"gradient in passes of at most "
                      f"{max(r.get('grad_chunk', r['trucks']) for r in d['sizes'].values())} "
                      f"trucks.*",
                      _source(BENCH_ENV, m["command"], m["date"])])


def bench_stages() -> str:
    """The RK4 scan's stages as a loop against the four calls written out."""
    d = _load(BENCH_STAGES)
    c = d["cases"]
    cases = [(f"window, N = {_g(int(n), 3)}", r) for n, r in c["window"].items()]
    cases += [("six sensitivities (jacfwd)", c["sensitivities"]),
              (f"environment, {d['env_trucks']} trucks x 10 steps", c["environment"]["forward"]),
              ("environment, its gradient", c["environment"]["gradient"])]
    rows = [[name, _g(r["unrolled"]["compile_s"], 3), _g(r["loop"]["compile_s"], 3),
             _ms(r["unrolled"]["median_s"]), _ms(r["loop"]["median_s"]),
             _g(r["loop_over_unrolled"]["run"], 3), _g(r["max_state_difference"], 2)]
            for name, r in cases]
    head = ["case", "compile, written out [s]", "compile, loop [s]", "run, written out [ms]",
            "run, loop [ms]", "run: loop / written out", "largest state difference"]
    m = d["machine"]
    return "\n".join([_table(head, rows), "",
                      f"*{m['processor']}, {m['cpu_count']} cores, {m['dtype']}, "
                      f"{m['devices']} host devices; run times are medians of interleaved "
                      f"calls.*", _source(BENCH_STAGES, m["command"], m["date"])])


def rk4_unroll() -> str:
    """The step loop's `unroll` on the window, per batch size: compile and run against the first
    value."""
    d = _load(BENCH_STAGES)
    rows = []
    for n, by in d["cases"]["unroll"].items():
        for u, r in by.items():
            rows.append([_g(int(n), 3), u, _g(r["compile_s"], 3), _ms(r["median_s"]),
                         _g(r["over_first"]["compile"], 3), _g(r["over_first"]["run"], 3),
                         _g(r["max_state_difference"], 2)])
    first = d["unroll"][0]
    head = ["N", "unroll", "compile [s]", "run [ms]", f"compile / unroll {first}",
            f"run / unroll {first}", "largest state difference"]
    m = d["machine"]
    return "\n".join([_table(head, rows), "",
                      f"*{m['processor']}, {m['cpu_count']} cores, {m['dtype']}, "
                      f"{m['devices']} host devices; the stages written out; run times are "
                      f"medians of interleaved calls.*",
                      _source(BENCH_STAGES, m["command"], m["date"])])


def _form_cases(d: dict) -> list[tuple[str, dict]]:
    """(name, row of the two forms) of each timed case of a `bench_form.py` JSON."""
    out = []
    for tyre, c in d["cases"].items():
        for n, by in c["window"].items():
            for kind, r in by.items():
                out.append((f"{tyre}: window, N = {_g(int(n), 3)}, {kind}", r))
        out += [(f"{tyre}: one rollout (Tsit5)", c["sensitivities"]["rollout"]),
                (f"{tyre}: six sensitivities (jacfwd)", c["sensitivities"]["jacfwd"]),
                (f"{tyre}: reverse-mode gradient", c["gradient"])]
    return out


def vector_field_forms() -> str:
    """The scalar form against the array form, with XLA's settings of `configure_host` and
    with the MLIR emitters and multi-output fusion; each ratio within its own run."""
    runs = [_load(BENCH_FORM), _load(BENCH_FORM_MOF)]
    rows = []
    for (name, a), (_, b) in zip(*(_form_cases(d) for d in runs)):
        rows.append([name] + [f"{_ms(r['arrays']['median_s'])} / {_ms(r['scalar']['median_s'])}"
                              f" = {_g(r['scalar']['over_first']['run'], 2)}"
                              for r in (a, b)]
                    + [f"{_g(r['arrays']['compile_s'], 2)} / {_g(r['scalar']['compile_s'], 2)}"
                       for r in (a, b)])
    head = ["case", "run [ms], arrays / scalar: default", "same: MLIR emitters + MOF",
            "compile [s]: default", "compile [s]: MLIR emitters + MOF"]
    counts = []
    tyre = next(iter(runs[0]["cases"]))
    for label, key, per in ((f"{tyre}: flops per sample (XLA's count), batch of 100", "flops",
                             100),
                            (f"{tyre}: fused kernels per evaluation, batch of 100", "fusions",
                             1)):
        cells = []
        for d in runs:
            c = next(iter(d["cases"].values()))["per_call"]
            cells.append(f"{_g(c['arrays']['batch_100'][key] / per, 4)} / "
                         f"{_g(c['scalar']['batch_100'][key] / per, 4)}")
        counts.append([label, *cells, "", ""])
    m = runs[0]["machine"]
    return "\n".join([_table(head, counts + rows), "",
                      f"*{m['processor']}, {m['cpu_count']} cores, {m['dtype']}, "
                      f"{m['devices']} host devices; run times are medians of interleaved "
                      f"calls; MOF: multi-output fusion.*",
                      _source(BENCH_FORM, m["command"], m["date"]),
                      _source(BENCH_FORM_MOF, runs[1]["machine"]["command"],
                              runs[1]["machine"]["date"])])


def batch_layout() -> str:
    """The RK4 scan's carry with the samples first against samples last, and `rollout`, on the
    window per form and N: run time and ratio to samples first."""
    d = _load(BENCH_LAYOUT)
    rows = []
    for form, by in d["cases"].items():
        for n, r in by.items():
            first, last, roll = r["samples first"], r["samples last"], r["rollout"]
            host = r.get("samples first, to host")  # (not in runs before it was added)
            rows.append([form, _g(int(n), 3), _ms(first["median_s"]),
                         _g(int(n) / first["median_s"], 3), _ms(last["median_s"]),
                         _g(last["over_first"]["run"], 3), _ms(roll["median_s"]),
                         _g(roll["over_first"]["run"], 3),
                         "-" if host is None else _g(roll["median_s"] / host["median_s"], 3),
                         f"{_g(last['max_state_difference'], 2)} / "
                         f"{_g(roll['max_state_difference'], 2)}"])
    head = ["form", "N", "samples first [ms]", "samples first [samples/s]",
            "samples last [ms]", "last / first", "`rollout` [ms]", "`rollout` / first",
            "`rollout` / first, to host",
            "state difference to first: last / `rollout`"]
    m = d["machine"]
    return "\n".join([_table(head, rows), "",
                      f"*{m['processor']}, {m['cpu_count']} cores, {m['dtype']}, "
                      f"{d['devices']} host devices, chunks of {d['chunk_size']} a device (N / "
                      f"devices where fewer); run times are medians of interleaved calls.*",
                      _source(BENCH_LAYOUT, m["command"], m["date"])])


def _setting(d: dict) -> str:
    """A suite run's settings in words, read from what it recorded (form, stages, XLA_FLAGS,
    the command's chunk size)."""
    flags, argv = d["machine"]["xla_flags"], d["machine"]["command"].split()
    words = ["scalar form" if d["workload"].get("form") == "scalar" else "array form"]
    if "xla_cpu_use_fusion_emitters=false" not in flags:
        words.append("MLIR emitters")
    if "xla_cpu_use_multi_output_fusion" in flags:
        words.append("multi-output fusion")
    if "xla_cpu_small_while_loop_byte_threshold" in flags:
        words.append("fused loops")
    if d["workload"].get("scan_stages"):
        words.append("stages as a loop")
    if "--chunk-size" in argv:
        words.append(f"chunks of {argv[argv.index('--chunk-size') + 1]}")
    return ", ".join(words) if len(words) > 1 else "array form, defaults"


def _run_sources(paths) -> list[str]:
    """The source line of each suite run, from the command and date it recorded."""
    return [_source(p, _load(p)["machine"]["command"], _load(p)["machine"]["date"])
            for p in paths]


def forward_setting() -> str:
    """The suite's window and throughput against the CasADi C map: the default settings, the
    scalar form with XLA's MLIR emitters and multi-output fusion, and the scalar form with
    fused loops, with either emitters (one run each; each ratio within its run)."""
    rows = []
    for path in SUITE_FORWARD:
        d = _load(path)
        w = d["window"]
        ndev = d["machine"]["devices"]
        jt_w = w[f"jaxtruck rk4-scan 0.05, {ndev} device(s)"]
        c_w = w["casadi rk4-c dt 0.05, map 2 threads"]
        rows.append([_setting(d), _ms(jt_w["median_s"]), _ms(c_w["median_s"]),
                     _g(c_w["median_s"] / jt_w["median_s"], 3),
                     *(_g(r["ratio_jaxtruck_over_casadi"], 3)
                       for r in d["throughput"].values())])
    sizes = list(_load(SUITE_FORWARD[0])["throughput"])
    head = ["setting", "window, RK4 scan [ms]", "window, C map [ms]", "C map / jaxtruck",
            *(f"throughput / C map, N = {_g(int(n), 3)}" for n in sizes)]
    m = _load(SUITE_FORWARD[0])["machine"]
    return "\n".join([_table(head, rows), "",
                      f"*{m['processor']}, {m['cpu_count']} cores, {m['dtype']}, "
                      f"{m['devices']} host devices; medians.*",
                      *_run_sources(SUITE_FORWARD)])


def fused_loops() -> str:
    """Single solves and their derivatives with and without fused loops: the suite's
    sensitivity and PEM cases (jaxtruck's rows), each setting's own run."""
    default, fused = (_load(p) for p in SUITE_FUSED)
    rows = []
    for case in ("sensitivities", "pem"):
        for name, a in default[case].items():
            b = fused[case].get(name)
            if not name.startswith("jaxtruck") or not isinstance(b, dict):
                continue
            rows.append([name.removeprefix("jaxtruck "), _ms(a["median_s"]), _ms(b["median_s"]),
                         _g(a["median_s"] / b["median_s"], 3), _g(a["compile_s"], 3),
                         _g(b["compile_s"], 3)])
    head = ["case", "run [ms]", "fused loops [ms]", "speed-up", "compile [s]",
            "fused loops, compile [s]"]
    m = default["machine"]
    return "\n".join([_table(head, rows), "",
                      f"*{m['processor']}, {m['cpu_count']} cores, {m['dtype']}; medians; "
                      f"the compile column is the first call.*",
                      *_run_sources(SUITE_FUSED)])


def learn_apg() -> str:
    """The policy learned by gradient, evaluated before, during and after training."""
    d = _load(LEARN_APG)
    c = d["curve"]
    rows = [[_g(c["env_steps"][i], 3), _g(c["wall_s"][i], 3), _g(c["return"][i], 3),
             _g(100 * c["completed"][i], 3), _g(100 * c["lane_exceeded"][i], 3),
             _g(100 * c["ltr_exceeded"][i], 3), _g(100 * c["roll_exceeded"][i], 3)]
            for i in range(len(c["env_steps"]))]
    head = ["env steps", "wall [s]", "return", "completed [%]", "lane exceeded [%]",
            "LTR exceeded [%]", "roll exceeded [%]"]
    s = d["sizes"]
    text = (f"{d['scenario']}, {', '.join(d['randomise'])} drawn per episode within "
            f"{100 * d['eps']:g} %; {s['trucks']} trucks x {s['horizon']} steps a window, "
            f"{s['iterations']} iterations, evaluated on {s['eval_trucks']} trucks of a fixed "
            f"draw; {_g(d['timings_s']['training'], 3)} s in all (compilation included).")
    return "\n".join([text, "", _table(head, rows), "",
                      _source(LEARN_APG, _without_paths(d["machine"]["command"]),
                              d["machine"]["date"])])


def learn_compare() -> str:
    """APG against PPO on the same budget: the first and the last evaluation, wall time."""
    d = _load(LEARN_COMPARE)
    rows = []
    for m, name in (("apg", "APG (jaxtruck.env.train_apg)"), ("ppo", "PPO (rejax)")):
        c = d[m]["curve"]
        for i, when in ((0, "start"), (int(max(range(len(c["return"])),
                                             key=lambda k: c["return"][k])), "best"),
                        (len(c["return"]) - 1, "end")):
            rows.append([name, when, _g(c["env_steps"][i], 3), _g(c["return"][i], 3),
                         _g(100 * c["completed"][i], 3), _g(100 * c["lane_exceeded"][i], 3),
                         _g(100 * c["ltr_exceeded"][i], 3), _g(100 * c["roll_exceeded"][i], 3)])
        rows.append([name, "wall time", "", f"{_g(d[m]['wall_s'], 3)} s", "", "", "", ""])
    head = ["method", "", "env steps", "return", "completed [%]", "lane exceeded [%]",
            "LTR exceeded [%]", "roll exceeded [%]"]
    m = d["machine"]
    ev = d.get("evaluation", {})
    same = (f"; both evaluated on the same {ev['trucks']} trucks (one fixed draw)"
            if ev.get("same_for_both") else "")
    return "\n".join([f"A budget of {_g(d['budget'], 3)} environment steps each, "
                      f"{d['trucks']} trucks at a time{same}.", "", _table(head, rows), "",
                      _source(LEARN_COMPARE, _without_paths(m["command"]), m["date"])])


# ------------------------------------------------------------------ the benchmark suite
def _bench() -> dict:
    return _load(BENCH)


def _bench_source() -> str:
    m = _bench()["machine"]
    return _source(BENCH, m.get("command", "python benchmarks/run.py"), m.get("date"))


def bench_machine() -> str:
    m = _bench()["machine"]
    return "\n".join([
        f"- command: `{m.get('command', 'python benchmarks/run.py')}`",
        f"- machine: {m['processor']}, {m['cpu_count']} cores, {m['platform']}; "
        f"{m['devices']} host device(s) of kind {m['device_kind']}, {m['dtype']}",
        f"- versions: jaxtruck {m['jaxtruck']}, JAX {m['jax']}, Diffrax {m['diffrax']}, "
        f"Equinox {m['equinox']}, Python {m['python']}",
        f"- XLA_FLAGS: `{m['xla_flags']}`" if m.get("xla_flags") else "- XLA_FLAGS: none",
        "",
        _bench_source(),
    ])


def _t(row: dict) -> str:
    """Median (minimum) in ms of a timed row."""
    if "median_s" not in row:
        return "-"
    mn = f" ({_ms(row['min_s'])})" if "min_s" in row else ""
    return _ms(row["median_s"]) + mn


def _skipped(rows: dict) -> list[str]:
    return [f"{k}: {v}" for k, v in rows.items() if isinstance(v, str)]


def _with_source(text: str, rows: dict | None = None) -> str:
    notes = _skipped(rows or {})
    extra = ["", "Skipped: " + "; ".join(notes) + "."] if notes else []
    return "\n".join([text, *extra, "", _bench_source()])


def bench_single_ladder() -> str:
    rows = _bench()["single"]["ladder"]
    out = []
    for name, r in rows.items():
        if isinstance(r, str):
            continue
        work = (f"{r['steps']} steps" if "steps" in r else
                f"{r['rhs_calls']} rhs calls" if "rhs_calls" in r else "")
        comp = r.get("compile_s", r.get("build_and_compile_s"))
        out.append([name, _g(r["error"]), _t(r), work, _g(comp)])
    return _with_source(_table(["tool and setting", "error", "time [ms], median (min)",
                                "work", "compile or build [s]"], out), rows)


def bench_single_matched() -> str:
    out = []
    for budget, table in _bench()["single"]["matched"].items():
        for tool, r in sorted(table.items(), key=lambda kv: kv[1]["median_s"]):
            out.append([budget, tool, f"`{r['setting']}`", _ms(r["median_s"]), _g(r["error"]),
                        _g(r.get("ratio_to_cvodes")) + ("x" if "ratio_to_cvodes" in r else "")])
    return _with_source(_table(["error budget", "tool", "fastest setting within it",
                                "time [ms]", "error", "time / CVODES"], out))


def bench_window() -> str:
    rows = _bench()["window"]
    ndev = _bench()["machine"]["devices"]
    out = []
    for name, r in rows.items():
        if isinstance(r, str) or not name.startswith("jaxtruck") or not name.endswith(
                ", 1 device(s)"):
            continue
        base = name.removesuffix(", 1 device(s)")
        many = rows.get(f"{base}, {ndev} device(s)", {})
        speedup = (f"{r['median_s'] / many['median_s']:.2f}x" if "median_s" in many
                   and "median_s" in r else "-")
        out.append([base, _t(r), _t(many), speedup, _g(r["error"]),
                    f"{r['steps_max']} / {r['steps_mean']:.1f}",
                    str(max(r.get("compiles_next_window", 0),
                            many.get("compiles_next_window", 0)))])
    for name, r in rows.items():
        if isinstance(r, str) or name.startswith("jaxtruck"):
            continue
        out.append([name, "-" if "casadi" in name else _t(r),
                    _t(r) if "casadi" in name else "-", "-", _g(r.get("error")), "-", "-"])
    return _with_source(_table(
        ["case", "1 device [ms]", f"{ndev} devices [ms]", "speed-up", "error",
         "steps max / mean", "compiles on a new window"], out), rows)


def bench_throughput() -> str:
    rows = _bench()["throughput"]
    out = [[n, _g(r["jaxtruck_per_s"], 3), _g(r["jaxtruck_diffrax_loop_per_s"], 3),
            _g(r.get("casadi_per_s"), 3),
            _g(r.get("ratio_jaxtruck_over_casadi")) + ("x" if "casadi_per_s" in r else ""),
            _g(r["jaxtruck_first_s"])] for n, r in rows.items()]
    return _with_source(_table(
        ["N", "jaxtruck RK4 scan [rollouts/s]", "jaxtruck RK4, Diffrax loop [/s]",
         "CasADi C RK4 map [/s]", "scan / CasADi", "first call, compile included [s]"], out))


def bench_sensitivities() -> str:
    rows = _bench()["sensitivities"]
    out = [[name, _t(r), _g(r.get("ratio_to_rollout")) + "x", _g(r.get("error")),
            _g(r.get("compile_s"))] for name, r in rows.items()
           if "ratio_to_rollout" in r]
    return _with_source(_table(["case", "time [ms], median (min)", "time / own rollout",
                                "error", "compile [s]"], out), rows)


def bench_pem() -> str:
    rows = _bench()["pem"]
    out = [[name, _t(r), _g(r.get("ratio_to_loss")) + "x", _g(r.get("compile_s"))]
           for name, r in rows.items() if not isinstance(r, str)]
    return _with_source(_table(["case", "time [ms], median (min)", "time / loss",
                                "compile [s]"], out), rows)


def bench_flops() -> str:
    f = _bench()["flops"]
    out = [[name, f"{r['rhs_evaluations']:,}".replace(",", " "),
            _g(r["flops_per_s"] / 1e9, 3), f"{100 * r['fraction_of_peak']:.1f} %"]
           for name, r in f["cases"].items()]
    head = (f"XLA counts {_g(f['rhs_flops'], 4)} flops and {_g(f['rhs_transcendentals'], 3)} "
            f"transcendentals per `rhs` call; the measured DGEMM peak is "
            f"{_g(f['dgemm_peak_flops_per_s'] / 1e9, 3)} GFLOP/s, whose bound on the RK4 window "
            f"would be {_g(f['ideal_rollouts_per_s'], 3)} rollouts/s.")
    return _with_source(head + "\n\n" + _table(
        ["window case", "rhs evaluations", "GFLOP/s", "of the peak"], out))


def bench_float32() -> str:
    rows = _bench()["float32"]
    if "failed" in rows:
        return _with_source(f"The float32 run failed: {rows['failed']}")
    f64 = _bench()["window"]
    out = []
    for name, r in rows.items():
        twin = f64.get(name.removesuffix(", float32"), {})
        ratio = (f"{twin['median_s'] / r['median_s']:.2f}x" if "median_s" in twin else "-")
        out.append([name, _t(r), ratio, _g(r.get("error_vs_float64_reference")),
                    _g(r.get("compile_s"))])
    return _with_source(_table(["case", "time [ms], median (min)", "speed-up over float64",
                                "error against the float64 reference", "compile [s]"], out))


def bench_compile() -> str:
    b = _bench()
    out = []
    for case in ("single", "window", "sensitivities", "pem"):
        rows = b[case]["ladder"] if case == "single" else b[case]
        cs = [r["compile_s"] for n, r in rows.items()
              if isinstance(r, dict) and "compile_s" in r and n.startswith("jaxtruck")]
        if cs:
            out.append([case, f"{_g(min(cs))}-{_g(max(cs))}", str(len(cs))])
    text = _table(["cases", "compile [s], fastest-slowest", "entry points"], out)
    cache = b.get("compile_cache")
    if cache:
        text += "\n\n" + _table(
            ["persistent compilation cache (a fresh process)", "first call [s]"],
            [[k, _g(v, 3)] for k, v in cache.items() if k != "cache_files"])
    return _with_source(text)


TABLES: dict[str, Callable[[], str]] = {
    "paper-run": paper_run,
    "paper-claims": paper_claims,
    "paper-claims-by-tyre": paper_claims_by_tyre,
    "plan-comparison": plan_comparison,
    "plan-comparison-ot": lambda: plan_comparison(PLAN_OT),
    "plan-by-eps": plan_by_eps,
    "plan-realtime": plan_realtime,
    "env-throughput": env_throughput,
    "learn-apg": learn_apg,
    "learn-compare": learn_compare,
    "rk4-stages": bench_stages,
    "rk4-unroll": rk4_unroll,
    "vector-field-forms": vector_field_forms,
    "batch-layout": batch_layout,
    "forward-setting": forward_setting,
    "fused-loops": fused_loops,
    "bench-machine": bench_machine,
    "bench-single-ladder": bench_single_ladder,
    "bench-single-matched": bench_single_matched,
    "bench-window": bench_window,
    "bench-throughput": bench_throughput,
    "bench-sensitivities": bench_sensitivities,
    "bench-pem": bench_pem,
    "bench-flops": bench_flops,
    "bench-float32": bench_float32,
    "bench-compile": bench_compile,
}
NAMES = tuple(TABLES)


def make(name: str) -> str:
    """The table `name` as Markdown (`KeyError` for an unknown name)."""
    return TABLES[name]()


if __name__ == "__main__":
    for name in sys.argv[1:] or NAMES:
        print(f"<!-- {name} -->\n{make(name)}\n")
