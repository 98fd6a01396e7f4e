import gymnasium as gym
import pytest

from mixgail.errors import MixgailError
from mixgail.evaluation import evaluate
from mixgail.nets.policy import Policy


def test_evaluate_runs_exactly_the_requested_episodes_deterministically():
    space = gym.make("Pendulum-v1")
    policy = Policy.for_env("Pendulum-v1", space.observation_space, space.action_space)
    policy.normalizer.update([[0.0, 0.0, 1.0], [1.0, 1.0, -1.0]])
    count = policy.normalizer.count.item()
    a = evaluate("Pendulum-v1", policy, episodes=5, seed=3, num_envs=2)
    b = evaluate("Pendulum-v1", policy, episodes=5, seed=3, num_envs=2)
    assert a["episodes"] == 5 and len(a["returns"]) == 5 and a["lengths"] == [200] * 5
    assert a["returns"] == b["returns"]  # deterministic actions, same seeds
    assert policy.normalizer.count.item() == count  # frozen during evaluation
    with pytest.raises(MixgailError):
        evaluate("Pendulum-v1", policy, episodes=0, seed=0)
