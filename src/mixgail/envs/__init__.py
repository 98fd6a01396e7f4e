"""Built-in simulators: the RC car corridor (``mixgail/RCCar-v0``) and a TORCS-like racing car
(``mixgail/Racing-v0``), single and natively batched.
"""

from __future__ import annotations

import gymnasium as gym


def register_envs() -> None:
    """Register the built-in envs with Gymnasium (idempotent)."""
    specs = {
        "mixgail/RCCar-v0": dict(
            entry_point="mixgail.envs.rccar:RCCarEnv",
            vector_entry_point="mixgail.envs.rccar_vector:RCCarVectorEnv",
            max_episode_steps=1000,
        ),
        "mixgail/Racing-v0": dict(
            entry_point="mixgail.envs.racing:RacingEnv",
            vector_entry_point="mixgail.envs.racing_vector:RacingVectorEnv",
            max_episode_steps=2000,
        ),
        # The real TORCS (Debian's package + the bridge robot, `mixgail torcs install`); the
        # module is imported only when the env is made, so nothing else depends on TORCS.
        "mixgail/Torcs-v0": dict(
            entry_point="mixgail.envs.torcs.env:TorcsEnv",
            vector_entry_point="mixgail.envs.torcs.vector:TorcsVectorEnv",
            max_episode_steps=5000,
        ),
    }
    for env_id, kwargs in specs.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, **kwargs)
