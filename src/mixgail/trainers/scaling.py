"""The score scale of a run: the expert dataset's score reference, for the run's protocol.

Scaled performance is ``(R - R_random) / (R_expert - R_random)`` on every env
(docs/evaluation.md). The reference normally comes with the expert dataset
(:mod:`mixgail.data.score_reference`); it is measured here instead when the dataset has none
(made before references existed) or was measured on other evaluation episodes (a run with its
own ``--eval-episodes``), provided the dataset's source can be re-run.
"""

from __future__ import annotations

from typing import Any

from mixgail.data.demonstrations import Demonstrations
from mixgail.data.score_reference import ScoreReference, source_from_record
from mixgail.errors import MixgailError
from mixgail.evaluation import EvalProtocol, measure_score_reference


def score_reference_for_run(
    expert: Demonstrations, protocol: EvalProtocol, env_kwargs: dict[str, Any] | None = None, where: str = ""
) -> ScoreReference:
    """The reference a run on ``expert`` scores against, measured on ``protocol.seeds``.

    Raises:
        MixgailError: the dataset has no usable reference and its source cannot be re-run
            (the message says how to add one).
    """
    name = where or "the expert dataset"
    stored = expert.score_reference
    subset = stored.restricted(protocol.seeds) if stored is not None else None
    if subset is not None:  # the stored episodes, or some of them (a run with fewer --eval-episodes)
        subset.check_usable(name)
        return subset
    sources = expert.sources
    source = source_from_record(sources[0]) if len(sources) == 1 else None
    if source is None:
        if stored is not None:
            raise MixgailError(
                f"{name}: its score reference was measured on {stored.episodes} evaluation episodes, this run "
                f"evaluates {protocol.episodes}, and its source cannot be re-run; use --eval-episodes {stored.episodes}"
            )
        raise MixgailError(
            f"{name} has no score reference and its source ({', '.join(sources)}) cannot be re-run; "
            f"add one with: mixgail datasets add-reference {where or 'PATH'} --policy scripted|CHECKPOINT"
        )
    reference = measure_score_reference(expert.env_id, source, protocol.seeds, env_kwargs or expert.env_kwargs)
    reference.check_usable(name)
    return reference
