"""``make_vec_env``: one factory for every vector env the library steps.

The mixgail envs have a native batched implementation (``vector_entry_point``), which is used
as is; any other Gymnasium env (even one with its own vector implementation, such as
CartPole's, whose autoreset mode is next-step) is wrapped in :class:`gymnasium.vector.SyncVectorEnv` with
*same-step* autoreset, the convention the rollout relies on (docs/DESIGN.md): when sub-env i
ends at step t, ``obs[i]`` is already the first observation of the next episode and
``info["final_obs"][i]`` holds the last one.

The built-in envs are registered before anything here runs: importing this module first ran
``mixgail/__init__.py``, which registers them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Union

import gymnasium as gym
from gymnasium.vector import AutoresetMode

from mixgail.errors import MixgailError

MIXGAIL_NAMESPACE = "mixgail"

EnvSource = Union[str, Callable[[], gym.Env]]
"""What the Python API accepts as an env: a registered Gymnasium id, or a callable with no
arguments that makes one env (``lambda: MyWrapper(gym.make("mixgail/RCCar-v0"))``), called once
per sub-env. An env *instance* is refused: a run needs several copies (its vector env, the
evaluation envs), which only an id or a factory can make."""

ACCEPTED_ENVS = (
    "a Gymnasium env id (e.g. 'mixgail/RCCar-v0') or a callable that makes an env "
    "(e.g. lambda: MyWrapper(gym.make('mixgail/RCCar-v0')))"
)


def mixgail_env_ids() -> list[str]:
    """The registered built-in env ids (``mixgail/RCCar-v0``, ...)."""
    return sorted(k for k in gym.registry if k.startswith(f"{MIXGAIL_NAMESPACE}/"))


def resolve_env_id(env_id: str) -> str:
    """The registered id for ``env_id``; ``RCCar-v0`` resolves to ``mixgail/RCCar-v0``.

    Raises:
        MixgailError: the id is not registered (the message lists the mixgail envs).
    """
    if env_id in gym.registry:
        return env_id
    namespaced = f"{MIXGAIL_NAMESPACE}/{env_id}"
    if namespaced in gym.registry:
        return namespaced
    raise MixgailError(
        f"unknown env {env_id!r}; mixgail envs: {', '.join(mixgail_env_ids())} "
        "(or any registered Gymnasium id with a Box action space, e.g. Pendulum-v1)"
    )


def check_env_source(env: Any) -> EnvSource:
    """``env`` if it is an :data:`EnvSource` (an id is resolved); else a one-line MixgailError
    that says what is accepted."""
    if isinstance(env, str):
        return resolve_env_id(env)
    if isinstance(env, (gym.Env, gym.vector.VectorEnv)) or not callable(env):
        what = "an env instance" if isinstance(env, (gym.Env, gym.vector.VectorEnv)) else type(env).__name__
        raise MixgailError(f"env must be {ACCEPTED_ENVS}; got {what} {_short(env)}")
    return env


def _short(value: Any) -> str:
    text = repr(value).splitlines()[0] if repr(value) else type(value).__name__
    return text if len(text) <= 80 else text[:77] + "..."


def make_env(source: EnvSource, **env_kwargs: Any) -> gym.Env:
    """One env from an id or a factory; a factory that returns no ``gym.Env`` is a MixgailError."""
    source = check_env_source(source)
    if isinstance(source, str):
        return gym.make(source, **env_kwargs)
    if env_kwargs:
        raise MixgailError(
            f"env_kwargs {env_kwargs} apply to env ids; an env callable makes its env itself"
        )
    env = source()
    if not isinstance(env, gym.Env):
        raise MixgailError(
            f"the env callable {_short(source)} returned {_short(env)}, not a gymnasium.Env; "
            f"env must be {ACCEPTED_ENVS}"
        )
    return env


def env_source_id(source: EnvSource) -> str:
    """The registered id behind ``source``: the id itself, or the spec id of the env a factory
    makes (wrappers keep their inner env's spec); ``""`` for an env that has no spec."""
    source = check_env_source(source)
    if isinstance(source, str):
        return source
    env = make_env(source)
    try:
        spec = env.spec
        return spec.id if spec is not None else ""
    finally:
        env.close()


def canonical_env_id(env_id: str) -> str:
    """``resolve_env_id(env_id)``, or ``env_id`` itself for an env not registered here (data
    or a policy from elsewhere keeps its id, and compares unequal to every registered one)."""
    try:
        return resolve_env_id(env_id)
    except MixgailError:
        return env_id


def make_vec_env(
    env_id: EnvSource, num_envs: int, seed: int | None = None, **env_kwargs: Any
) -> gym.vector.VectorEnv:
    """A vector env of ``num_envs`` copies of ``env_id`` with same-step autoreset.

    Args:
        env_id: a registered id (``RCCar-v0`` and ``mixgail/RCCar-v0`` are the same), or a
            callable that makes one env (stepped in a Gymnasium SyncVectorEnv).
        num_envs: number of sub-envs B (>= 1).
        seed: if given, the env is reset once with it (sub-env i gets ``seed + i``) and its
            action space is seeded; the caller's first ``reset(seed=...)`` may reseed.
        **env_kwargs: passed to the env constructor.

    Raises:
        MixgailError: unknown id, num_envs < 1, or a non-Box action space.
    """
    if num_envs < 1:
        raise MixgailError(f"num_envs must be >= 1, got {num_envs}")
    source = check_env_source(env_id)
    if not isinstance(source, str):
        env = gym.vector.SyncVectorEnv(
            [lambda: make_env(source, **env_kwargs)] * num_envs, autoreset_mode=AutoresetMode.SAME_STEP
        )
        return _checked(env, _short(source), seed)
    env_id = source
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
    return _checked(env, env_id, seed)


def _checked(env: gym.vector.VectorEnv, env_id: str, seed: int | None) -> gym.vector.VectorEnv:
    """``env`` once its action space and autoreset mode are what mixgail needs (else closed)."""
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
