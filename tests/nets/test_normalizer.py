import numpy as np
import torch

from mixgail.nets.normalizer import ReturnScaler, RunningNormalizer


def test_running_stats_match_numpy_over_batches():
    rng = np.random.default_rng(0)
    norm = RunningNormalizer(3)
    chunks = [rng.normal(loc=[1.0, -2.0, 5.0], scale=[0.5, 3.0, 10.0], size=(n, 3))
              for n in (1, 7, 100, 33)]
    for chunk in chunks:
        norm.update(chunk)
    data = np.concatenate(chunks)
    np.testing.assert_allclose(norm.mean.numpy(), data.mean(0), rtol=1e-10)
    np.testing.assert_allclose(norm.var.numpy(), data.var(0), rtol=1e-10)
    assert norm.count.item() == len(data)
    out = norm(torch.from_numpy(data.astype(np.float32)))
    expected = (data - data.mean(0)) / np.sqrt(data.var(0) + 1e-8)
    np.testing.assert_allclose(out.numpy(), expected, atol=1e-4)
    assert out.dtype == torch.float32


def test_identity_before_update_and_clip():
    norm = RunningNormalizer(2, clip=3.0)
    x = torch.tensor([[0.5, -1.0], [100.0, -100.0]])
    np.testing.assert_allclose(norm(x).numpy(), [[0.5, -1.0], [3.0, -3.0]], atol=1e-6)


def test_frozen_stops_updates_and_is_saved():
    norm = RunningNormalizer(2)
    norm.update(np.ones((4, 2)))
    norm.frozen = True
    norm.update(np.full((4, 2), 50.0))
    assert norm.count.item() == 4
    assert norm.mean.tolist() == [1.0, 1.0]
    other = RunningNormalizer(2)
    other.load_state_dict(norm.state_dict())
    assert other.frozen and other.count.item() == 4


def test_return_scaler_divides_by_return_std():
    scaler = ReturnScaler(num_envs=1, gamma=1.0)
    rewards = np.array([[1.0], [1.0], [1.0], [1.0]])
    ended = np.array([[False], [True], [False], [False]])
    out = scaler.scale(rewards, ended, np.zeros_like(ended))
    # running returns seen: 1, 2 | 1, 2 -> population std 0.5
    np.testing.assert_allclose(out, rewards / 0.5, rtol=1e-6)
    # the unfinished episode's running return carries over to the next call
    assert scaler.running_return.item() == 2.0
