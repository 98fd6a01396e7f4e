"""Trust region policy optimisation (Schulman et al., 2015) for a Gaussian actor.

The step, as in spinningup's TRPO:

1. g = grad of the surrogate L(theta) = E[ratio * A] + entropy_coef * E[H] at theta_old;
2. x ~= F^-1 g by conjugate gradient, F the Fisher matrix (Hessian of the mean KL), damped;
3. the maximal step along x that keeps the quadratic KL model at the bound:
   beta = sqrt(2 * max_kl / x^T F x), full step = beta * x;
4. backtracking line search on theta_old + coef^j * full step, j = 0, 1, ...: accept the first
   trial whose surrogate improves (gain > 0) and whose exact mean KL <= max_kl; if none does,
   restore theta_old.

Only the actor's parameters move, selected by module (``actor.parameters()``).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn
from torch.nn.utils import parameters_to_vector

from mixgail.algos.configs import TRPOConfig
from mixgail.nets.actor import GaussianActor


def _assign(params: list[nn.Parameter], flat: torch.Tensor) -> None:
    """Write a flat vector into the parameters *in place*.

    (torch's ``vector_to_parameters`` rebinds each ``param.data`` to a slice of the vector,
    which moves the weights to unaligned memory; MKL's rounding can then differ from a run
    whose weights were loaded from a checkpoint, and resumed runs would drift.)
    """
    offset = 0
    with torch.no_grad():
        for p in params:
            n = p.numel()
            p.copy_(flat[offset : offset + n].view_as(p))
            offset += n


def conjugate_gradient(
    Avp: Callable[[torch.Tensor], torch.Tensor],
    b: torch.Tensor,
    iters: int = 10,
    residual_tol: float = 1e-10,
) -> torch.Tensor:
    """Approximately solve A x = b for symmetric positive-definite A given only x -> A x.

    Args:
        Avp: matrix-vector product with A, (n,) -> (n,).
        b: right-hand side (n,).
        iters: at most this many iterations (exact after n for an exact SPD A).
        residual_tol: stop when the squared residual norm falls below it.
    """
    x = torch.zeros_like(b)
    r = b.clone()  # residual b - A x, with x = 0
    p = r.clone()
    rr = torch.dot(r, r)
    for _ in range(iters):
        if rr < residual_tol:
            break
        Ap = Avp(p)
        alpha = rr / torch.dot(p, Ap)
        x += alpha * p
        r -= alpha * Ap
        rr_new = torch.dot(r, r)
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x


def _gaussian_kl(
    old_mean: torch.Tensor, old_log_std: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor
) -> torch.Tensor:
    """Mean over the batch of KL(N_old || N_new), summed over action dims: a scalar."""
    var_ratio = torch.exp(2.0 * (old_log_std - log_std))
    kl = log_std - old_log_std + 0.5 * (var_ratio + ((old_mean - mean) / log_std.exp()).square()) - 0.5
    return kl.sum(dim=-1).mean()


def _accept(surrogate_gain: float, kl: float, max_kl: float) -> bool:
    """Line-search acceptance: the surrogate improves and the exact KL is within the bound."""
    return surrogate_gain > 0.0 and kl <= max_kl


def trpo_step(
    actor: GaussianActor,
    obs_norm: torch.Tensor,
    actions: torch.Tensor,
    advantages: torch.Tensor,
    old_log_prob: torch.Tensor,
    config: TRPOConfig,
) -> dict[str, float]:
    """One TRPO policy step on a batch; updates ``actor`` in place (or leaves it unchanged).

    Args:
        actor: the Gaussian actor.
        obs_norm: (N, D) normalised observations.
        actions: (N, A) actor-space actions (unclipped samples).
        advantages: (N,) advantages (combined over reward terms by the caller).
        old_log_prob: (N,) log pi_old(actions | obs) under the current parameters and the
            current normaliser (recompute it after a normaliser update).
        config: :class:`TRPOConfig`.

    Returns:
        ``policy/kl`` (exact mean KL of the applied step; 0 if reverted),
        ``policy/surrogate_gain`` (applied; 0 if reverted), ``policy/expected_gain`` (first-order
        prediction g^T full_step), ``policy/backtracks`` (shrinks before acceptance, or the
        number of trials on failure), ``policy/accepted`` (1.0 / 0.0), ``policy/entropy`` (mean
        entropy after the step), ``policy/step_norm`` (norm of the applied parameter step).
    """
    params = [p for p in actor.parameters() if p.requires_grad]
    obs_norm = obs_norm.detach()
    actions = actions.detach()
    old_log_prob = old_log_prob.detach()
    adv = advantages.detach().to(obs_norm.dtype)
    if config.normalize_advantages and adv.numel() > 1:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)

    with torch.no_grad():
        old_mean = actor.mean_net(obs_norm)
        old_log_std = actor.log_std.detach().clone().expand_as(old_mean)

    def surrogate() -> torch.Tensor:
        dist = actor(obs_norm)
        ratio = torch.exp(dist.log_prob(actions).sum(-1) - old_log_prob)
        return (ratio * adv).mean() + config.entropy_coef * dist.entropy().sum(-1).mean()

    def mean_kl(obs: torch.Tensor, ref_mean: torch.Tensor, ref_log_std: torch.Tensor) -> torch.Tensor:
        mean = actor.mean_net(obs)
        return _gaussian_kl(ref_mean, ref_log_std, mean, actor.log_std.expand_as(mean))

    stride = max(1, round(1.0 / max(config.fisher_fraction, 1e-6)))
    # Contiguous copies: a strided view would be copied by the GEMM on every product, into
    # memory whose alignment varies, and MKL's rounding can depend on alignment.
    fisher_obs = obs_norm[::stride].contiguous()
    fisher_mean = old_mean[::stride].contiguous()
    fisher_log_std = old_log_std[::stride].contiguous()

    def fisher_vector_product(v: torch.Tensor) -> torch.Tensor:
        kl = mean_kl(fisher_obs, fisher_mean, fisher_log_std)
        grads = torch.autograd.grad(kl, params, create_graph=True)
        grad_v = torch.dot(torch.cat([g.reshape(-1) for g in grads]), v)
        hvp = torch.autograd.grad(grad_v, params)
        return torch.cat([h.reshape(-1) for h in hvp]) + config.damping * v

    surr_old = surrogate()
    grads = torch.autograd.grad(surr_old, params)
    g = torch.cat([gr.reshape(-1) for gr in grads]).detach()
    surr_old_value = float(surr_old.detach())
    theta_old = parameters_to_vector(params).detach().clone()

    def set_and_eval(step: torch.Tensor) -> tuple[float, float]:
        """Move to theta_old + step; return (surrogate gain, exact mean KL)."""
        _assign(params, theta_old + step)
        with torch.no_grad():
            gain = float(surrogate()) - surr_old_value
            kl = float(mean_kl(obs_norm, old_mean, old_log_std))
        return gain, kl

    stats = {"policy/expected_gain": 0.0, "policy/backtracks": 0.0}
    accepted = False
    applied_gain = applied_kl = step_norm = 0.0
    if torch.isfinite(g).all() and float(g.norm()) > 0.0:
        x = conjugate_gradient(fisher_vector_product, g, config.cg_iters)
        shs = float(torch.dot(x, fisher_vector_product(x)))
        if shs > 0.0 and torch.isfinite(x).all():
            full_step = (2.0 * config.max_kl / shs) ** 0.5 * x
            stats["policy/expected_gain"] = float(torch.dot(g, full_step))
            fraction = 1.0
            for j in range(config.backtrack_iters):
                gain, kl = set_and_eval(fraction * full_step)
                if _accept(gain, kl, config.max_kl):
                    accepted = True
                    applied_gain, applied_kl = gain, kl
                    step_norm = float((fraction * full_step).norm())
                    stats["policy/backtracks"] = float(j)
                    break
                fraction *= config.backtrack_coef
            else:
                stats["policy/backtracks"] = float(config.backtrack_iters)
    if not accepted:
        # Revert a failed line search (and any trial parameters it left behind).
        _assign(params, theta_old)

    with torch.no_grad():
        entropy = float(actor.entropy(obs_norm).mean())
    stats.update(
        {
            "policy/kl": applied_kl,
            "policy/surrogate_gain": applied_gain,
            "policy/accepted": 1.0 if accepted else 0.0,
            "policy/entropy": entropy,
            "policy/step_norm": step_norm,
        }
    )
    return stats

