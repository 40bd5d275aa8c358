"""The benchmark suite: jaxtruck against baselines of the same equations.

    python benchmarks/run.py [--cases single,window,throughput,sensitivities,pem,flops,
                              float32,compile_cache] [--repeats 7] [--devices 2]
                             [--sizes 1e2,1e3,1e4] [--chunk-size 512] [--float32]
                             [--form arrays|scalar] [--scan-stages] [--out results.json]

One harness (`_harness.py`): compile time apart from run time, a warm-up, medians and minima of
repeats, every compared case of a table interleaved round-robin in one process; one JSON object
out (machine, device kind, JAX/Diffrax versions, dtype). Baselines (`benchmarks/baselines/`):
the model written once as scalar arithmetic, run by SciPy `solve_ivp` in a Python loop, by
CasADi CVODES, and by a CasADi fixed-step RK4 generated as C, compiled and mapped over threads.
A baseline whose tool is missing (CasADi, a C compiler) is reported as skipped, not failed.

The workload: the paper's ramp steer, open loop so that every tool integrates the same ODE
(steering 0 -> 8 deg over 5 s at 50 km/h, both drive slips held at the value that balances the
resistances at t = 0), 5 s, states on a 0.05 s grid (101 points); the ensembles vary the
paper's six trailer parameters uniformly by +-15 %. Errors are the largest over saved points and
states of |x - x_ref| / (range of that state in x_ref), against a Dopri8 solve at rtol = atol =
1e-12 (checked against CVODES at 1e-12: `reference_agreement`).

XLA_FLAGS are set here before JAX starts, as `jaxtruck.configure_host` sets them (what XLA_FLAGS
already sets wins): <devices> host devices (the 1-device cases use the first of them), XLA's
YNNPACK fusions for dots off unless --ynn-dots, XLA's earlier fusion emitters unless
--fusion-emitters, and with --fused-loops each small while loop compiled into one kernel.
"""

import argparse
import functools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("--cases", default="single,window,throughput,sensitivities,pem,flops,float32,"
                "compile_cache")
ap.add_argument("--repeats", type=int, default=7)
ap.add_argument("--devices", type=int, default=2)
ap.add_argument("--sizes", default="1e2,1e3,1e4")
ap.add_argument("--chunk-size", type=int, default=512,
                help="samples per compiled batch of jaxtruck's rollout (default 512)")
ap.add_argument("--scipy-samples", type=int, default=10,
                help="rollouts of the SciPy loop timed for the ensemble rows (it is linear)")
ap.add_argument("--out", help="also write the JSON here (atomically)")
ap.add_argument("--form", default="arrays", choices=("arrays", "scalar"),
                help="jaxtruck's vector field form (TractorSemitrailer(form=...); default arrays)")
ap.add_argument("--scan-stages", action="store_true",
                help="the RK4 scan's four stages as a loop (SolveConfig(scan_stages=True); "
                     "default written out)")
ap.add_argument("--float32", action="store_true",
                help="run in float32 (default float64; the float32 case then is skipped)")
ap.add_argument("--save", help=argparse.SUPPRESS)  # child: write its window states here
sys.path.insert(0, str(Path(__file__).parent))
import _harness  # noqa: E402 (before JAX starts: importing jax does not start it)


_harness.add_host_arguments(ap)
args = ap.parse_args()
_harness.set_host_flags(args, args.devices)
CASES = set(args.cases.split(","))
if args.float32 and not CASES <= {"window", "throughput", "flops", "window_child"}:
    ap.error("--float32 runs the window, throughput and flops cases only (the others measure "
             "errors against a float64 reference: the float32 case of a float64 run does that)")

import jax  # noqa: E402


jax.config.update("jax_enable_x64", not args.float32)
import diffrax as dfx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _harness import compile_and_first, emit, interleaved, machine  # noqa: E402
from baselines import scipy_baseline as sb  # noqa: E402
from baselines.equations import jaxtruck_parameters  # noqa: E402

