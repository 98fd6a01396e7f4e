"""Schedules for eta, the weight of the constraint reward (MixGAIL, Section IV).

Each rule maps the current eta (and, for ``conditional``, the value changes of eqs. 12-13) to
the eta of the next iteration. The trainer applies it once after every policy step.
"""

from __future__ import annotations

import math

from mixgail.errors import MixgailError

ETA_SCHEDULES = ("constant", "exponential", "conditional")


def validate_eta(eta0: float, schedule: str, decay: float) -> None:
    """Raise MixgailError for an eta < 0, a decay outside (0, 1] or an unknown schedule."""
    if not (math.isfinite(eta0) and eta0 >= 0):
        raise MixgailError(f"eta0 must be a finite number >= 0, got {eta0!r}")
    if schedule not in ETA_SCHEDULES:
        raise MixgailError(f"unknown eta schedule {schedule!r}; known: {', '.join(ETA_SCHEDULES)}")
    if not (0 < decay <= 1):
        raise MixgailError(f"eta decay must be in (0, 1], got {decay!r}")


def next_eta(
    eta: float,
    schedule: str,
    decay: float,
    delta_v_gail: float | None = None,
    delta_v_cor: float | None = None,
) -> float:
    """eta after one policy step.

    - ``constant``: eta unchanged (Table I "MG (const)").
    - ``exponential``: eta <- decay * eta (RC car experiment; the epsilon of Algorithm 1).
    - ``conditional``: eta <- decay * eta only when dV_D > dV_C, with
      dV_D = V_D^{pi'}(s0) - V_D^{pi}(s0) and dV_C = V_C^{pi'}(s0) - V_C^{pi}(s0) over
      initial states (eqs. 12-13; Algorithm 1 line 5): the discriminator's reward has become
      the more informative one, so CoR's share shrinks.
    """
    if schedule == "constant":
        return eta
    if schedule == "exponential":
        return decay * eta
    if schedule == "conditional":
        if delta_v_gail is None or delta_v_cor is None:
            raise ValueError("the conditional eta schedule needs delta_v_gail and delta_v_cor")
        return decay * eta if delta_v_gail > delta_v_cor else eta
    raise MixgailError(f"unknown eta schedule {schedule!r}; known: {', '.join(ETA_SCHEDULES)}")
