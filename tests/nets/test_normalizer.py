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


def _uncached(norm: RunningNormalizer, x: torch.Tensor) -> torch.Tensor:
    """The normalisation written out, without the moments cache."""
    mean = norm.mean.to(x.dtype)
    std = torch.sqrt(norm.var + norm.eps).to(x.dtype)
    return torch.clamp((x - mean) / std, -norm.clip, norm.clip)


def test_cached_moments_follow_every_change_of_the_statistics():
    """The float32 moments are cached between changes; every way of changing the statistics
    (update, load_state_dict, an in-place edit, a reassigned buffer, eps, dtype) is seen, and
    the output is bit for bit the uncached one."""
    rng = np.random.default_rng(3)
    norm = RunningNormalizer(4)
    x = torch.from_numpy(rng.normal(size=(6, 4)).astype(np.float32))

    def check() -> None:
        for dtype in (torch.float32, torch.float64):
            with torch.inference_mode():
                assert torch.equal(norm(x.to(dtype)), _uncached(norm, x.to(dtype)))
            assert torch.equal(norm(x.to(dtype)), _uncached(norm, x.to(dtype)))

    check()
    norm.update(rng.normal(2.0, 3.0, size=(50, 4)))
    check()
    other = RunningNormalizer(4)
    other.update(rng.normal(-1.0, 0.5, size=(20, 4)))
    norm.load_state_dict(other.state_dict())
    check()
    with torch.no_grad():
        norm.mean.add_(1.5)
        norm.var.mul_(4.0)
    check()
    norm.mean = torch.full((4,), 7.0, dtype=torch.float64)
    check()
    norm.eps = 0.25
    check()


def test_cached_moments_enter_autograd():
    """Moments first cached under inference mode still serve a graph that needs gradients."""
    norm = RunningNormalizer(2)
    norm.update(np.array([[1.0, 2.0], [3.0, 5.0]]))
    with torch.inference_mode():
        norm(torch.zeros(1, 2))
    x = torch.ones(3, 2, requires_grad=True)
    norm(x).sum().backward()
    np.testing.assert_allclose(x.grad.numpy(), np.broadcast_to(1.0 / np.sqrt(norm.var.numpy() + norm.eps), (3, 2)),
                               rtol=1e-6)
