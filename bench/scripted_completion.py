"""How reliably the scripted driver completes each built-in track.

For every env id and track it drives ``--episodes`` seeded episodes (reset seeds
0 .. episodes-1; on ``track="random"`` episode k also drives its own circuit, track seed k)
with the noise-free scripted driver and counts the episodes completed without a collision:

* RCCar-v0: the car reaches the finish (progress 1: the end of the corridor, one lap of a
  closed circuit) without touching a wall;
* Racing-v0: the episode ends at the time limit or at the finish with at least one lap
  done, no wall contact and no other termination (driving backwards, stalling).

Target (issue 2): >= 99 of 100 on every built-in track.

    python bench/scripted_completion.py [--envs mixgail/RCCar-v0 ...] [--episodes 100]

Writes bench/results/scripted_completion.json.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import mixgail  # noqa: F401  (registers the envs)
from mixgail.envs.scripted import make_scripted_driver
from mixgail.envs.tracks import TRACK_NAMES

TARGET = 0.99


def _rccar_success(fin: dict[str, np.ndarray], te: np.ndarray, tr: np.ndarray) -> np.ndarray:
    return (fin["progress"] >= 1.0) & ~fin["collision"].astype(bool)


def _racing_success(fin: dict[str, np.ndarray], te: np.ndarray, tr: np.ndarray) -> np.ndarray:
    end = np.asarray(fin.get("end", np.zeros_like(te, dtype=np.int64)))
    finished = end == 4  # racing.END_NAMES.index("finished")
    clean = np.asarray(fin.get("collisions", fin["collision"])) == 0
    return clean & (fin["lap"] >= 1) & (tr | finished)


SUCCESS: dict[str, Callable[..., np.ndarray]] = {
    "mixgail/RCCar-v0": _rccar_success,
    "mixgail/Racing-v0": _racing_success,
}


def drive(env_id: str, seeds: list[int], track: str, track_seed: int | None) -> dict[str, np.ndarray]:
    """Drive one episode per seed in a native batch; per-episode success, steps, progress."""
    kwargs: dict[str, Any] = {"track": track}
    if track_seed is not None:
        kwargs["track_seed"] = track_seed
    b = len(seeds)
    env = gym.make_vec(env_id, num_envs=b, vectorization_mode="vector_entry_point", **kwargs)
    driver = make_scripted_driver(env)
    obs, _ = env.reset(seed=[int(s) for s in seeds])
    done = np.zeros(b, dtype=bool)
    ok = np.zeros(b, dtype=bool)
    steps = np.zeros(b, dtype=np.int64)
    progress = np.zeros(b)
    t = 0
    while not done.all():
        obs, _, te, tr, info = env.step(driver(obs))
        t += 1
        ended = (te | tr) & ~done
        if ended.any():
            fin = info["final_info"]
            ok[ended] = SUCCESS[env_id](fin, te, tr)[ended]
            steps[ended] = t
            key = "progress" if "progress" in fin else "distance_raced"
            progress[ended] = np.asarray(fin[key])[ended]
            done |= ended
    env.close()
    return {"ok": ok, "steps": steps, "progress": progress}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="*", default=list(SUCCESS))
    parser.add_argument("--tracks", nargs="*", default=list(TRACK_NAMES))
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--out", type=Path,
                        default=Path(__file__).parent / "results" / "scripted_completion.json")
    args = parser.parse_args()
    results: dict[str, Any] = {}
    for env_id in args.envs:
        try:
            gym.make(env_id).close()
        except Exception as exc:  # noqa: BLE001  (an env that cannot be built is reported)
            print(f"{env_id}: skipped ({type(exc).__name__}: {exc})")
            results[env_id] = {"skipped": str(exc)}
            continue
        per_track: dict[str, Any] = {}
        for track in args.tracks:
            start = time.perf_counter()
            seeds = list(range(args.episodes))
            try:
                if track == "random":  # a different procedural circuit for every episode
                    parts = [drive(env_id, [k], track, track_seed=k) for k in seeds]
                    r = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
                else:
                    r = drive(env_id, seeds, track, track_seed=None)
            except ValueError as exc:  # a track the env does not drive (e.g. open on Racing)
                print(f"{env_id} {track}: skipped ({exc})")
                per_track[track] = {"skipped": str(exc)}
                continue
            n_ok = int(r["ok"].sum())
            per_track[track] = {
                "completed": n_ok, "episodes": len(seeds),
                "rate": n_ok / len(seeds), "meets_target": n_ok / len(seeds) >= TARGET,
                "mean_steps": round(float(r["steps"].mean()), 1),
                "failed_seeds": [int(s) for s in np.flatnonzero(~r["ok"])],
                "wall_s": round(time.perf_counter() - start, 1),
            }
            print(f"{env_id} {track:10s}: {n_ok}/{len(seeds)} completed without a collision "
                  f"(mean {per_track[track]['mean_steps']} steps)")
        results[env_id] = per_track
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"envs": results, "target_rate": TARGET,
                                    "load_avg_1m": round(os.getloadavg()[0], 2)}, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
