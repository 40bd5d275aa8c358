"""The verdicts of the paper's claims on a run, and the report of `jaxtruck paper`
(`report.md`, `report.json`): the claims beside jaxtruck's numbers, what jaxtruck adds, the
figures and the timings."""

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import InputError
from ._claims import CLAIMS, _g


REPRODUCED = "reproduced"
"""Verdict of a claim whose measured number meets its threshold."""
DIFFERS = "differs"
"""Verdict of a claim measured and outside its threshold."""
NOT_RUN = "not run"
"""Verdict of a claim whose study was not part of the run (a stage or size left out)."""


def verdicts(measured: dict) -> list[dict]:
    """Every claim judged on `measured` ({study name: Study.measured}); the claim `ot-spread`
    reads both prediction studies. NaN reads as missing (as in report.json, strict JSON), so
    the verdicts of a run and of its report.json are the same."""
    measured = _finite(measured)
    out = []
    for c in CLAIMS:
        if c.study == "predictions":
            need = ("prediction_increasing-curve", "prediction_overtake")
            m = {k: measured[k] for k in need} if all(k in measured for k in need) else None
        else:
            m = measured.get(c.study)
        if m is None:
            ok, ours = None, "its study was not part of this run"
        else:
            ok, ours = c.judge(m)
        verdict = NOT_RUN if ok is None else (REPRODUCED if ok else DIFFERS)
        out.append({"id": c.id, "where": c.where, "paper": c.text, "how": c.how,
                    "jaxtruck": ours, "verdict": verdict})
    return out


def _beyond_lines(measured: dict) -> list[str]:
    lines = []
    sens = measured.get("sensitivity", {})
    if "closed_loop" in sens:
        cl = sens["closed_loop"]
        lines.append("- **Closed-loop sensitivities** (IC, pure pursuit and PI reacting, "
                     "against the inputs replayed): peak |p d lateral_s/dp| "
                     + ", ".join(f"{p.split('.')[-1]} {v['open']:.3g} -> {v['closed']:.3g} m"
                                 for p, v in cl["lateral_s"].items()) + ".")
    ic = measured.get("prediction_increasing-curve", {})
    if "beyond" in ic:
        b = ic["beyond"]
        mc, lin, ut = b["monte_carlo"], b["linearised"], b["unscented"]
        s = b["seconds"]
        lines.append(
            f"- **Cheap propagation and worst case** (IC, window at {b['window_t0_s']:g} s, eps "
            f"{100 * b['eps']:g} %, {b['risk']}): Monte Carlo ({b['mc_samples']} samples, "
            f"{s['monte_carlo']:.1f} s) {mc['mean']:.3f} +- {mc['std']:.3f}; linearised "
            f"({s['linearised']:.1f} s) {lin['mean']:.3f} +- {lin['std']:.3f}; sigma points "
            f"({s['unscented']:.1f} s) {ut['mean']:.3f} +- {ut['std']:.3f}; "
            + (f"worst case found by gradient ascent over the box {b['worst_case']:.3f} "
               f"({s['worst_case']:.1f} s) against {b['worst_of_100_samples']:.3f} for the "
               f"worst of the first 100 samples and {mc['max']:.3f} for the worst of all."
               if b.get("worst_case") is not None else
               f"the worst sample {mc['max']:.3f} (the gradient worst-case search runs at the "
               f"full size)."))
    ad = measured.get("adaptation")
    if ad:
        t = ad["table"]
        row = "plants exceeding the roll limit [%]"
        lost = t.get("time lost, mean [%]", {}).get("with")
        lines.append(
            f"- **Speed adaptation on unknown plants** ({ad['plants']} true plants, "
            f"{ad['samples']} models, eps {100 * ad['eps']:g} %): plants exceeding 4 deg "
            f"{t[row]['without']:.0f} % -> {t[row]['with']:.0f} %, time lost "
            f"{_g(lost)} % on average; checks: "
            + ", ".join(f"{k} {'pass' if v else 'FAIL'}" for k, v in ad["checks"].items())
            + ".")
    est = measured.get("estimation")
    if est:
        z = est["z"]
        lines.append(
            "- **PEM covariance**: every estimate with a Gauss-Newton standard error; "
            f"|estimate - truth| / standard error at most "
            f"{max((abs(v) for v in z if v == v), default=float('nan')):.2f} over "
            f"the {len(z)} parameters; largest correlation {est['correlation_max']:.2f}; "
            "flagged unidentifiable: "
            + (", ".join(n for n, f in zip(est["free"], est["unidentifiable"]) if f) or "none")
            + ".")
    return lines


