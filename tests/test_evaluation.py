import gymnasium as gym
import numpy as np
import pytest

from mixgail.errors import MixgailError
from mixgail.evaluation import (
    DEFAULT_EVAL_EPISODES,
    EVAL_SEED,
    EvalProtocol,
    eval_protocol,
    evaluate,
    random_driver,
    run_episodes,
)
from mixgail.nets.policy import Policy


def pendulum_policy():
    space = gym.make("Pendulum-v1")
    policy = Policy.for_env("Pendulum-v1", space.observation_space, space.action_space)
    policy.normalizer.update([[0.0, 0.0, 1.0], [1.0, 1.0, -1.0]])
    return policy


def test_evaluate_plays_one_episode_per_seed_deterministically():
    policy = pendulum_policy()
    count = policy.normalizer.count.item()
    seeds = [7, 8, 9, 10, 11]
    a = evaluate("Pendulum-v1", policy, seeds, max_batch=2)
    b = evaluate("Pendulum-v1", policy, seeds, max_batch=5)
    assert a["episodes"] == 5 and len(a["returns"]) == 5 and a["lengths"] == [200] * 5
    # The episodes are fixed by their seeds, not by how they are batched.
    assert a["returns"] == pytest.approx(b["returns"], rel=1e-6)
    assert policy.normalizer.count.item() == count  # frozen during evaluation
    # Episode i starts from reset(seed=seeds[i]): the same as a single env reset with it.
    env = gym.make("Pendulum-v1")
    obs, _ = env.reset(seed=9)
    total = 0.0
    for _ in range(200):
        obs, reward, *_ = env.step(policy.act(obs[None].astype(np.float32), deterministic=True)[0])
        total += reward
    assert a["returns"][2] == pytest.approx(total, rel=1e-5)


def test_the_protocol_does_not_depend_on_the_training_seed():
    p = eval_protocol("Pendulum-v1")
    assert p.episodes == DEFAULT_EVAL_EPISODES >= 10
    assert p.seeds == tuple(range(EVAL_SEED, EVAL_SEED + p.episodes))
    assert eval_protocol("RCCar-v0") == eval_protocol("mixgail/RCCar-v0")  # aliases, one protocol
    assert eval_protocol("Pendulum-v1", 12).seeds[:10] == p.seeds


def test_bad_protocols_are_refused():
    with pytest.raises(MixgailError, match="eval-episodes"):
        EvalProtocol("Pendulum-v1", 0)
    with pytest.raises(MixgailError, match="at least one"):
        run_episodes("Pendulum-v1", random_driver(), [])


def test_random_driver_is_reproducible():
    a = run_episodes("Pendulum-v1", random_driver(3), [1, 2])
    b = run_episodes("Pendulum-v1", random_driver(3), [1, 2])
    assert a["returns"] == b["returns"]