import jaxtruck as jt  # noqa: E402
from jaxtruck.model import PAPER_PARAMETERS as FREE  # noqa: E402
from jaxtruck.sim import RK4  # noqa: E402
from jaxtruck.uncertainty import parameter_sets, rollout  # noqa: E402


try:
    from baselines import casadi_baseline as cb
    CASADI = None
except ImportError as e:  # the benchmark extra is not installed
    cb, CASADI = None, f"skipped: {e}"

DTYPE = jnp.float32 if args.float32 else jnp.float64
P = jt.TruckParams.nominal()
V = 50 / 3.6
DELTA, T_RAMP, T_END, DT_SAVE = np.radians(8.0), 5.0, 5.0, 0.05
TS = np.linspace(0.0, T_END, int(round(T_END / DT_SAVE)) + 1)
X0 = np.asarray(jt.straight_running(P, V))
MODEL = jt.TractorSemitrailer(form=args.form)


def balancing_slip() -> float:
    """The drive slip with v_x' = 0 in straight running (v_x' is affine in the slip)."""
    f = lambda k: jt.rhs(jnp.asarray(X0), jnp.array([0.0, k, k]), P)[0]  # noqa: E731
    a0, a1 = float(f(0.0)), float(f(1e-3))
    return -a0 * 1e-3 / (a1 - a0)


KAPPA = balancing_slip()
INPUTS = dict(delta_final=float(DELTA), ramp_time=T_RAMP, kappa=KAPPA)
CTRL = jt.OpenLoop(steer=jt.Ramp(DELTA, T_RAMP), kappa_left=jt.Constant(KAPPA),
                   kappa_right=jt.Constant(KAPPA))
SCEN = jt.Scenario(name="ramp-steer-open-loop", duration=T_END, speed=V, controller=CTRL)
P_DICT = jaxtruck_parameters(P)
THETA0 = np.array([P_DICT[n] for n in FREE])


def samples(n: int, seed: int = 0) -> np.ndarray:
    """`(n, 6)` the paper's six, uniform within +-15 % of nominal."""
    u = np.random.default_rng(seed).uniform(-1.0, 1.0, (n, len(FREE)))
    return THETA0 * (1.0 + 0.15 * u)


def jt_solve(kind: str, tol_or_dt: float) -> jt.SolveConfig:
    """("tsit5", rtol) adaptive with atol = rtol / 100, ("rk4", dt) in Diffrax's loop,
    ("rk4-scan", dt) the same steps in a lax.scan, ("dopri8", tol)."""
    if kind == "tsit5":
        return jt.SolveConfig(rtol=tol_or_dt, atol=tol_or_dt / 100)
    if kind == "dopri8":
        return jt.SolveConfig(solver=dfx.Dopri8(), rtol=tol_or_dt, atol=tol_or_dt)
    if kind == "rk4-scan":  # the same RK4 steps in a lax.scan (simulate's fixed_steps)
        return jt.SolveConfig(solver=RK4(), dt0=tol_or_dt, scan_stages=args.scan_stages,
                              fixed_steps=int(round(T_END / tol_or_dt)))
    return jt.SolveConfig(solver=RK4(), stepsize_controller=dfx.ConstantStepSize(),
                          dt0=tol_or_dt)


def jt_single(kind, tol_or_dt):
    solve = jt_solve(kind, tol_or_dt)
    ts = jnp.asarray(TS, DTYPE)

    @jax.jit
    def run(p):
        tr = jt.simulate(MODEL, SCEN, p, ts=ts, outputs=False, validate=False, solve=solve)
        return tr.x, tr.num_steps
    return run


