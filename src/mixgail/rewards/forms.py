"""The names a config chooses its rewards by: CoR's forms and methods, GAIL's reward forms,
the targets of the discriminator's gradient penalty.

:mod:`mixgail.rewards.constraint` and :mod:`mixgail.rewards.gail` import torch (and numba),
which takes seconds; :class:`~mixgail.trainers.config.AdversarialConfig` checks its values
against these names, and the CLI's ``--help`` builds on that config, so they live here, and
both modules import them from here.
"""

from __future__ import annotations

COR_FORMS = ("kernel-ratio", "pairwise", "nearest")
"""CoR's forms (``AdversarialConfig.cor_form``; :mod:`mixgail.rewards.constraint`)."""
COR_METHODS = ("exact", "knn", "auto")
"""How CoR is computed (``AdversarialConfig.cor_method``; :mod:`mixgail.rewards.constraint`)."""

REWARD_FORMS = ("-logD", "log(1-D)", "logit", "env")
"""Reward forms: ``-logD`` (paper eq. 10, default; always positive, so with crash
terminations it pays a survival bonus, see docs), ``log(1-D)`` (always negative: pays for
ending episodes early), ``logit`` (-l = log(1-D) - log D, unbiased in sign), and ``env``:
the env's true reward in place of D's, a check of the RL machinery that users of GAIL
libraries are told to make first (never an imitation method: it reads the true reward)."""

GRAD_PENALTY_TARGETS = ("r1", "wgan-gp")
"""Where the discriminator's gradient penalty is taken and what norm it pulls the gradient to
(``AdversarialConfig.disc_grad_penalty_target``; :mod:`mixgail.algos.disc_stabilisers`): ``r1``
(zero-centred, on expert samples) | ``wgan-gp`` (one-centred, on expert-policy interpolates, as
DAC uses it)."""
