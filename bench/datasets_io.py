"""Time to write and load a 50k-pair demonstration dataset (Minari directory vs flat HDF5).

Figures decide the storage format (docs/datasets.md). Synthetic data with TORCS-like shapes
(29 observations, 3 actions) in episodes of 500 steps; each figure is the best of a few
repeats. Prints a table and writes bench/results/datasets_io.json.

    python bench/datasets_io.py [--pairs 50000] [--episode-len 500 50] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from mixgail.data.demonstrations import Demonstrations, EpisodeInfo, load_demonstrations, save_demonstrations


def synthetic(pairs: int, episode_len: int, obs_dim: int = 29, act_dim: int = 3) -> Demonstrations:
    rng = np.random.default_rng(0)
    episodes = -(-pairs // episode_len)
    traj = rng.standard_normal((episodes, episode_len + 1, obs_dim)).astype(np.float32)
    obs = traj[:, :-1].reshape(-1, obs_dim)[:pairs]
    next_obs = traj[:, 1:].reshape(-1, obs_dim)[:pairs]
    episode_id = np.repeat(np.arange(episodes), episode_len)[:pairs]
    truncated = np.zeros(pairs, bool)
    truncated[np.append(np.flatnonzero(np.diff(episode_id)), pairs - 1)] = True
    last = pairs - (episodes - 1) * episode_len
    infos = tuple(
        EpisodeInfo("expert", float(rng.normal()), episode_len, False, "synthetic", 0,
                    cut=(e == episodes - 1 and last < episode_len))
        for e in range(episodes)
    )
    return Demonstrations(
        obs=obs, actions=rng.uniform(-1, 1, (pairs, act_dim)).astype(np.float32), next_obs=next_obs,
        rewards=rng.standard_normal(pairs).astype(np.float32), terminated=np.zeros(pairs, bool),
        truncated=truncated, episode_id=episode_id, episodes=infos, env_id="mixgail/Racing-v0", label="expert",
    )  # fmt: skip


def best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=50_000)
    parser.add_argument("--episode-len", type=int, nargs="+", default=[500, 50])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    results = [measure(args.pairs, length, args.repeats) for length in args.episode_len]
    out = Path(__file__).parent / "results" / "datasets_io.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"runs": results}, indent=2) + "\n")


def measure(pairs: int, episode_len: int, repeats: int) -> dict[str, float]:
    """Write/load timings and sizes of one dataset; printed as it goes."""
    demos = synthetic(pairs, episode_len)
    root = Path(tempfile.mkdtemp())
    try:
        target = root / "minari"
        write_minari = best(lambda: save_demonstrations(demos, target, force=True), repeats)
        load_minari = best(lambda: load_demonstrations(target), repeats)
        size_minari = sum(p.stat().st_size for p in target.rglob("*") if p.is_file())

        import minari

        load_minari_lib = best(lambda: list(minari.MinariDataset(target).iterate_episodes()), repeats)

        flat = root / "flat.h5"

        def write_flat() -> None:
            with h5py.File(flat, "w") as handle:
                for name in ("obs", "actions", "next_obs", "rewards", "terminated", "truncated", "episode_id"):
                    handle[name] = getattr(demos, name)

        def load_flat() -> None:
            with h5py.File(flat, "r") as handle:
                _ = {name: handle[name][()] for name in handle}

        write_h5 = best(write_flat, repeats)
        load_h5 = best(load_flat, repeats)
        size_h5 = flat.stat().st_size
    finally:
        shutil.rmtree(root, ignore_errors=True)
    results = {
        "pairs": pairs,
        "episodes": demos.num_episodes,
        "obs_dim": demos.obs_shape[0],
        "act_dim": demos.action_shape[0],
        "minari_write_s": write_minari,
        "minari_load_validated_s": load_minari,
        "minari_load_with_minari_api_s": load_minari_lib,
        "minari_size_mb": size_minari / 1e6,
        "flat_hdf5_write_s": write_h5,
        "flat_hdf5_load_s": load_h5,
        "flat_hdf5_size_mb": size_h5 / 1e6,
    }
    for key, value in results.items():
        print(f"{key:32s} {value:.4g}" if isinstance(value, float) else f"{key:32s} {value}")
    print()
    return results


if __name__ == "__main__":
    main()