def error(x, ref) -> float:
    """max |x - ref| / range(ref) over saved points and states (`(T, n)` arrays); None without
    a reference (float32 runs: their errors come from the float32 case of a float64 run);
    "diverged" where the solution is not finite (RK4 beyond its stability limit)."""
    if ref is None:
        return None
    x, ref = np.asarray(x, float), np.asarray(ref, float)
    rng = np.maximum(np.abs(ref).max(0), 1e-9)
    e = float(np.max(np.abs(x - ref) / rng))
    return e if np.isfinite(e) else "diverged"


RESULT = {"machine": machine(), "workload": {
    "scenario": "open-loop ramp steer 0 -> 8 deg over 5 s, 50 km/h", "kappa": KAPPA,
    "saved_points": len(TS), "parameters": list(FREE), "spread": "+-15 % uniform",
    "form": args.form, "scan_stages": args.scan_stages}}
ref_fn = jt_single("dopri8", 1e-12)
REF = None if args.float32 else np.asarray(ref_fn(P)[0])  # (a float32 run has no reference)
if cb is not None and REF is not None:
    try:
        ref_cv = np.asarray(cb.cvodes(P_DICT, FREE, TS, rtol=1e-12, atol=1e-12, **INPUTS)(
            X0, THETA0)).T
        RESULT["reference_agreement"] = error(ref_cv, REF[1:])
    except Exception as e:  # noqa: BLE001 (reported, not fatal)
        RESULT["reference_agreement"] = f"failed: {e}"


def window_error(xs, refs):
    """The largest `error` over the samples of a batch `(N, T, n)`."""
    if refs is None:
        return None
    errs = [error(a, b) for a, b in zip(xs, refs)]
    return "diverged" if "diverged" in errs else max(errs)


@functools.lru_cache
def window_reference() -> np.ndarray:
    """`(100, T, n)` the reference states of the window's samples (`samples(100)`)."""
    return np.asarray(jax.vmap(ref_fn)(params_batch(samples(100)))[0])


def params_batch(values):
    return parameter_sets(P, FREE, jnp.asarray(values, DTYPE))


def jt_ensemble(kind, tol_or_dt, devices):
    """`rollout` over a batch (the public path: chunking, validity masks, sharding)."""
    solve = jt_solve(kind, tol_or_dt)

    def run(ps):
        return rollout(MODEL, SCEN, ps, ts=TS, devices=devices, chunk_size=args.chunk_size,
                       solve=solve)
    return run


@functools.lru_cache
def casadi_rk4(dt):
    """The compiled C RK4 rollout of step dt (built once per step; the sample count is the
    `map`'s) and its build + compile seconds."""
    build = tempfile.mkdtemp(prefix="jaxtruck-casadi-")
    t0 = time.perf_counter()
    f = cb.rk4_c(P_DICT, FREE, dt, int(round(T_END / dt)), build, **INPUTS)
    return f, time.perf_counter() - t0


# ------------------------------------------------------------------ cases
BUDGETS = (1e-3, 1e-5)  # error budgets of the matched-accuracy table


