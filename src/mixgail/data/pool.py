"""Unlabelled pools: expert and negative episodes mixed into one dataset (issue 30).

Baselines that learn from unlabelled data (SafeDICE and DWBC: an unlabelled pool plus
non-preferred data; 2IWIL and IC-GAIL: demonstrations with a per-pair confidence) need a pool
whose episodes come from several sources. :func:`mix_demonstrations` makes one from labelled
sets of one env: their episodes, whole and in a seeded random order (so that an episode's
position says nothing about where it came from), in a dataset labelled ``unlabelled``. Each
episode keeps its ground-truth label (:attr:`EpisodeInfo.label`, written to its HDF5
attributes as for any dataset) for evaluation and analysis; a method that must not see it
takes ``pool.without_labels()``.

The pool gets the expert set's score reference, so a run on the pool (and negative data)
scores on the same scale as every other run on the env. ``confidence="labels"`` gives every
pair the confidence its ground truth implies (1 for expert, 0 for negative pairs): the fully
labelled case of 2IWIL / IC-GAIL, from which a baseline draws its labelled fraction.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mixgail.data.demonstrations import LABELS, UNLABELLED, Demonstrations
from mixgail.data.score_reference import ScoreReference
from mixgail.errors import MixgailError

CONFIDENCE_CHOICES = ("keep", "labels")
"""How a pool's confidence is made: ``keep`` the sets' own (all of them have one, or none
does: then the pool has none), or from the ground-truth ``labels`` (expert 1, negative 0)."""


def mix_demonstrations(
    sets: Sequence[Demonstrations],
    seed: int,
    paths: Sequence[str] | None = None,
    confidence: str = "keep",
) -> Demonstrations:
    """One ``unlabelled`` pool of every episode of ``sets``, in an order shuffled with ``seed``.

    Args:
        sets: labelled datasets ("expert" / "negative") of one env (same env id, env kwargs and
            shapes); at least one.
        seed: seeds the episode order (``numpy.random.default_rng(seed).permutation``).
        paths: where each set was read from, recorded in ``mixed_from`` (default: "set <i>").
        confidence: one of :data:`CONFIDENCE_CHOICES`.

    Returns:
        The pool: its episodes keep their labels, sources, seeds and returns; its score
        reference is the expert sets' (None when none has one); ``mixed_from`` records the seed
        and the sets.

    Raises:
        MixgailError: (one line) no sets, an unlabelled set, sets from different envs or
            shapes, expert sets with different score references, confidence given by some sets
            only, or an unknown ``confidence``.
    """
    from mixgail.envs.make import canonical_env_id

    if not sets:
        raise MixgailError("mix: no datasets given")
    names = list(paths) if paths is not None else [f"set {i}" for i in range(len(sets))]
    if len(names) != len(sets):
        raise MixgailError(f"mix: {len(names)} paths for {len(sets)} datasets")
    if confidence not in CONFIDENCE_CHOICES:
        raise MixgailError(f"mix: --confidence must be one of {', '.join(CONFIDENCE_CHOICES)}, got {confidence!r}")
    first = sets[0]
    for name, demos in zip(names, sets, strict=True):
        if demos.label not in LABELS:
            raise MixgailError(f"mix: {name} is labelled {demos.label!r}; a pool is mixed from {' and '.join(LABELS)} sets")
        if canonical_env_id(demos.env_id) != canonical_env_id(first.env_id):
            raise MixgailError(f"mix: {name} holds {demos.env_id} data, {names[0]} {first.env_id}")
        if demos.env_kwargs != first.env_kwargs:
            raise MixgailError(f"mix: {name} comes from an env made with {demos.env_kwargs}, {names[0]} with {first.env_kwargs}")
        if (demos.obs_shape, demos.action_shape) != (first.obs_shape, first.action_shape):
            raise MixgailError(
                f"mix: {name} has observations/actions of shape {demos.obs_shape}/{demos.action_shape}, "
                f"{names[0]} {first.obs_shape}/{first.action_shape}"
            )
    with_confidence = [d.confidence is not None for d in sets]
    if confidence == "keep" and any(with_confidence) and not all(with_confidence):
        missing = names[with_confidence.index(False)]
        raise MixgailError(f"mix: {missing} has no per-pair confidence and other sets do (--confidence labels "
                           "gives every pair its label's)")  # fmt: skip
    reference = _pool_reference(sets, names)

    # Every episode of every set, as (set, episode) in the shuffled order.
    order = [(s, e) for s, demos in enumerate(sets) for e in range(demos.num_episodes)]
    order = [order[i] for i in np.random.default_rng(int(seed)).permutation(len(order))]
    slices = [[demos.episode_slice(e) for e in range(demos.num_episodes)] for demos in sets]
    keys = sorted({k for demos in sets for k in demos.infos})
    columns: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "actions", "next_obs", "rewards", "terminated",
                                                           "truncated", "episode_id", "confidence")}  # fmt: skip
    infos: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    reset_infos: dict[str, list[float]] = {k: [] for k in keys}
    episodes = []
    for new_index, (s, e) in enumerate(order):
        demos, part = sets[s], slices[s][e]
        episode = demos.episodes[e]
        episodes.append(episode)
        for name in ("obs", "actions", "next_obs", "rewards", "terminated", "truncated"):
            columns[name].append(getattr(demos, name)[part])
        size = part.stop - part.start
        columns["episode_id"].append(np.full(size, new_index, dtype=np.int64))
        if confidence == "labels":
            columns["confidence"].append(np.full(size, 1.0 if episode.label == "expert" else 0.0, np.float32))
        elif demos.confidence is not None:
            columns["confidence"].append(demos.confidence[part])
        for key in keys:
            infos[key].append(demos.infos[key][part] if key in demos.infos else np.full(size, np.nan))
            reset_infos[key].append(float(demos.reset_infos[key][e]) if key in demos.reset_infos else np.nan)

    import mixgail

    flat = {k: np.concatenate(v) for k, v in columns.items() if v}
    return Demonstrations(
        **{k: flat[k] for k in ("obs", "actions", "next_obs", "rewards", "terminated", "truncated", "episode_id")},
        episodes=tuple(episodes),
        env_id=first.env_id,
        label=UNLABELLED,
        env_kwargs=dict(first.env_kwargs),
        created_by=f"mixgail {mixgail.__version__}",
        score_reference=reference,
        infos={k: np.concatenate(v) for k, v in infos.items()},
        reset_infos={k: np.array(v, dtype=np.float64) for k, v in reset_infos.items()},
        observation_space=next((d.observation_space for d in sets if d.observation_space is not None), None),
        action_space=next((d.action_space for d in sets if d.action_space is not None), None),
        confidence=flat.get("confidence"),
        mixed_from={
            "seed": int(seed),
            "confidence": confidence,
            "sets": [
                {"path": str(name), "label": d.label, "pairs": d.num_pairs, "episodes": d.num_episodes}
                for name, d in zip(names, sets, strict=True)
            ],
        },
    )


def _pool_reference(sets: Sequence[Demonstrations], names: Sequence[str]) -> ScoreReference | None:
    """The expert sets' score reference (they must agree); None when no expert set has one."""
    found = [(name, d.score_reference) for name, d in zip(names, sets, strict=True)
             if d.label == "expert" and d.score_reference is not None]  # fmt: skip
    for name, ref in found[1:]:
        if ref.to_dict() != found[0][1].to_dict():
            raise MixgailError(f"mix: the expert sets {found[0][0]} and {name} have different score references; "
                               "mix expert sets of one expert")  # fmt: skip
    return found[0][1] if found else None