def read_baseline(path: str | os.PathLike) -> dict:
    """The claims of an earlier run's report.json (`{"path", "tyres", "claims": {id:
    {"verdict", "jaxtruck"}}}`), to compare a run with; a one-line `InputError` when it is
    no such report."""
    try:
        doc = json.loads(Path(path).read_text())
        claims = {c["id"]: {"verdict": c["verdict"], "jaxtruck": c["jaxtruck"]}
                  for c in doc["claims"]}
        tyres = doc.get("meta", {}).get("tyres", "linear")
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise InputError(f"paper: --baseline {path}: not a report.json of jaxtruck paper "
                         f"({type(e).__name__}: {e})") from None
    return {"path": os.path.basename(path), "tyres": os.path.basename(tyres), "claims": claims}


def _baseline_lines(rows: list[dict], base: dict) -> list[str]:
    both = [r for r in rows if r["verdict"] != NOT_RUN
            and base["claims"].get(r["id"], {}).get("verdict", NOT_RUN) != NOT_RUN]
    changed = [r for r in both if base["claims"][r["id"]]["verdict"] != r["verdict"]]
    out = ["", f"## Against {base['path']} ({base['tyres']} tyres)", "",
           f"{len(changed)} of the {len(both)} claims judged in both runs change their verdict"
           + (":" if changed else "."), ""]
    for r in changed:
        b = base["claims"][r["id"]]
        out.append(f"- `{r['id']}`: {b['verdict']} ({b['jaxtruck']}) -> **{r['verdict']}** "
                   f"({r['jaxtruck']})")
    return out


def _limits_lines(measured: dict) -> list[str]:
    lim = measured.get("limits")
    if not lim:
        return []
    kmh = lambda v: "none in the grid" if v is None else f"{v:g} km/h"  # noqa: E731
    out = ["", "## Limits of the increasing curve", "",
           f"The lowest speed of a grid from {lim['speeds_kmh'][0]:g} to "
           f"{lim['speeds_kmh'][1]:g} km/h at which the trailer lifts a wheel, and at which the "
           f"tractor's outline leaves its lane, before the end of the route; the Magic Formula "
           f"tyre is {lim['magic_formula_tyre']}. The linear tyre does not see the road "
           f"friction.", "", "| mu | lift-off, linear | lift-off, Magic Formula | lane, linear "
           "| lane, Magic Formula |", "|---|---|---|---|---|"]
    lin = lim["linear_all"]
    for mu in lim["mu"]:
        mf = lim[f"magic_formula_{mu:g}"]
        out.append(f"| {mu:g} | {kmh(lin['lift_off_kmh'])} | {kmh(mf['lift_off_kmh'])} | "
                   f"{kmh(lin['lane_departure_kmh'])} | {kmh(mf['lane_departure_kmh'])} |")
    return out


_METHOD_WORDS = {"none": "no adaptation", "rule": "the paper's rule",
                 "plan-speed": "the robust planner on speed only",
                 "plan-speed-offset": "the robust planner on speed and lane offset"}


