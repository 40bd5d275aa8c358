"""Learning by gradient against PPO on the same task and the same budget of environment steps:
`jaxtruck.env.train_apg` (analytic policy gradients through the simulator) and rejax's PPO
(through gymnax's functional API, over an adapter of `TruckEnv`), both on the increasing curve
with the trailer's mass, CoG height and cornering stiffness drawn per episode within 15 %, both
evaluated by `jaxtruck.env.evaluate` on the same 64 trucks (one fixed draw), in float32.

    pip install -e ".[ppo]"                 # rejax (flax, distrax, gymnax)
    python benchmarks/learn_compare.py [--budget 384000] [--quick] [--methods apg,ppo]
                                       [--out FILE.json] [--plot DIR]

Prints one JSON object (and writes it to --out): per method the learning curve (return,
completed, exceedances against environment steps and wall time) and the wall time in all.
"""

import argparse
import sys
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).parent))
ap = argparse.ArgumentParser()
ap.add_argument("--budget", type=int, default=384_000, help="environment steps per method")
ap.add_argument("--trucks", type=int, default=64)
ap.add_argument("--horizon", type=int, default=20, help="APG's window [steps]")
ap.add_argument("--evaluations", type=int, default=12)
ap.add_argument("--quick", action="store_true", help="a budget of 3 200 steps, 8 trucks")
ap.add_argument("--seed", type=int, default=0)
ap.add_argument("--methods", default="apg,ppo", help="comma-separated, of apg and ppo")
ap.add_argument("--out", default=None)
ap.add_argument("--plot", default=None)
import _harness  # noqa: E402 (before JAX starts)


_harness.add_host_arguments(ap)
args = ap.parse_args()
METHODS = [m.strip() for m in args.methods.split(",") if m.strip()]
if not METHODS or set(METHODS) - {"apg", "ppo"}:
    ap.error(f"--methods {args.methods!r}: a comma-separated list of apg and ppo")
if args.quick:
    args.budget, args.trucks, args.horizon, args.evaluations = 3_200, 8, 10, 2
_harness.set_host_flags(args, 1)


import jax


# float32 for both methods: rejax's running statistics of the observations are float32 and
# mix badly with float64 (a scan's carry changes dtype)
jax.config.update("jax_enable_x64", False)
import jax.numpy as jnp
import numpy as np
from _harness import emit, machine
from flax import struct
from gymnax.environments import environment, spaces
from rejax import PPO

import jaxtruck as jt
from jaxtruck.env import AutoReset, EnvParams, TruckEnv, evaluate, train_apg
from jaxtruck.uncertainty import Uniform


RANDOMISED = ["trailer.m", "trailer.h", "axles.trailer.C_alpha"]
EVAL_TRUCKS, EVAL_SEED = 64, 12345  # one draw of evaluation trucks for both methods


@struct.dataclass
class _GymnaxParams:
    env: EnvParams
    max_steps_in_episode: int = struct.field(pytree_node=False, default=336)


class TruckGymnax(environment.Environment):
    """`TruckEnv` behind gymnax's `Environment`, with the five-tuple `step` (auto-reset)
    that rejax's algorithms take."""

    def __init__(self, env: TruckEnv):
        super().__init__()
        self.env, self.auto = env, AutoReset(env)

    def step(self, key, state, action, params=None):
        params = self.default_params if params is None else params
        obs, state, reward, done, info = self.auto.step(key, state, action, params.env)
        # (rejax keeps its running statistics in float32; the simulation stays float64)
        return (obs.astype(jnp.float32), state, reward.astype(jnp.float32), done,
                {"discount": 1.0 - info["terminated"]})

    def reset(self, key, params=None):
        params = self.default_params if params is None else params
        obs, state = self.env.reset(key, params.env)
        return obs.astype(jnp.float32), state

    @property
    def default_params(self):
        return _GymnaxParams(env=self.env.default_params, max_steps_in_episode=self.env.max_steps)

    def step_env(self, key, state, action, params):
        obs, state, reward, done, info = self.env.step(key, state, action, params.env)
        return obs, state, reward, done, {"discount": 1.0 - info["terminated"]}

    def is_truncated(self, state, params):  # (TruckEnv truncates its episodes itself)
        return state.steps >= params.max_steps_in_episode

    def is_terminal(self, state, params):
        return state.done

    def reset_env(self, key, params):
        return self.env.reset(key, params.env)

    def action_space(self, params=None):
        return spaces.Box(-1.0, 1.0, (self.env.num_actions,))

    def observation_space(self, params=None):
        return spaces.Box(-jnp.inf, jnp.inf, (len(self.env.obs_names),))

    @property
    def num_actions(self):
        return self.env.num_actions