def case_single():
    """One rollout: a work-precision ladder of every tool (error against time), and from it the
    fastest setting of each tool within each error budget (matched accuracy)."""
    rows, cases, family = {}, {}, {}
    ladder = [("tsit5", v) for v in (1e-4, 1e-6, 1e-8, 1e-10)] + [
        ("rk4", v) for v in (0.1, 0.05, 0.025, 0.01)] + [
        ("rk4-scan", v) for v in (0.05, 0.025, 0.01)]
    for kind, v in ladder:
        fn = jt_single(kind, v)
        c, (x, steps) = compile_and_first(fn, P)
        name = f"jaxtruck {kind} {v:g}"
        rows[name] = {"compile_s": c, "error": error(x, REF), "steps": int(steps)}
        cases[name], family[name] = (fn, (P,)), f"jaxtruck {kind}"
    for method, tols in (("RK45", (1e-4, 1e-6, 1e-8)), ("DOP853", (1e-6, 1e-9))):
        for rtol in tols:
            name = f"scipy {method} rtol {rtol:g}"
            x, nfev = sb.rollout(P_DICT, X0, sb.ramp_inputs(**INPUTS), TS, rtol=rtol,
                                 atol=rtol / 100, method=method)
            rows[name] = {"error": error(x, REF), "rhs_calls": int(nfev)}
            cases[name] = (lambda m=method, r=rtol: sb.rollout(
                P_DICT, X0, sb.ramp_inputs(**INPUTS), TS, rtol=r, atol=r / 100, method=m), ())
            family[name] = f"scipy {method}"
    if cb is not None:
        for rtol in (1e-4, 1e-6, 1e-8, 1e-10):
            F = cb.cvodes(P_DICT, FREE, TS, rtol=rtol, atol=rtol / 100, **INPUTS)
            name = f"casadi cvodes rtol {rtol:g}"
            rows[name] = {"error": error(np.asarray(F(X0, THETA0)).T, REF[1:])}
            cases[name], family[name] = (lambda F=F: F(X0, THETA0), ()), "casadi cvodes"
        try:
            for dt in (0.05, 0.025, 0.01):
                f, build = casadi_rk4(dt)
                x = np.asarray(f(X0, THETA0)).T
                every = int(round(DT_SAVE / dt))
                name = f"casadi rk4-c dt {dt:g}"
                rows[name] = {"build_and_compile_s": build,
                              "error": error(x[every - 1::every], REF[1:])}
                cases[name], family[name] = (lambda f=f: f(X0, THETA0), ()), "casadi rk4-c"
        except RuntimeError as e:
            rows["casadi rk4-c"] = f"skipped: {e}"
    else:
        rows["casadi"] = CASADI
    for name, t in interleaved(cases, repeats=args.repeats).items():
        rows[name].update(t)
    matched = {}
    for budget in BUDGETS:
        best = {}
        for name, fam in family.items():
            r = rows[name]
            if r["error"] != "diverged" and r["error"] <= budget and (fam not in best or
                                         r["median_s"] < rows[best[fam]]["median_s"]):
                best[fam] = name
        table = {fam: {"setting": name, "median_s": rows[name]["median_s"],
                       "error": rows[name]["error"]} for fam, name in best.items()}
        if "casadi cvodes" in table:
            for fam in table:
                table[fam]["ratio_to_cvodes"] = (table[fam]["median_s"]
                                                 / table["casadi cvodes"]["median_s"])
        matched[f"error <= {budget:g}"] = table
    return {"ladder": rows, "matched": matched}


