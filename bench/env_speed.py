"""Simulator speed: batched env steps per second and single-env microseconds per step.

For each built-in env id (``mixgail/RCCar-v0``, and ``mixgail/Racing-v0`` once it can be
built), it measures

* **batched**: ``gymnasium.make_vec(id, num_envs=256, vectorization_mode="vector_entry_point")``
  stepped with uniformly random actions (so many episodes end in a wall and the same-step
  autoreset is part of the cost), env steps per second over the best of ``--repeats`` timed
  blocks; once with the serial kernels (the default) and once with numba threads
  (``MIXGAIL_NUMBA_PARALLEL=1``);
* **single**: the unwrapped env and the ``gymnasium.make`` env (with its wrappers), stepped
  with the same kind of actions and reset when an episode ends, microseconds per step.

Targets (issue 2): RCCar-v0 >= 200,000 batched steps/s and <= 30 us per single step;
Racing-v0 >= 100,000 and <= 50 us.

    python bench/env_speed.py [--envs mixgail/RCCar-v0 ...] [--num-envs 256] [--quick]

Writes bench/results/env_speed.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import mixgail  # noqa: F401  (registers the envs)

# env id -> (batched steps/s target, single-env us/step target)
TARGETS: dict[str, tuple[float, float]] = {
    "mixgail/RCCar-v0": (200_000.0, 30.0),
    "mixgail/Racing-v0": (100_000.0, 50.0),
}


def _random_actions(space: gym.spaces.Box, n: int, seed: int) -> np.ndarray:
    """(n, *space.shape) uniform actions within the space's bounds."""
    rng = np.random.default_rng(seed)
    low, high = np.broadcast_to(space.low, space.shape), np.broadcast_to(space.high, space.shape)
    return rng.uniform(low, high, size=(n, *space.shape)).astype(space.dtype)


def time_batched(env_id: str, num_envs: int, steps: int, repeats: int, parallel: bool) -> dict:
    os.environ["MIXGAIL_NUMBA_PARALLEL"] = "1" if parallel else "0"
    try:
        env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    finally:
        os.environ.pop("MIXGAIL_NUMBA_PARALLEL", None)
    actions = _random_actions(env.action_space, steps, seed=0)
    env.reset(seed=0)
    for a in actions[:20]:  # JIT compilation and caches out of the timing
        env.step(a)
    best, ends = np.inf, 0
    for _ in range(repeats):
        start = time.perf_counter()
        for a in actions:
            _, _, te, tr, _ = env.step(a)
            ends += int(te.sum() + tr.sum())
        best = min(best, time.perf_counter() - start)
    env.close()
    return {"steps_per_s": round(num_envs * steps / best),
            "episode_ends_per_batch_step": round(ends / (repeats * steps), 2)}


def time_single(env: gym.Env, steps: int, repeats: int) -> float:
    actions = _random_actions(env.action_space, steps, seed=1)
    env.reset(seed=0)
    for a in actions[:20]:
        env.step(a)
    best = np.inf
    for _ in range(repeats):
        env.reset(seed=0)
        start = time.perf_counter()
        for a in actions:
            _, _, te, tr, _ = env.step(a)
            if te or tr:
                env.reset()
        best = min(best, time.perf_counter() - start)
    return round(best / steps * 1e6, 2)


def bench_env(env_id: str, num_envs: int, steps: int, single_steps: int, repeats: int) -> dict[str, Any]:
    batched = time_batched(env_id, num_envs, steps, repeats, parallel=False)
    threaded = time_batched(env_id, num_envs, steps, repeats, parallel=True)
    raw = time_single(gym.make(env_id).unwrapped, single_steps, repeats)
    wrapped = time_single(gym.make(env_id), single_steps, repeats)
    target_sps, target_us = TARGETS.get(env_id, (float("nan"), float("nan")))
    return {
        "num_envs": num_envs,
        "batched_steps_per_s": batched["steps_per_s"],
        "batched_threaded_steps_per_s": threaded["steps_per_s"],
        "episode_ends_per_batch_step": batched["episode_ends_per_batch_step"],
        "single_us_per_step": raw,
        "single_gym_make_us_per_step": wrapped,
        "target_batched_steps_per_s": target_sps,
        "target_single_us_per_step": target_us,
        "meets_batched_target": bool(max(batched["steps_per_s"], threaded["steps_per_s"]) >= target_sps),
        "meets_single_target": bool(raw <= target_us),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="*", default=list(TARGETS))
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--steps", type=int, default=400, help="batched steps per timed block")
    parser.add_argument("--single-steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="short blocks (a smoke run)")
    parser.add_argument("--out", type=Path,
                        default=Path(__file__).parent / "results" / "env_speed.json")
    args = parser.parse_args()
    if args.quick:
        args.steps, args.single_steps, args.repeats = 50, 500, 1

    results: dict[str, Any] = {}
    for env_id in args.envs:
        try:
            gym.make(env_id).close()
        except Exception as exc:  # noqa: BLE001  (e.g. Racing-v0 before its module exists)
            print(f"{env_id}: skipped ({type(exc).__name__}: {exc})")
            results[env_id] = {"skipped": f"{type(exc).__name__}: {exc}"}
            continue
        r = bench_env(env_id, args.num_envs, args.steps, args.single_steps, args.repeats)
        results[env_id] = r
        print(f"{env_id}: batched x{r['num_envs']}: {r['batched_steps_per_s']:,} steps/s serial, "
              f"{r['batched_threaded_steps_per_s']:,} threaded (target "
              f"{r['target_batched_steps_per_s']:,.0f}); single: {r['single_us_per_step']} us/step "
              f"raw, {r['single_gym_make_us_per_step']} us with gym.make wrappers (target "
              f"{r['target_single_us_per_step']:.0f})")
    out = {
        "envs": results,
        "machine": {"cpus": os.cpu_count(), "load_avg_1m": round(os.getloadavg()[0], 2),
                    "python": platform.python_version(), "numpy": np.__version__,
                    "gymnasium": gym.__version__},
        "unix_time": int(time.time()),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
