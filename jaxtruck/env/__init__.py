"""jaxtruck as an environment for learning pipelines: `TruckEnv`, path following with speed
choice as pure functions in the shape of gymnax's API (`reset(key, params)`,
`step(key, state, action, params)`) that jit, vmap and differentiate; `AutoReset`; and,
with the `rl` extra (gymnasium), the Gymnasium environments registered as
`jaxtruck/IncreasingCurve-v0` and `jaxtruck/Overtake-v0` when this module is imported.
"""

from ._env import (
    ACTION_NAMES as ACTION_NAMES,
    OBS_NAMES as OBS_NAMES,
    OBS_UNITS as OBS_UNITS,
    PREVIEW as PREVIEW,
    Assisted as Assisted,
    AutoReset as AutoReset,
    Bounds as Bounds,
    EnvParams as EnvParams,
    EnvState as EnvState,
    Rewards as Rewards,
    TruckEnv as TruckEnv,
    obs_names as obs_names,
)
from ._learn import (
    SCALES as SCALES,
    MLPPolicy as MLPPolicy,
    evaluate as evaluate,
    obs_scales as obs_scales,
    train_apg as train_apg,
)


try:  # the `rl` extra
    import gymnasium as _gymnasium  # noqa: F401
except ImportError:  # pragma: no cover - without the extra: the functional API only
    pass
else:
    from ._gym import (
        REGISTERED as REGISTERED,
        TruckGymEnv as TruckGymEnv,
        TruckVectorEnv as TruckVectorEnv,
        register as register,
    )

    register()
