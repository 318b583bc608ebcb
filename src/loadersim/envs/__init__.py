"""Gymnasium environments (optional extra: `pip install "loadersim[gym]"`).

Importing this package registers ``loadersim/LoaderDig-v1`` (`loadersim.envs.dig.LoaderDigEnv`;
v0's reward made standing still the best policy, and it is gone):

    import gymnasium
    import loadersim.envs  # noqa: F401  (registers the environment)
    env = gymnasium.make("loadersim/LoaderDig-v1", scenario="group2")
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as exc:  # the extra is not installed
    raise ImportError('loadersim.envs needs Gymnasium: pip install "loadersim[gym]"') from exc

from loadersim.envs.dig import REWARD_THRESHOLD  # noqa: E402

ENV_ID = "loadersim/LoaderDig-v1"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="loadersim.envs.dig:LoaderDigEnv", reward_threshold=REWARD_THRESHOLD,
                       nondeterministic=False)

__all__ = ["ENV_ID"]
