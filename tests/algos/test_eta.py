"""Each eta schedule's rule (Section IV, eqs. 12-13)."""

from __future__ import annotations

import pytest

from mixgail.algos.eta import next_eta, validate_eta
from mixgail.errors import MixgailError


def test_constant() -> None:
    assert next_eta(0.7, "constant", 0.5) == 0.7


def test_exponential_decays_every_step() -> None:
    eta = 1.0
    for _ in range(3):
        eta = next_eta(eta, "exponential", 0.9)
    assert eta == pytest.approx(0.729)


def test_conditional_decays_only_when_gail_value_grew_more() -> None:
    assert next_eta(1.0, "conditional", 0.5, delta_v_gail=0.3, delta_v_cor=0.1) == 0.5
    assert next_eta(1.0, "conditional", 0.5, delta_v_gail=0.1, delta_v_cor=0.3) == 1.0
    assert next_eta(1.0, "conditional", 0.5, delta_v_gail=0.2, delta_v_cor=0.2) == 1.0
    with pytest.raises(ValueError):
        next_eta(1.0, "conditional", 0.5)


@pytest.mark.parametrize("eta0, schedule, decay", [(-0.1, "constant", 0.9), (1.0, "sometimes", 0.9), (1.0, "exponential", 0.0), (1.0, "exponential", 1.5)])
def test_invalid(eta0: float, schedule: str, decay: float) -> None:
    with pytest.raises(MixgailError):
        validate_eta(eta0, schedule, decay)