def case_window():
    """The paper's window: 100 samples x 5 s; jaxtruck on 1 and on every device, against the
    CasADi C-RK4 `map` on 2 threads (same method and step) and the SciPy loop."""
    vals = samples(100)
    ps = params_batch(vals)
    ref = None if args.float32 else window_reference()
    rows, cases = {}, {}
    devs = jax.devices()
    for kind, v in (("tsit5", 1e-6), ("tsit5", 1e-4), ("rk4", 0.05), ("rk4-scan", 0.05)):
        for nd in sorted({1, len(devs)}):
            fn = jt_ensemble(kind, v, devs[:nd])
            c, out = compile_and_first(fn, ps)
            name = f"jaxtruck {kind} {v:g}, {nd} device(s)"
            steps = np.asarray(out.trajectory.num_steps)
            # under vmap an adaptive batch steps in lockstep until its slowest sample is done
            rows[name] = {"compile_s": c, "error": window_error(out.trajectory.x, ref),
                          "steps_max": int(steps.max()), "steps_mean": float(steps.mean())}
            cases[name] = (fn, (ps,))
    if cb is not None:
        try:
            f, build = casadi_rk4(0.05)
            m = cb.mapped(f, 100, 2)
            X0s, TH = np.tile(X0[:, None], (1, 100)), vals.T
            x = np.asarray(m(X0s, TH)).reshape(24, 100, -1)
            rows["casadi rk4-c dt 0.05, map 2 threads"] = {
                "build_and_compile_s": build,
                "error": None if ref is None else window_error(
                    np.moveaxis(x, 0, -1), ref[:, 1:])}
            cases["casadi rk4-c dt 0.05, map 2 threads"] = (lambda: m(X0s, TH), ())
        except RuntimeError as e:
            rows["casadi rk4-c"] = f"skipped: {e}"
    times = interleaved(cases, repeats=args.repeats)
    for name, t in times.items():
        rows[name].update(t)
    # another window (new samples, same shapes) must not compile again
    ps2 = params_batch(samples(100, seed=7))
    for name, (fn, _) in cases.items():
        if name.startswith("jaxtruck"):
            c0 = _harness._COMPILES[0]
            jax.block_until_ready(fn(ps2).trajectory.x)
            rows[name]["compiles_next_window"] = _harness._COMPILES[0] - c0
    k = args.scipy_samples
    t0 = time.perf_counter()
    sb.ensemble(P_DICT, FREE, vals[:k], X0, sb.ramp_inputs(**INPUTS), TS, rtol=1e-6, atol=1e-8)
    per = (time.perf_counter() - t0) / k
    rows[f"scipy RK45 rtol 1e-6 loop (timed on {k}, x100)"] = {"median_s": 100 * per}
    return rows


def case_throughput():
    """Rollouts per second for N samples: jaxtruck RK4 dt 0.05 (the lax.scan path, and
    Diffrax's loop for comparison) on every device against the CasADi C-RK4 map on 2 threads
    (first call, with compilation, apart)."""
    rows = {}
    devs = jax.devices()
    for n in (int(float(s)) for s in args.sizes.split(",")):
        ps = params_batch(samples(n, seed=1))
        fn = jt_ensemble("rk4-scan", 0.05, devs)
        c, _ = compile_and_first(fn, ps)
        loop = jt_ensemble("rk4", 0.05, devs)
        compile_and_first(loop, ps)
        t = interleaved({"jaxtruck": (fn, (ps,)), "loop": (loop, (ps,))},
                        repeats=max(1, min(args.repeats, 3)))
        row = {"jaxtruck_first_s": c, "jaxtruck_s": t["jaxtruck"]["median_s"],
               "jaxtruck_per_s": n / t["jaxtruck"]["median_s"],
               "jaxtruck_diffrax_loop_per_s": n / t["loop"]["median_s"]}
        if cb is not None:
            try:
                f, _ = casadi_rk4(0.05)
                m = cb.mapped(f, n, 2)
                X0s, TH = np.tile(X0[:, None], (1, n)), samples(n, seed=1).T
                t = interleaved({"casadi": (lambda: m(X0s, TH), ())},
                                repeats=max(1, min(args.repeats, 3)))
                row.update(casadi_s=t["casadi"]["median_s"],
                           casadi_per_s=n / t["casadi"]["median_s"])
                row["ratio_jaxtruck_over_casadi"] = row["jaxtruck_per_s"] / row["casadi_per_s"]
            except RuntimeError as e:
                row["casadi"] = f"skipped: {e}"
        rows[str(n)] = row
    return rows


def jt_sens(kind, v):
    solve = jt_solve(kind, v).replace(adjoint=dfx.ForwardMode())
    ts = jnp.asarray(TS, DTYPE)

    def x_of(theta):
        p = P.with_values(FREE, theta)
        return jt.simulate(MODEL, SCEN, p, ts=ts, outputs=False, validate=False, solve=solve).x
    return jax.jit(jax.jacfwd(x_of)), jax.jit(x_of)