def run_apg(env, params, eval_key):
    iterations = max(1, args.budget // (args.trucks * args.horizon))
    t0 = time.perf_counter()
    _, hist = train_apg(env, params, key=jax.random.key(args.seed), iterations=iterations,
                        trucks=args.trucks, horizon=args.horizon,
                        evaluate_every=max(1, iterations // args.evaluations),
                        eval_trucks=EVAL_TRUCKS, eval_key=eval_key,
                        log=lambda s: print(s, file=sys.stderr))
    return {k: v.tolist() for k, v in hist.items()}, time.perf_counter() - t0


def run_ppo(env, params, eval_key):
    genv = TruckGymnax(env)
    gparams = _GymnaxParams(env=params, max_steps_in_episode=env.max_steps)
    num_steps = 64 if not args.quick else 16
    freq = max(args.trucks * num_steps, args.budget // args.evaluations)

    def callback(algo, ts, rng):
        act = algo.make_act(ts)
        return evaluate(env, params, lambda o: act(o.astype(jnp.float32), eval_key), eval_key,
                        EVAL_TRUCKS)

    algo = PPO.create(env=genv, env_params=gparams, total_timesteps=args.budget,
                      eval_freq=freq, num_envs=args.trucks, num_steps=num_steps,
                      num_minibatches=4, num_epochs=4, learning_rate=3e-4,
                      normalize_observations=True, normalize_rewards=True,
                      max_grad_norm=0.5).replace(eval_callback=callback)
    t0 = time.perf_counter()
    train = jax.jit(algo.train)
    ts, ev = jax.block_until_ready(train(jax.random.key(args.seed)))
    wall = time.perf_counter() - t0
    n = len(np.asarray(ev["return"]))
    steps = [min(i * freq, args.budget) for i in range(n)]
    curve = {k: np.asarray(v).tolist() for k, v in ev.items()}
    # one compiled call: the evaluations' times are not known apart; spread them evenly
    return {"env_steps": steps, "wall_s": list(np.linspace(0, wall, n)), **curve}, wall


def main():
    p0 = jt.TruckParams.nominal()
    env = TruckEnv("increasing-curve", randomise=Uniform.relative(p0, RANDOMISED, 0.15))
    params = env.default_params
    eval_key = jax.random.key(EVAL_SEED)
    out = {"machine": machine(), "task": {"scenario": "increasing-curve",
                                          "randomised": RANDOMISED, "eps": 0.15},
           "budget": args.budget, "trucks": args.trucks, "horizon": args.horizon,
           "evaluation": {"trucks": EVAL_TRUCKS, "key": EVAL_SEED, "same_for_both": True}}
    for name, fn in (("apg", run_apg), ("ppo", run_ppo)):
        if name not in METHODS:
            continue
        curve, wall = fn(env, params, eval_key)
        out[name] = {"curve": curve, "wall_s": wall}
        print(f"[learn_compare] {name}: return {curve['return'][0]:.1f} -> "
              f"{curve['return'][-1]:.1f} in {wall:.0f} s", file=sys.stderr)
    emit(out, args.out)
    if args.plot:
        from jaxtruck.plotting import plot_learning_curves, save_figures

        fig = plot_learning_curves({m: out[m]["curve"] for m in METHODS},
                                   title="increasing curve, randomised trailers")
        save_figures({"learning-apg-ppo": fig}, args.plot)


if __name__ == "__main__":
    main()
