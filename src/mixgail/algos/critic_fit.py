"""Fitting the critic heads to their returns by regression (Adam, minibatches, epochs).

TRPO setups fit critics with a first-order optimiser over a few epochs (not the natural
gradient); PPO fits them jointly inside :func:`mixgail.algos.ppo.ppo_update`.
"""

from __future__ import annotations

import torch

from mixgail.errors import MixgailError
from mixgail.nets.critic import MultiHeadCritic


def explained_variance(predictions: torch.Tensor, targets: torch.Tensor) -> float:
    """1 - Var(targets - predictions) / Var(targets); NaN if the targets are constant.

    1 is a perfect fit, 0 is no better than predicting the mean, negative is worse.
    """
    var_y = float(targets.var(unbiased=False))
    if var_y == 0.0:
        return float("nan")
    return 1.0 - float((targets - predictions).var(unbiased=False)) / var_y


def fit_critic(
    critic: MultiHeadCritic,
    obs_norm: torch.Tensor,
    returns: dict[str, torch.Tensor],
    optimizer: torch.optim.Optimizer,
    epochs: int,
    minibatch_size: int,
    generator: torch.Generator | None = None,
    max_grad_norm: float | None = None,
) -> dict[str, float]:
    """Regress every head ``name`` on ``returns[name]`` with MSE, in shuffled minibatches.

    Args:
        critic: the multi-head critic; every head must have a target.
        obs_norm: (N, D) normalised observations.
        returns: {head: (N,)} regression targets (e.g. GAE lambda-returns).
        optimizer: over the critic's parameters.
        epochs: passes over the batch.
        minibatch_size: rows per gradient step (the last minibatch may be smaller).
        generator: torch RNG for the shuffles (default: global).
        max_grad_norm: clip the gradient norm per step if given.

    Returns:
        ``critic/<name>/loss`` (MSE after fitting, full batch) and
        ``critic/<name>/explained_var`` (of the predictions *before* fitting, i.e. how well the
        critic predicted this fresh batch: the quality of the values the advantages used).
    """
    missing = set(critic.heads) - set(returns)
    if missing:
        raise MixgailError(f"fit_critic: no returns for critic heads {sorted(missing)}")
    if epochs < 0 or minibatch_size < 1:
        raise MixgailError("fit_critic needs epochs >= 0 and minibatch_size >= 1")
    obs_norm = obs_norm.detach()
    targets = {name: returns[name].detach().to(obs_norm.dtype) for name in critic.heads}
    n = obs_norm.shape[0]

    with torch.no_grad():
        before = critic(obs_norm)
    stats = {
        f"critic/{name}/explained_var": explained_variance(before[name], targets[name])
        for name in critic.heads
    }
    params = list(critic.parameters())
    for _ in range(epochs):
        perm = torch.randperm(n, generator=generator)
        for start in range(0, n, minibatch_size):
            idx = perm[start : start + minibatch_size]
            values = critic(obs_norm[idx])
            loss = sum(((values[k] - targets[k][idx]) ** 2).mean() for k in critic.heads)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()  # type: ignore[union-attr]
            if max_grad_norm is not None:
                torch.nn.utils.clip_grad_norm_(params, max_grad_norm)
            optimizer.step()
    with torch.no_grad():
        after = critic(obs_norm)
    for name in critic.heads:
        stats[f"critic/{name}/loss"] = float(((after[name] - targets[name]) ** 2).mean())
    return stats