def case_sensitivities():
    """d x(t) / d theta for the six: jacfwd (Tsit5 and RK4), CVODES forward sensitivities,
    SciPy forward differences; each against its own single rollout."""
    th = jnp.asarray(THETA0, DTYPE)
    ref_jac, _ = jt_sens("tsit5", 1e-10)
    R = np.asarray(ref_jac(th))  # (T, n, 6)
    scale = np.maximum(np.abs(R).max(0), 1e-12)
    err = lambda J: float(np.max(np.abs(np.asarray(J) - R) / scale))  # noqa: E731
    rows, cases = {}, {}
    for kind, v in (("tsit5", 1e-6), ("tsit5", 1e-8), ("rk4", 0.05), ("rk4", 0.025),
                    ("rk4-scan", 0.025)):
        jac, fwd = jt_sens(kind, v)
        c, J = compile_and_first(jac, th)
        cf, _ = compile_and_first(fwd, th)
        name = f"jaxtruck {kind} {v:g}"
        rows[name + " jacfwd"] = {"compile_s": c, "error": err(J)}
        rows[name + " rollout"] = {"compile_s": cf}
        cases[name + " jacfwd"] = (jac, (th,))
        cases[name + " rollout"] = (fwd, (th,))
    if cb is not None:
        F = cb.cvodes(P_DICT, FREE, TS, rtol=1e-6, atol=1e-8, **INPUTS)
        S = cb.cvodes_sensitivities(F)
        x, J = S(X0, THETA0)
        J = np.asarray(J).reshape(len(TS) - 1, 24, 6, order="C")
        # vec is column-major over (n, T-1): entry (i, t) at t * n + i
        rows["casadi cvodes 1e-6 forward sensitivities"] = {"error": err(
            np.concatenate([np.zeros((1, 24, 6)), J], 0))}
        cases["casadi cvodes 1e-6 forward sensitivities"] = (lambda: S(X0, THETA0), ())
        cases["casadi cvodes 1e-6 rollout"] = (lambda: F(X0, THETA0), ())
        rows["casadi cvodes 1e-6 rollout"] = {}
    times = interleaved(cases, repeats=args.repeats)
    for name, t in times.items():
        rows[name].update(t)
    for name in list(rows):
        if name.endswith("jacfwd"):
            base = name.replace("jacfwd", "rollout")
            rows[name]["ratio_to_rollout"] = rows[name]["median_s"] / rows[base]["median_s"]
    name = "casadi cvodes 1e-6 forward sensitivities"
    if name in rows:
        rows[name]["ratio_to_rollout"] = (rows[name]["median_s"]
                                          / rows["casadi cvodes 1e-6 rollout"]["median_s"])
    t0 = time.perf_counter()
    J = sb.sensitivities_fd(P_DICT, FREE, X0, sb.ramp_inputs(**INPUTS), TS, rtol=1e-8,
                            atol=1e-10)
    t_fd = time.perf_counter() - t0
    t0 = time.perf_counter()
    sb.rollout(P_DICT, X0, sb.ramp_inputs(**INPUTS), TS, rtol=1e-8, atol=1e-10)
    rows["scipy RK45 1e-8 forward differences (once)"] = {
        "median_s": t_fd, "error": err(J), "ratio_to_rollout": t_fd / (time.perf_counter() - t0)}
    return rows