def _planning_lines(measured: dict) -> list[str]:
    pl = measured.get("planning")
    if not pl:
        return []
    methods = pl["methods"]
    out = ["", "## Robust planning against the rule", "",
           f"The increasing curve with {pl['plants']} true plants that no method knows and "
           f"{pl['samples']} models (other draws of the same distribution, eps "
           f"{100 * pl['eps']:g} %; roll limit 4 deg, LTR 0.8). Methods: "
           + "; ".join(f"`{m}` {_METHOD_WORDS.get(m, '')}" for m in methods)
           + f" ({pl['iterations']} Adam steps a decision). Rows over the plants whose runs "
           f"all solved.", "", "| | " + " | ".join(methods) + " |",
           "|---|" + "---|" * len(methods)]
    for name, row in pl["table"].items():
        out.append(f"| {name.replace('|', chr(92) + '|')} | "
                   + " | ".join(_g(row[m]) for m in methods) + " |")
    if pl["checks"]:
        out += ["", "Targets of the planner with offset: " + "; ".join(
            f"{k}: {'met' if v else 'not met'}" for k, v in pl["checks"].items()) + "."]
    return out


def render_markdown(measured: dict, meta: dict) -> str:
    """`report.md`: the run's settings, the claims table, what jaxtruck adds, timings."""
    rows = verdicts(measured)
    count = {v: sum(r["verdict"] == v for r in rows) for v in (REPRODUCED, DIFFERS, NOT_RUN)}
    out = [f"# jaxtruck paper: {meta.get('size', '')} run", "",
           f"Westny, Olofsson & Frisk, *Uncertainties in Robust Planning and Control of "
           f"Autonomous Tractor-Trailer Vehicles*, reproduced by jaxtruck "
           f"{meta.get('versions', {}).get('jaxtruck', '')}. Verdicts are computed from this "
           f"run; the paper's figures are not available, so its text is compared. Tyres: "
           f"{os.path.basename(str(meta.get('tyres', 'linear')))}.", "",
           f"**{count[REPRODUCED]} reproduced, {count[DIFFERS]} differ, {count[NOT_RUN]} not "
           f"run** of {len(rows)} claims.", "", "## Sizes", ""]
    for k, v in meta.get("sizes", {}).items():
        out.append(f"- `{k}`: {v}")
    out += ["", "## The paper's claims", "",
            "| claim | where | the paper | how jaxtruck measures it | jaxtruck | verdict |",
            "|---|---|---|---|---|---|"]
    for r in rows:
        cells = [r["id"], r["where"], r["paper"], r["how"], r["jaxtruck"], f"**{r['verdict']}**"]
        out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    if meta.get("baseline"):
        out += _baseline_lines(rows, meta["baseline"])
    beyond = _beyond_lines(measured)
    if beyond:
        out += ["", "## What jaxtruck adds", "", *beyond]
    out += _limits_lines(measured)
    out += _planning_lines(measured)
    out += ["", "## Figures", ""]
    for name in meta.get("figures", []):
        out.append(f"- `{name}.png` / `{name}.pdf`")
    out += ["", "## Timings", "", "Wall time of each stage, compilation included; the stages run "
            "side by side in worker processes, so their times overlap and `total` is the run's.",
            "", "| stage | wall time [s] |", "|---|---|"]
    for k, v in meta.get("timings_s", {}).items():
        out.append(f"| {k} | {v:.1f} |")
    out += ["", f"Machine: {meta.get('machine', '')}; devices: {meta.get('devices', '')}; "
            f"versions: {meta.get('versions', '')}.", ""]
    return "\n".join(out)


def render_json(measured: dict, meta: dict) -> str:
    """`report.json`: the same as `report.md` as data (claims with verdicts, measured, meta)."""
    doc = {"meta": meta, "claims": verdicts(measured), "measured": measured}
    return json.dumps(_finite(doc), indent=2, default=_jsonable, allow_nan=False)


def _finite(v: Any) -> Any:
    """NaN and infinities as null (strict JSON), through dicts, lists and tuples."""
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)
