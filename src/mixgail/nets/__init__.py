"""Networks: MLP, running observation normaliser, Gaussian actor, multi-head critic, policy."""

from mixgail.nets.actor import GaussianActor
from mixgail.nets.critic import MultiHeadCritic
from mixgail.nets.mlp import mlp
from mixgail.nets.normalizer import ReturnScaler, RunningNormalizer
from mixgail.nets.policy import ActionScaler, Policy

__all__ = [
    "ActionScaler", "GaussianActor", "MultiHeadCritic", "Policy", "ReturnScaler", "RunningNormalizer", "mlp",
]
