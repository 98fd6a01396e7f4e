import gymnasium as gym
import numpy as np
import pytest

from mixgail.envs.make import make_vec_env, resolve_env_id
from mixgail.errors import MixgailError


def test_gymnasium_env_gets_sync_same_step_autoreset():
    env = make_vec_env("Pendulum-v1", 2, seed=3)
    assert isinstance(env, gym.vector.SyncVectorEnv)
    assert env.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    env.close()


def test_mixgail_env_uses_its_native_batch_implementation():
    env = make_vec_env("RCCar-v0", 3)
    assert not isinstance(env, gym.vector.SyncVectorEnv)
    assert env.num_envs == 3
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3,) + env.single_observation_space.shape
    env.close()


def test_unknown_env_lists_the_mixgail_envs():
    with pytest.raises(MixgailError, match="mixgail/RCCar-v0"):
        make_vec_env("NoSuchEnv-v9", 1)
    assert resolve_env_id("RCCar-v0") == "mixgail/RCCar-v0"


def test_discrete_actions_are_rejected():
    with pytest.raises(MixgailError, match="Box"):
        make_vec_env("CartPole-v1", 1)
    with pytest.raises(MixgailError, match="num_envs"):
        make_vec_env("Pendulum-v1", 0)


def test_seeding_matches_single_envs():
    env = make_vec_env("Pendulum-v1", 2)
    obs, _ = env.reset(seed=10)
    single = gym.make("Pendulum-v1")
    np.testing.assert_allclose(obs[1], single.reset(seed=11)[0])
