"""Scripted drivers: :func:`make_scripted_driver` finds the one of any env that has one.

Each env's profile (:mod:`mixgail.envs.profiles`) names its driver's factory:
``mixgail/RCCar-v0`` :func:`mixgail.envs.rccar_driver.make_rccar_driver` (pure pursuit),
``mixgail/Racing-v0`` :class:`mixgail.envs.racing_driver.RacingScriptedDriver` (pure pursuit
plus speed control), ``mixgail/Torcs-v0`` :class:`mixgail.envs.torcs.driver.TorcsScriptedDriver`.
The factory is imported when a driver is first made, so TORCS's modules load only for TORCS.
This module is the top of the drivers: they share the steering law of
:mod:`mixgail.envs.pursuit` and never import it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from mixgail.envs.profiles import EnvProfile, env_profile, profiles
from mixgail.errors import MixgailError

__all__ = ["driver_profile", "make_scripted_driver"]

Driver = Callable[[np.ndarray], np.ndarray]


def _base_envs(env: Any) -> list[Any]:
    """The unwrapped envs behind ``env``: itself (batched or single) or a Sync env's list."""
    if isinstance(env, gym.vector.SyncVectorEnv):
        return [e.unwrapped for e in env.envs]
    if isinstance(env, gym.vector.AsyncVectorEnv):
        raise MixgailError("the scripted driver reads the simulator state: use the native "
                           "batched env or a SyncVectorEnv, not an AsyncVectorEnv")
    return [env.unwrapped]


def _class_names(entry_point: Any) -> set[str]:
    """``{"module:Class"}`` for an entry point given as such a string or as a class."""
    if isinstance(entry_point, str):
        return {entry_point}
    if isinstance(entry_point, type):
        return {f"{entry_point.__module__}:{entry_point.__qualname__}"}
    return set()


def driver_profile(base: Any) -> EnvProfile | None:
    """The profile that drives the unwrapped env ``base``, or None when no driver does.

    The env's spec id when its profile names a driver; otherwise (an env built without
    ``gym.make``, or registered under an id of its own) the profile of the registered env
    whose entry point is ``base``'s class or one of its bases.
    """
    spec = getattr(base, "spec", None)
    if spec is not None and env_profile(spec.id).scripted_driver is not None:
        return env_profile(spec.id)
    classes = {f"{c.__module__}:{c.__qualname__}" for c in type(base).__mro__}
    for profile in profiles():
        registered = gym.registry.get(profile.env_id)
        if profile.scripted_driver is None or registered is None:
            continue
        if classes & (_class_names(registered.entry_point) | _class_names(registered.vector_entry_point)):
            return profile
    return None


def _load(factory: Any) -> Callable[..., Driver]:
    if not isinstance(factory, str):
        return factory
    module, _, name = factory.partition(":")
    return getattr(importlib.import_module(module), name)


def make_scripted_driver(env: Any, noise: float = 0.0, speed_scale: float = 1.0,
                         seed: int | None = None) -> Driver:
    """A scripted driver for ``env``: ``driver(obs (B, D)) -> actions (B, A)``.

    For a single env ``obs`` may also be (D,) and the actions are then (A,).

    Args:
        env: an env whose profile names a scripted driver (the built-in ones): single
            (``gym.make``), native batched (``gym.make_vec``) or a ``SyncVectorEnv`` of
            single envs.
        noise: Gaussian action noise sigma (sloppy drives make negative demonstrations).
        speed_scale: target speed multiplier (Racing-v0: > 1 drives into corners too fast).
            RCCar-v0 runs at a constant speed set by the env, so anything but 1.0 is an error
            there: set ``speed=`` on the env instead.
        seed: seed of the noise.

    Raises:
        MixgailError: an env without a scripted driver, or an invalid argument.
    """
    if not (np.isfinite(noise) and noise >= 0):
        raise MixgailError(f"noise must be a finite number >= 0, got {noise!r}")
    if not (np.isfinite(speed_scale) and speed_scale > 0):
        raise MixgailError(f"speed_scale must be a finite number > 0, got {speed_scale!r}")
    bases = _base_envs(env)
    profile = driver_profile(bases[0])
    if profile is None:
        driven = ", ".join(p.env_id for p in profiles() if p.scripted_driver is not None)
        raise MixgailError(f"no scripted driver for {type(bases[0]).__name__}; scripted drivers "
                           f"drive {driven}")
    return _load(profile.scripted_driver)(env, noise=noise, speed_scale=speed_scale, seed=seed)
