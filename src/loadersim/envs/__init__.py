"""Gymnasium environments (optional extra: `pip install "loadersim[gym]"`).

Importing this package registers ``loadersim/LoaderDig-v0`` (`loadersim.envs.dig.LoaderDigEnv`):

    import gymnasium
    import loadersim.envs  # noqa: F401  (registers the environment)
    env = gymnasium.make("loadersim/LoaderDig-v0", scenario="group2")
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as exc:  # the extra is not installed
    raise ImportError('loadersim.envs needs Gymnasium: pip install "loadersim[gym]"') from exc

ENV_ID = "loadersim/LoaderDig-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="loadersim.envs.dig:LoaderDigEnv")

__all__ = ["ENV_ID"]
