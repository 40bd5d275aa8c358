"""`jaxtruck learn`: a policy trained on the learning environment (`jaxtruck.env`) by
gradient through the simulator, with its learning curve."""

import time

from ..io import save_json
from . import _common as c, _plants as pl


QUICK = {"iterations": 10, "trucks": 8, "horizon": 10, "eval_trucks": 8, "evaluate_every": 5}
DEFAULTS = {"iterations": 300, "trucks": 64, "horizon": 20, "eval_trucks": 64,
            "evaluate_every": 25}


def register(sub):
    p = sub.add_parser(
        "learn", help="train a policy on the learning environment by gradient (APG)",
        description="Train an MLP policy for steering and speed corrections (jaxtruck.env) on "
                    "a closed-loop scenario with the --randomise parameters drawn per "
                    "episode from U(mu -+ eps mu), by analytic policy gradients (Adam on the "
                    "summed reward of --horizon steps of --trucks trucks, differentiated "
                    "through the simulator); evaluate it on whole episodes every "
                    "--evaluate-every iterations and print the learning curve.")
    c.add_scenario(p, "increasing-curve", closed_loop_only=True)
    c.add_params(p)
    c.add_tyres(p)
    a = p.add_argument
    a("--method", default="apg", choices=["apg"], help="the learning method: apg (analytic "
      "policy gradients through the environment)")
    a("--randomise", default="trailer.m,trailer.h,axles.trailer.C_alpha",
      help="comma-separated dotted names drawn per episode (none: a fixed truck)")
    a("--eps", type=float, default=0.15, help="relative half-width of the draws (a fraction)")
    for name, default in DEFAULTS.items():
        a(f"--{name.replace('_', '-')}", type=int, default=None,
          help=f"default {default} ({QUICK[name]} with --quick)")
    a("--learning-rate", type=float, default=1e-3, help="Adam's step size")
    a("--seed", type=int, default=0, help="seed of the policy, the trucks and the draws")
    a("--quick", action="store_true", help="a small run (seconds after compilation)")
    a("--plot", metavar="DIR", help="write the learning curve figure there")
    a("--summary", metavar="FILE.json", help="write the settings and the learning curve")
    a("--policy", metavar="FILE.eqx", help="write the trained policy's weights "
      "(equinox.tree_serialise_leaves)")
    a("--float32", action="store_true", help="run in float32 (default float64)")
    c.add_progress(p)
    p.set_defaults(func=run)


def run(args) -> int:
    import jax

    from ..env import EnvParams, TruckEnv, train_apg
    from ..io import atomic_write
    from ..uncertainty import Uniform

    c.check_args(args, files=("summary", "policy"), dirs=("plot",))
    sizes = {k: getattr(args, k) if getattr(args, k) is not None else
             (QUICK if args.quick else DEFAULTS)[k] for k in DEFAULTS}
    c.at_least(1, **sizes)
    if not 0 < args.eps < 1:
        raise c.UsageError(f"--eps must lie in (0, 1) (a fraction), got {args.eps}")
    c.positive(learning_rate=(args.learning_rate, "-"))
    params, scenario = c.load_params(args), c.scenario(args)
    names = params.checked_names(c.names(args.randomise), "--randomise") if (
        args.randomise not in ("", "none")) else ()
    dist = Uniform.relative(params, names, args.eps) if names else None
    env = TruckEnv(scenario, model=c.model(args, params), randomise=dist)
    print(f"{scenario.name}: {args.method} on {sizes['trucks']} trucks x {sizes['horizon']} "
          f"steps a window, {sizes['iterations']} iterations; randomised "
          f"{', '.join(names) or 'nothing'} (+- {100 * args.eps:g} %)")
    t0, say = time.perf_counter(), c.status(args)
    say(f"training ({c.COMPILES})")
    policy, hist = train_apg(env, EnvParams(truck=params), key=jax.random.key(args.seed),
                             learning_rate=args.learning_rate, log=say, **sizes)
    say.done()
    print("env steps   return  completed %  lane exceeded %  LTR exceeded %")
    for i, n in enumerate(hist["env_steps"]):
        print(f"{n:9d} {hist['return'][i]:8.1f} {100 * hist['completed'][i]:12.0f} "
              f"{100 * hist['lane_exceeded'][i]:16.0f} {100 * hist['ltr_exceeded'][i]:15.0f}")
    wall = time.perf_counter() - t0
    print(f"timings [s]: {{'training': {wall:.1f}}}")
    curve = {k: v.tolist() for k, v in hist.items()}
    if args.plot:
        c.write_figures(args.plot, {"learning-curve": c.figures(
            "plot_learning_curves", {args.method: hist}, title=f"{scenario.name}: learning")})
    if args.policy:
        import equinox as eqx

        atomic_write(args.policy, lambda f: eqx.tree_serialise_leaves(f, policy))
        print(f"wrote {args.policy}")
    if args.summary:
        save_json(args.summary, c.run_metadata(
            args, params, scenario, method=args.method, randomise=list(names), eps=args.eps,
            seed=args.seed, learning_rate=args.learning_rate, sizes=sizes, curve=curve,
            timings_s={"training": round(wall, 3)}, machine=pl.machine_metadata(args)))
        print(f"wrote {args.summary}")
    return 0
