"""Gymnasium environments over `TruckEnv` (the `rl` extra): `TruckGymEnv`, one truck, and
`TruckVectorEnv`, a batch of trucks stepped as one vmapped, compiled call on the JAX side.
Both are registered under the `jaxtruck/` namespace when `jaxtruck.env` is imported with
gymnasium installed (`REGISTERED`)."""

from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from ._env import AutoReset, EnvParams, TruckEnv


REGISTERED = {"jaxtruck/IncreasingCurve-v0": "increasing-curve",
              "jaxtruck/Overtake-v0": "overtake"}
"""The registered ids and their scenarios."""


def _spaces(env: TruckEnv, dtype):
    obs = spaces.Box(-np.inf, np.inf, (len(env.obs_names),), dtype)
    act = spaces.Box(-1.0, 1.0, (env.num_actions,), dtype)
    return obs, act


def _host(info: dict) -> dict:
    return {k: np.asarray(v) for k, v in info.items()}


class TruckGymEnv(gym.Env):
    """One truck of `TruckEnv(scenario, **options)` behind the Gymnasium API. `params`: the
    `EnvParams` (default the environment's). `render_mode="rgb_array"`: `render` returns the
    plan view (`plotting.plan_view`) as an RGB array. Actions and observations are float
    arrays of JAX's default precision (float64 with x64 enabled)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, scenario="increasing-curve", *, params: EnvParams | None = None,
                 render_mode: str | None = None, **options):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        self.env = TruckEnv(scenario, **options)
        self.params = self.env.default_params if params is None else params
        self.render_mode = render_mode
        self._dtype = np.dtype(jnp.zeros(()).dtype)
        self.observation_space, self.action_space = _spaces(self.env, self._dtype)
        self.metadata = dict(self.metadata, render_fps=round(1.0 / self.env.dt))
        self._reset, self._step = jax.jit(self.env.reset), jax.jit(self.env.step)
        self._state = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        key = jax.random.key(int(self.np_random.integers(2**31)))
        obs, self._state = self._reset(key, self.params)
        return np.asarray(obs, self._dtype), {}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("TruckGymEnv.step before reset")
        key = jax.random.key(int(self.np_random.integers(2**31)))
        a = jnp.asarray(np.asarray(action, self._dtype))
        obs, self._state, reward, _, info = self._step(key, self._state, a, self.params)
        info = _host(info)
        return (np.asarray(obs, self._dtype), float(reward), bool(info.pop("terminated")),
                bool(info.pop("truncated")), info)

    def render(self):
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        from ..plotting import plan_view_rgb

        return plan_view_rgb(self.env.scenario, np.asarray(self._state.x),
                             self._state.truck, t=float(self._state.t))


class TruckVectorEnv(VectorEnv):
    """`num_envs` trucks of `TruckEnv(scenario, **options)` stepped together: one compiled,
    vmapped `AutoReset` step a call (same-step autoreset: an ended episode's last observation
    is in `info["final_obs"]`, its truck's next episode starts in the returned one)."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 16, scenario="increasing-curve", *,
                 params: EnvParams | None = None, **options):
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs = {num_envs!r} must be an integer >= 1")
        self.env = AutoReset(TruckEnv(scenario, **options))
        self.params = self.env.default_params if params is None else params
        self.num_envs = num_envs
        self._dtype = np.dtype(jnp.zeros(()).dtype)
        self.single_observation_space, self.single_action_space = _spaces(self.env.env,
                                                                          self._dtype)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space,
                                                              num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self._reset = jax.jit(jax.vmap(self.env.reset, in_axes=(0, None)))
        self._step = jax.jit(jax.vmap(self.env.step, in_axes=(0, 0, 0, None)))
        self._state, self._key = None, jax.random.key(0)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._key = jax.random.key(seed)
        self._key, k = jax.random.split(self._key)
        obs, self._state = self._reset(jax.random.split(k, self.num_envs), self.params)
        return np.asarray(obs, self._dtype), {}

    def step(self, actions):
        if self._state is None:
            raise RuntimeError("TruckVectorEnv.step before reset")
        self._key, k = jax.random.split(self._key)
        a = jnp.asarray(np.asarray(actions, self._dtype))
        obs, self._state, reward, _, info = self._step(jax.random.split(k, self.num_envs),
                                                       self._state, a, self.params)
        info = _host(info)
        return (np.asarray(obs, self._dtype), np.asarray(reward, self._dtype),
                info.pop("terminated"), info.pop("truncated"), info)


def register() -> None:
    """Register `REGISTERED` with Gymnasium (once)."""
    for gid, scenario in REGISTERED.items():
        if gid not in gym.registry:
            gym.register(gid, entry_point="jaxtruck.env._gym:TruckGymEnv",
                         vector_entry_point="jaxtruck.env._gym:TruckVectorEnv",
                         kwargs={"scenario": scenario})