def case_pem():
    """One prediction-error loss + gradient over the six on one recorded run (the yaw rates,
    roll angles and articulation of the nominal run with white noise): reverse mode, forward
    mode, against one loss evaluation; CVODES loss + forward-sensitivity gradient."""
    idx = [8, 11, 12, 15]  # yaw rates, roll angles
    rng = np.random.default_rng(0)
    y = REF[:, idx] + rng.normal(size=(len(TS), len(idx))) * np.array([2e-3, 2e-3, 9e-4, 9e-4])
    s = jnp.asarray(np.std(REF[:, idx], 0), DTYPE)
    ts = jnp.asarray(TS, DTYPE)

    def loss(theta, adjoint=None):
        p = P.with_values(FREE, theta)
        kw = {} if adjoint is None else {"adjoint": adjoint}
        x = jt.simulate(MODEL, SCEN, p, ts=ts, outputs=False, validate=False, **kw).x
        return 0.5 * jnp.sum(((x[:, idx] - y) / s) ** 2)

    th = jnp.asarray(THETA0, DTYPE)
    fns = {"jaxtruck loss": jax.jit(loss),
           "jaxtruck loss + grad (reverse)": jax.jit(jax.value_and_grad(loss)),
           "jaxtruck loss + grad (forward)": jax.jit(
               lambda t: (loss(t), jax.jacfwd(lambda u: loss(u, dfx.ForwardMode()))(t)))}
    rows, cases = {}, {}
    for name, f in fns.items():
        c, _ = compile_and_first(f, th)
        rows[name] = {"compile_s": c}
        cases[name] = (f, (th,))
    if cb is not None:
        import casadi as ca
        F = cb.cvodes(P_DICT, FREE, TS, rtol=1e-6, atol=1e-8, **INPUTS)
        thx = ca.MX.sym("th", 6)
        X = F(X0, thx)
        E = (X[idx, :].T - ca.DM(y[1:])) / ca.repmat(ca.DM(np.asarray(s)).T, len(TS) - 1, 1)
        L = 0.5 * ca.sumsqr(E)
        G = ca.Function("lg", [thx], [L, ca.gradient(L, thx)])
        rows["casadi cvodes loss + grad"] = {}
        cases["casadi cvodes loss + grad"] = (lambda: G(THETA0), ())
    times = interleaved(cases, repeats=args.repeats)
    base = times["jaxtruck loss"]["median_s"]
    for name, t in times.items():
        rows[name].update(t, ratio_to_loss=t["median_s"] / base)
    return rows


def dgemm_peak() -> float:
    """FLOP/s of a 2000 x 2000 matrix product in the working dtype on every host core (the
    best of 5; NumPy's BLAS uses all cores)."""
    a = np.random.default_rng(0).normal(size=(2000, 2000)).astype(
        np.float32 if args.float32 else np.float64)
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        a @ a
        best = min(best, time.perf_counter() - t0)
    return 2 * 2000**3 / best


def case_flops(window_rows):
    """The fraction of the FLOP bound: XLA's flop count of one `rhs` times the evaluations of
    a case, over the case's time, against the measured DGEMM peak."""
    x, u = jnp.asarray(X0, DTYPE), jnp.zeros(3, DTYPE)
    cost = jax.jit(jt.rhs).lower(x, u, P).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    flops = float(cost["flops"])
    peak = dgemm_peak()
    out = {"rhs_flops": flops, "rhs_transcendentals": float(cost.get("transcendentals", 0)),
           "dgemm_peak_flops_per_s": peak, "cases": {}}
    n_steps = int(round(T_END / 0.05))
    for name, row in (window_rows or {}).items():
        if "median_s" not in row or not name.startswith("jaxtruck"):
            continue
        # per sample: RK4 4 evaluations per step; Tsit5 5 per step (first same as last) + 1,
        # over the batch's lockstep steps (rejected steps included)
        evals = 100 * (n_steps * 4 if "rk4" in name else row["steps_max"] * 5 + 1)
        achieved = evals * flops / row["median_s"]
        out["cases"][name] = {"rhs_evaluations": evals, "flops_per_s": achieved,
                              "fraction_of_peak": achieved / peak}
    out["ideal_rollouts_per_s"] = peak / (n_steps * 4 * flops)
    return out


