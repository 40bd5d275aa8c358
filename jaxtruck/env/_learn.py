"""Policy learning by gradient through the environment (analytic policy gradients): a small
Equinox MLP policy (`MLPPolicy`), trained by backpropagation through truncated rollouts of a
batch of randomised trucks (`train_apg`), and evaluated on whole episodes (`evaluate`)."""

import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._errors import InputError
from ._env import OBS_UNITS, AutoReset, EnvParams, TruckEnv, _tree_where


SCALES = {"m": 1.0, "rad": 0.1, "m/s": 10.0, "rad/s": 0.3, "-": 0.5, "1/m": 0.03}
"""The typical magnitude of an observation by its unit, by which `MLPPolicy` divides it."""


def obs_scales(env: TruckEnv) -> jax.Array:
    """`(n_obs,)` the typical magnitudes of `env`'s observation entries (`SCALES`)."""
    units = [OBS_UNITS["curvature" if n.startswith("curvature_") else n]
             for n in env.obs_names]
    return jnp.asarray([SCALES[u] for u in units])


class MLPPolicy(eqx.Module):
    """obs -> action in [-1, 1]^2: an MLP (`width`, `depth`, tanh) on the observation divided
    by `obs_scales`, its output through tanh. The last layer starts at zero, so the untrained
    policy is the zero action (the scenario's own driver with `assist=True`)."""

    mlp: eqx.nn.MLP
    scale: jax.Array

    def __init__(self, env: TruckEnv, key, width: int = 64, depth: int = 2):
        n_obs = len(env.obs_names)
        mlp = eqx.nn.MLP(n_obs, env.num_actions, width, depth, activation=jnp.tanh, key=key)
        last = mlp.layers[-1]
        assert last.bias is not None  # (eqx.nn.MLP's layers have biases by default)
        mlp = eqx.tree_at(lambda m: (m.layers[-1].weight, m.layers[-1].bias), mlp,
                          (jnp.zeros_like(last.weight), jnp.zeros_like(last.bias)))
        self.mlp, self.scale = mlp, obs_scales(env)

    def __call__(self, obs):
        return jnp.tanh(self.mlp(obs / self.scale.astype(obs.dtype)))


def evaluate(env: TruckEnv, params: EnvParams, policy: Callable, key, trucks: int = 64):
    """Whole episodes of `trucks` randomised trucks (drawn by `key`) under `policy`: a dict of
    the mean return, the fraction of trucks that completed the route, and the fractions that
    exceeded (ratio above 1 at any step) the roll, LTR and lane limits."""
    return _evaluate(env, params, policy, key, trucks)


@eqx.filter_jit
def _evaluate(env, params, policy, key, trucks):
    obs, st = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, trucks), params)

    def body(carry, _):
        obs, st, worst, done_ok = carry
        a = jax.vmap(policy)(obs)
        obs, st2, r, _, info = jax.vmap(env.step, in_axes=(None, 0, 0, None))(key, st, a,
                                                                            params)
        live = ~st.done
        worst = jnp.where(live[:, None], jnp.maximum(worst, info["ratios"]), worst)
        return (obs, st2, worst, done_ok | info["complete"]), r

    worst0 = jnp.zeros((trucks, 4), obs.dtype)
    (_, _, worst, complete), r = jax.lax.scan(
        body, (obs, st, worst0, jnp.zeros(trucks, bool)), None, length=env.max_steps)
    exceeded = worst > 1.0
    return {"return": jnp.mean(jnp.sum(r, axis=0)), "completed": jnp.mean(complete),
            "roll_exceeded": jnp.mean(exceeded[:, 0] | exceeded[:, 1]),
            "ltr_exceeded": jnp.mean(exceeded[:, 2]),
            "lane_exceeded": jnp.mean(exceeded[:, 3])}


class _Carry(eqx.Module):
    obs: jax.Array
    state: object


def _apg_loss(policy, env, params, carry, key, horizon):
    auto = AutoReset(env)

    def body(c, k):
        obs, st = c
        obs, st, r, _, _ = jax.vmap(auto.step, in_axes=(0, 0, 0, None))(
            jax.random.split(k, obs.shape[0]), st, jax.vmap(policy)(obs), params)
        return (obs, st), r

    (obs, st), r = jax.lax.scan(body, (carry.obs, carry.state), jax.random.split(key, horizon))
    return -jnp.mean(jnp.sum(r, axis=0)), _Carry(obs, st)


