"""mixgail: imitation learning from expert *and* negative demonstrations.

Importing the package registers the built-in environments with Gymnasium
(``mixgail/RCCar-v0``, ``mixgail/Racing-v0``).
"""

from __future__ import annotations

from mixgail.envs import register_envs as _register_envs
from mixgail.errors import MixgailError
from mixgail.rewards.constraint import ConstraintReward, constraint_reward

__version__ = "0.1.0"

_register_envs()

__all__ = ["ConstraintReward", "MixgailError", "__version__", "constraint_reward"]