def case_float32():
    """The window (RK4 dt 0.05 and Tsit5 1e-6, every device) in a float32 child process, with
    its error against this process's float64 states of the same samples."""
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "f32.npz")
        cmd = [sys.executable, __file__, "--float32", "--cases", "window_child", "--save", path,
               "--repeats", str(args.repeats), "--devices", str(args.devices)]
        cmd += ["--ynn-dots"] if args.ynn_dots else []
        cmd += ["--fusion-emitters"] if args.fusion_emitters else []
        cmd += ["--multi-output-fusion"] if args.multi_output_fusion else []
        cmd += ["--fused-loops"] if args.fused_loops else []
        cmd += ["--scan-stages"] if args.scan_stages else []
        cmd += ["--form", args.form]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
        if proc.returncode != 0:
            return {"failed": proc.stderr[-2000:]}
        child = json.loads(proc.stdout)
        ref = window_reference()
        with np.load(path) as z:
            for key in z.files:
                child["cases"][key]["error_vs_float64_reference"] = window_error(z[key], ref)
        return child["cases"]


def window_child():
    """(float32 child) the window cases, timed, states saved for the parent."""
    ps = params_batch(samples(100))
    devs = jax.devices()
    cases, saved, rows = {}, {}, {}
    for kind, v in (("rk4-scan", 0.05), ("tsit5", 1e-6)):
        fn = jt_ensemble(kind, v, devs)
        c, out = compile_and_first(fn, ps)
        name = f"jaxtruck {kind} {v:g}, {len(devs)} device(s), float32"
        saved[name] = np.asarray(out.trajectory.x, np.float64)
        rows[name] = {"compile_s": c}
        cases[name] = (fn, (ps,))
    for name, t in interleaved(cases, repeats=args.repeats).items():
        rows[name].update(t)
    np.savez(args.save, **saved)
    print(json.dumps({"cases": rows}))


def case_compile_cache():
    """The persistent compilation cache on CPU: the window's compile in a fresh process
    without and twice with a cache directory (the second should read the first's entry)."""
    code = ("import time, jax; jax.config.update('jax_enable_x64', True);"
            "import sys; sys.argv = ['x'];"
            "t0 = time.perf_counter();"
            "import jaxtruck as jt;"
            "p = jt.TruckParams.nominal(); sc = jt.ramp_steer();"
            "f = jax.jit(lambda p: jt.simulate(jt.TractorSemitrailer(), sc, p, "
            "outputs=False, validate=False).x);"
            "t1 = time.perf_counter(); jax.block_until_ready(f(p));"
            "print(time.perf_counter() - t1)")
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for name, env in (("no cache", {}),
                          ("cache, cold", {"JAX_COMPILATION_CACHE_DIR": d,
                                           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
                                           "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0"}),
                          ("cache, warm", {"JAX_COMPILATION_CACHE_DIR": d,
                                           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
                                           "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0"})):
            # one device, the YNNPACK and emitter settings of this run
            from jaxtruck._host import host_flags

            e = dict(os.environ, XLA_FLAGS=host_flags(
                ynn_dots=args.ynn_dots, flags="", fusion_emitters=args.fusion_emitters,
                multi_output_fusion=args.multi_output_fusion, fused_loops=args.fused_loops))
            e.update(env)
            proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                  env=e)
            out[name] = (float(proc.stdout.strip().splitlines()[-1]) if proc.returncode == 0
                         else f"failed: {proc.stderr[-500:]}")
        out["cache_files"] = sum(len(f) for _, _, f in os.walk(d))
    return out


def main():
    if "window_child" in CASES:
        return window_child()
    runs = [("single", case_single), ("window", case_window), ("throughput", case_throughput),
            ("sensitivities", case_sensitivities), ("pem", case_pem)]
    for name, fn in runs:
        if name in CASES:
            t0 = time.perf_counter()
            RESULT[name] = fn()
            print(f"[bench] {name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    if "flops" in CASES:
        RESULT["flops"] = case_flops(RESULT.get("window"))
    if "float32" in CASES and not args.float32:
        RESULT["float32"] = case_float32()
    if "compile_cache" in CASES:
        RESULT["compile_cache"] = case_compile_cache()
    emit(RESULT, args.out)


if __name__ == "__main__":
    main()
