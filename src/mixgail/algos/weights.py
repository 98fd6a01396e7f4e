"""Weight schedules: the weight of each reward term in the advantage, ``{term: weight}``.

The loop combines ``A = sum_k w_k A_k`` (Algorithm 1 line 4) with :meth:`weights`, in its
order (the order of the float32 sum), and calls :meth:`step` once after every policy step and
critic fit (line 5). ``eta`` is the schedule's scalar: logged every iteration, and for
gradient-affecting MixGAIL the weight of the negatives in the discriminator's loss (eq. 16).
"""

from __future__ import annotations

from typing import Any, Protocol

from mixgail.algos.eta import next_eta


class WeightSchedule(Protocol):
    """What the loop needs of a schedule (:class:`FixedWeights`, :class:`EtaWeights`)."""

    eta: float
    """The schedule's scalar (logged as ``eta``)."""
    prev_initial_values: dict[str, float] | None
    """Mean critic values at s0 after the previous step (the conditional rule's memory)."""

    @property
    def needs_initial_values(self) -> bool:
        """Whether :meth:`step` reads the critic heads' mean values at the initial states."""

    def weights(self) -> dict[str, float]:
        """``{term: weight}`` for this iteration's advantage, in the order of the sum."""

    def step(self, initial_values: dict[str, float] | None = None) -> dict[str, float]:
        """Advance once after the policy step and critic fit; flat ``eta/`` stats."""

    def state_dict(self) -> dict[str, Any]:
        """``eta`` and ``prev_initial_values`` (the checkpoint keys of the trainer)."""

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s keys."""


class FixedWeights:
    """Weights that never change (GAIL: ``{"gail": 1.0}``); eta is 0 and logged as such."""

    needs_initial_values = False

    def __init__(self, weights: dict[str, float]) -> None:
        self._weights = dict(weights)
        self.eta = 0.0
        self.prev_initial_values: dict[str, float] | None = None

    def weights(self) -> dict[str, float]:
        return dict(self._weights)

    def step(self, initial_values: dict[str, float] | None = None) -> dict[str, float]:
        return {}

    def state_dict(self) -> dict[str, Any]:
        return {"eta": self.eta, "prev_initial_values": None}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.eta = float(state["eta"])


class EtaWeights:
    """``{"gail": 1.0, term: eta}`` with eta on a schedule (MixGAIL, eq. 10), or ``{"gail": 1.0}``
    with ``term`` None (gradient-affecting MixGAIL: eta weighs the negatives in D's loss).

    Args:
        term: the reward term eta weighs (``cor``), or None.
        eta0: eta before the first policy step.
        schedule: constant | exponential | conditional (conditional needs ``term``).
        decay: epsilon of Algorithm 1.
    """

    def __init__(self, term: str | None, eta0: float, schedule: str, decay: float) -> None:
        if schedule == "conditional" and term is None:
            raise ValueError("the conditional eta schedule compares V_D with the weighted term's critic")
        self.term = term
        self.eta = float(eta0)
        self.schedule = schedule
        self.decay = decay
        self.prev_initial_values: dict[str, float] | None = None

    @property
    def needs_initial_values(self) -> bool:
        """Whether :meth:`step` needs the critic heads' mean values at the initial states s0."""
        return self.schedule == "conditional"

    def weights(self) -> dict[str, float]:
        return {"gail": 1.0} if self.term is None else {"gail": 1.0, self.term: self.eta}

    def step(self, initial_values: dict[str, float] | None = None) -> dict[str, float]:
        """Algorithm 1 line 5. ``initial_values``: ``{head: mean V_head(s0)}`` after this
        iteration's critic fit (conditional only). Returns ``eta/delta_v_<head>`` stats."""
        if not self.needs_initial_values:
            self.eta = next_eta(self.eta, self.schedule, self.decay)
            return {}
        assert initial_values is not None and self.term is not None
        # Eqs. 12-13: dV_D = V_D^{pi'}(s0) - V_D^{pi}(s0), dV_C the same for the weighted term;
        # the first iteration has no pi to compare with, so eta stays.
        previous, self.prev_initial_values = self.prev_initial_values, initial_values
        if previous is None:
            return {}
        dv_gail = initial_values["gail"] - previous["gail"]
        dv_term = initial_values[self.term] - previous[self.term]
        self.eta = next_eta(self.eta, self.schedule, self.decay, dv_gail, dv_term)
        return {"eta/delta_v_gail": dv_gail, f"eta/delta_v_{self.term}": dv_term}

    def state_dict(self) -> dict[str, Any]:
        return {"eta": self.eta, "prev_initial_values": self.prev_initial_values}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.eta = float(state["eta"])
        self.prev_initial_values = state["prev_initial_values"]
