"""Racing-v0 scripted driver: completion rate per built-in track over seeded episodes.

For every track in ``TRACK_NAMES`` (``random`` with ``track_seed=0``, the default), it runs
``--episodes`` episodes (reset seeds 0..N-1: sub-env i of one batched env, same-step
autoreset not used: each sub-env drives exactly one episode) with
:class:`~mixgail.envs.racing_driver.RacingScriptedDriver` and ``max_laps=1``. An episode
*completes* when it ends by finishing the lap (or the open track) or by the time limit
(2000 steps) without touching a wall. Target (issue 2): >= 99 of 100 on every track.

It also reports, as context, how many episodes complete on ``--random-tracks`` other
procedural circuits, and the same run with Gaussian action noise (``--noise``, the
sloppy driver used for negative demonstrations) and a too-fast driver (``--fast-scale``).

    python bench/racing_scripted.py [--episodes 100] [--noise 0.05] [--fast-scale 1.3]
        [--random-tracks 20] [--random-episodes 5]

Writes bench/results/racing_scripted.json.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import mixgail  # noqa: F401  (registers the envs)
from mixgail.envs.racing import END_COLLISION, END_FINISHED, END_NAMES
from mixgail.envs.racing_driver import RacingScriptedDriver
from mixgail.envs.tracks import TRACK_NAMES

MAX_STEPS = 2000


def run_track(track: str, episodes: int, noise: float = 0.0, speed_scale: float = 1.0,
              seed: int = 0, track_seed: int | None = None) -> dict[str, Any]:
    """One episode per sub-env; returns counts of how the episodes ended and lap figures."""
    env = gym.make_vec("mixgail/Racing-v0", num_envs=episodes,
                       vectorization_mode="vector_entry_point", track=track, max_laps=1,
                       max_episode_steps=MAX_STEPS, track_seed=track_seed)
    driver = RacingScriptedDriver(env, noise=noise, speed_scale=speed_scale, seed=seed)
    obs, _ = env.reset(seed=seed)
    done = np.zeros(episodes, dtype=bool)
    end = np.zeros(episodes, dtype=np.int64)
    steps = np.zeros(episodes, dtype=np.int64)
    dist = np.zeros(episodes)
    coll = np.zeros(episodes, dtype=np.int64)
    start = time.perf_counter()
    for t in range(MAX_STEPS):
        obs, _, term, trunc, info = env.step(driver(obs))
        new = (term | trunc) & ~done
        if new.any():
            fi = info["final_info"]
            end[new], dist[new], coll[new] = fi["end"][new], fi["distance_raced"][new], \
                fi["collisions"][new]
            steps[new] = t + 1
            done |= new
        if done.all():
            break
    ok = ((end == END_FINISHED) | (end == 0)) & (coll == 0)
    lap = end == END_FINISHED
    dt = env.unwrapped.config.dt
    return {
        "episodes": episodes,
        "completed": int(ok.sum()),
        "laps_finished": int(lap.sum()),
        "collisions": int((end == END_COLLISION).sum()),
        "ends": {(END_NAMES[k] or "time_limit"): int(v) for k, v in Counter(end.tolist()).items()},
        "mean_lap_time_s": round(float(steps[lap].mean() * dt), 2) if lap.any() else None,
        "mean_speed_kmh": round(float((dist / (steps * dt)).mean() * 3.6), 1),
        "track_length_m": round(float(env.unwrapped.track.length), 1),
        "wall_time_s": round(time.perf_counter() - start, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--noise", type=float, default=0.05)
    parser.add_argument("--fast-scale", type=float, default=1.3)
    parser.add_argument("--random-tracks", type=int, default=20,
                        help="also drive this many other random circuits (track_seed 1..N)")
    parser.add_argument("--random-episodes", type=int, default=5)
    parser.add_argument("--out", type=Path,
                        default=Path(__file__).parent / "results" / "racing_scripted.json")
    args = parser.parse_args()
    results: dict[str, Any] = {}
    for track in TRACK_NAMES:
        r = {"clean": run_track(track, args.episodes),
             f"noise_{args.noise}": run_track(track, args.episodes, noise=args.noise),
             f"speed_scale_{args.fast_scale}": run_track(track, args.episodes,
                                                         speed_scale=args.fast_scale)}
        results[track] = r
        c = r["clean"]
        print(f"{track:10s} {c['completed']:3d}/{c['episodes']} completed (laps {c['laps_finished']}, "
              f"lap {c['mean_lap_time_s']} s, {c['mean_speed_kmh']} km/h); "
              f"noise {args.noise}: {r[f'noise_{args.noise}']['completed']}/{args.episodes}; "
              f"speed x{args.fast_scale}: "
              f"{r[f'speed_scale_{args.fast_scale}']['collisions']}/{args.episodes} crash")
    others = {}
    for ts in range(1, args.random_tracks + 1):
        others[ts] = run_track("random", args.random_episodes, track_seed=ts)["completed"]
    if others:
        print(f"random circuits track_seed 1..{args.random_tracks}: "
              f"{sum(others.values())}/{args.random_episodes * len(others)} episodes completed")
    out = {
        "tracks": results,
        "other_random_tracks": {"episodes_per_track": args.random_episodes,
                                "completed_by_track_seed": others},
        "target": ">= 99 of 100 completed on every track (clean driver)",
        "meets_target": all(r["clean"]["completed"] >= 0.99 * args.episodes
                            for r in results.values()),
        "machine": {"cpus": os.cpu_count(), "load_avg_1m": round(os.getloadavg()[0], 2)},
        "unix_time": int(time.time()),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
