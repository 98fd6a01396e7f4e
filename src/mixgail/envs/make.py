"""``make_vec_env``: one factory for every vector env the library steps.

The mixgail envs have a native batched implementation (``vector_entry_point``), which is used
as is; any other Gymnasium env (even one with its own vector implementation, such as
CartPole's, whose autoreset mode is next-step) is wrapped in :class:`gymnasium.vector.SyncVectorEnv` with
*same-step* autoreset, the convention the rollout relies on (docs/DESIGN.md): when sub-env i
ends at step t, ``obs[i]`` is already the first observation of the next episode and
``info["final_obs"][i]`` holds the last one.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.vector import AutoresetMode

from mixgail.errors import MixgailError

MIXGAIL_NAMESPACE = "mixgail"


def mixgail_env_ids() -> list[str]:
    """The registered built-in env ids (``mixgail/RCCar-v0``, ...)."""
    import mixgail  # noqa: F401  (registers the envs)

    return sorted(k for k in gym.registry if k.startswith(f"{MIXGAIL_NAMESPACE}/"))


def resolve_env_id(env_id: str) -> str:
    """The registered id for ``env_id``; ``RCCar-v0`` resolves to ``mixgail/RCCar-v0``.

    Raises:
        MixgailError: the id is not registered (the message lists the mixgail envs).
    """
    import mixgail  # noqa: F401  (registers the envs)

    if env_id in gym.registry:
        return env_id
    namespaced = f"{MIXGAIL_NAMESPACE}/{env_id}"
    if namespaced in gym.registry:
        return namespaced
    raise MixgailError(
        f"unknown env {env_id!r}; mixgail envs: {', '.join(mixgail_env_ids())} "
        "(or any registered Gymnasium id with a Box action space, e.g. Pendulum-v1)"
    )


def make_vec_env(
    env_id: str, num_envs: int, seed: int | None = None, **env_kwargs: Any
) -> gym.vector.VectorEnv:
    """A vector env of ``num_envs`` copies of ``env_id`` with same-step autoreset.

    Args:
        env_id: a registered id (``RCCar-v0`` and ``mixgail/RCCar-v0`` are the same).
        num_envs: number of sub-envs B (>= 1).
        seed: if given, the env is reset once with it (sub-env i gets ``seed + i``) and its
            action space is seeded; the caller's first ``reset(seed=...)`` may reseed.
        **env_kwargs: passed to the env constructor.

    Raises:
        MixgailError: unknown id, num_envs < 1, or a non-Box action space.
    """
    if num_envs < 1:
        raise MixgailError(f"num_envs must be >= 1, got {num_envs}")
    env_id = resolve_env_id(env_id)
    spec = gym.spec(env_id)
    if env_id.startswith(f"{MIXGAIL_NAMESPACE}/") and spec.vector_entry_point is not None:
        env = gym.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point", **env_kwargs)
    else:
        env = gym.make_vec(
            env_id,
            num_envs,
            vectorization_mode="sync",
            vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
            **env_kwargs,
        )
    if not isinstance(env.single_action_space, gym.spaces.Box):
        env.close()
        raise MixgailError(
            f"{env_id} has a {type(env.single_action_space).__name__} action space; "
            "mixgail supports continuous (Box) actions only"
        )
    mode = env.metadata.get("autoreset_mode")
    if mode is not None and AutoresetMode(mode) != AutoresetMode.SAME_STEP:
        env.close()
        raise MixgailError(
            f"{env_id}: the vector env uses {AutoresetMode(mode).value} autoreset; "
            "mixgail needs same-step autoreset"
        )
    if seed is not None:
        env.reset(seed=seed)
        env.action_space.seed(seed)
    return env