@eqx.filter_jit
def _spread(env, params, carry, key):
    """Each truck driven by the zero action a random number of steps (0 to a whole episode),
    so that the trucks of a batch meet different parts of the route in each window."""
    auto = AutoReset(env)
    n = carry.obs.shape[0]
    k_len, key = jax.random.split(key)
    until = jax.random.randint(k_len, (n,), 0, env.max_steps)

    def body(c, i):
        obs, st = c
        obs2, st2, _, _, _ = jax.vmap(auto.step, in_axes=(0, 0, 0, None))(
            jax.random.split(jax.random.fold_in(key, i), n), st,
            jnp.zeros((n, env.num_actions), obs.dtype), params)
        obs, st = jax.vmap(_tree_where)(i < until, (obs2, st2), (obs, st))
        return (obs, st), None

    (obs, st), _ = jax.lax.scan(body, (carry.obs, carry.state), jnp.arange(env.max_steps))
    return _Carry(obs, st)


@eqx.filter_jit
def _apg_step(policy, opt_state, env, params, carry, key, horizon, optim):
    (loss, carry), g = eqx.filter_value_and_grad(_apg_loss, has_aux=True)(
        policy, env, params, carry, key, horizon)
    # a truck whose step failed may leave a non-finite gradient: it must not move the policy
    g = jax.tree.map(lambda a: jnp.where(jnp.isfinite(a), a, 0.0), g)
    updates, opt_state = optim.update(g, opt_state, eqx.filter(policy, eqx.is_array))
    carry = jax.lax.stop_gradient(carry)  # truncated backpropagation: the next window starts
    return eqx.apply_updates(policy, updates), opt_state, carry, loss


def train_apg(env: TruckEnv, params: EnvParams, *, key, iterations: int = 200,
              trucks: int = 64, horizon: int = 20, learning_rate: float = 1e-3,
              evaluate_every: int = 20, eval_trucks: int = 64, eval_key=None,
              width: int = 64, log: Callable[[str], None] | None = None):
    """Train an `MLPPolicy` by analytic policy gradients: each iteration rolls `trucks`
    randomised trucks (auto-reset, so each carries on where the last window ended) `horizon`
    steps under the policy, and takes one Adam step (gradient norm clipped to 1) on minus the
    mean summed reward, differentiated through the environment. Before the first window each
    truck drives a random part of an episode with the zero action, so that a batch's windows
    meet the whole route rather than all the same stretch of it. Every `evaluate_every`
    iterations (and at the end) `evaluate` on `eval_trucks` trucks of a fixed draw: the draw
    of `eval_key`, or of a key split from `key` if it is None (give the same `eval_key` to
    compare two methods on the same trucks).
    Returns (policy, history): history a dict of arrays over the evaluations (`env_steps`,
    `wall_s`, and `evaluate`'s entries)."""
    for name, v in (("iterations", iterations), ("trucks", trucks), ("horizon", horizon),
                    ("evaluate_every", evaluate_every), ("eval_trucks", eval_trucks)):
        if not (isinstance(v, int) and v >= 1):
            raise InputError(f"train_apg: {name} = {v!r} must be an integer >= 1")
    k_init, k_reset, k_eval, key = jax.random.split(key, 4)
    k_eval = k_eval if eval_key is None else eval_key
    policy = MLPPolicy(env, k_init, width=width)
    optim = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(learning_rate))
    opt_state = optim.init(eqx.filter(policy, eqx.is_array))
    obs, st = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_reset, trucks), params)
    carry = _spread(env, params, _Carry(obs, st), jax.random.fold_in(k_reset, 1))
    history: dict[str, list] = {"env_steps": [], "wall_s": []}
    t0, say = time.perf_counter(), (log or (lambda _: None))

    def record(i):
        ev = {k: float(v) for k, v in evaluate(env, params, policy, k_eval, eval_trucks).items()}
        history["env_steps"].append(i * trucks * horizon)
        history["wall_s"].append(time.perf_counter() - t0)
        for k, v in ev.items():
            history.setdefault(k, []).append(v)
        say(f"apg: {i * trucks * horizon} env steps, return {ev['return']:.1f}, completed "
            f"{100 * ev['completed']:.0f} %, lane exceeded {100 * ev['lane_exceeded']:.0f} %")

    record(0)
    for i in range(1, iterations + 1):
        key, k = jax.random.split(key)
        policy, opt_state, carry, _ = _apg_step(policy, opt_state, env, params, carry, k,
                                                horizon, optim)
        if i % evaluate_every == 0 or i == iterations:
            record(i)
    return policy, {k: np.asarray(v) for k, v in history.items()}
