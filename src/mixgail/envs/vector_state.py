"""Snapshots of a batched env's full state, for checkpoints that resume bit-for-bit.

A native batched env keeps its whole state in a few numpy buffers plus one
``numpy.random.Generator`` per sub-env. :func:`snapshot` turns those into checkpoint-safe
values (tensors and a JSON string: loadable with ``torch.load(weights_only=True)``), and
:func:`restore` writes them back in place, checking every shape so that a snapshot from
another env configuration is refused.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from mixgail.errors import MixgailError


def snapshot(buffers: Mapping[str, np.ndarray], rngs: list[np.random.Generator] | None) -> dict[str, Any]:
    """``{"buffers": {name: tensor}, "rngs": JSON of the generators' states}`` (copies)."""
    return {
        "buffers": {name: torch.from_numpy(np.array(buf, copy=True)) for name, buf in buffers.items()},
        # Generator states hold 128-bit integers: JSON keeps them exact.
        "rngs": json.dumps(None if rngs is None else [g.bit_generator.state for g in rngs]),
    }


def restore(state: Mapping[str, Any], buffers: Mapping[str, np.ndarray]) -> list[np.random.Generator] | None:
    """Copy a :func:`snapshot` into ``buffers`` (in place); returns the rebuilt generators."""
    saved = state["buffers"]
    if set(saved) != set(buffers):
        raise MixgailError(f"env snapshot holds {sorted(saved)}, this env has {sorted(buffers)}")
    for name, buf in buffers.items():
        value = saved[name].numpy()
        if value.shape != buf.shape or value.dtype != buf.dtype:
            raise MixgailError(
                f"env snapshot {name!r} has shape {value.shape} {value.dtype}, this env {buf.shape} {buf.dtype}"
            )
        buf[...] = value
    states = json.loads(state["rngs"])
    if states is None:
        return None
    rngs = []
    for s in states:
        gen = np.random.Generator(getattr(np.random, s["bit_generator"])())
        gen.bit_generator.state = s
        rngs.append(gen)
    return rngs


def sub_env_generators(
    num_envs: int, seed: int | Sequence[int | None] | None, current: list[np.random.Generator] | None
) -> list[np.random.Generator]:
    """The per-sub-env Generators after ``reset(seed=...)``, as Gymnasium's vector envs seed.

    ``seed`` an int: sub-env i gets ``seed + i``; a sequence: one seed (or None: keep that
    sub-env's generator) per sub-env; None: keep ``current``, or fresh entropy on the first
    reset.
    """
    from gymnasium.utils import seeding

    if seed is None:
        return current if current is not None else [seeding.np_random(None)[0] for _ in range(num_envs)]
    if isinstance(seed, (int, np.integer)):
        seeds: list[int | None] = [int(seed) + i for i in range(num_envs)]
    else:
        seeds = list(seed)
        if len(seeds) != num_envs:
            raise ValueError(f"reset(seed=...) needs {num_envs} seeds, got {len(seeds)}")
    return [
        seeding.np_random(s)[0] if s is not None or current is None else current[i]
        for i, s in enumerate(seeds)
    ]


class Snapshots:
    """``get_state`` / ``set_state`` for a native batched env that lists its buffers.

    The env class provides ``_buffers() -> {name: array}`` (every array that holds state),
    ``num_envs`` and ``_rngs`` (its per-sub-env generators, None before the first reset).
    """

    num_envs: int
    _rngs: list[np.random.Generator] | None

    def _buffers(self) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def get_state(self) -> dict[str, Any]:
        """The full simulation state and every sub-env's RNG (checkpoint-safe values)."""
        return snapshot(self._buffers(), self._rngs)

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`get_state`'s snapshot: stepping then continues exactly as before."""
        rngs = restore(state, self._buffers())
        if rngs is not None and len(rngs) != self.num_envs:
            raise MixgailError(f"env snapshot has {len(rngs)} sub-envs, this env {self.num_envs}")
        self._rngs = rngs
