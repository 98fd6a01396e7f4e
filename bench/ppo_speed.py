"""PPO training throughput on batched RCCar-v0 (env steps per second, updates included).

Runs the real expert trainer (:func:`mixgail.trainers.rl.train_expert`: rollout, reward
normalisation, GAE, PPO epochs, logging) with evaluation and checkpoints pushed to the end,
and reports the steady-state throughput from progress.csv (the first iteration, which pays
numba's JIT compilation, is excluded) and the end-to-end wall time. Falls back to
Pendulum-v1 (Gymnasium's SyncVectorEnv) if RCCar-v0 cannot be built.

    python bench/ppo_speed.py [--env RCCar-v0] [--steps 200000] [--num-envs 64]

Writes bench/results/ppo_speed.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from mixgail.checkpoint import atomic_write_text
from mixgail.logging import read_progress
from mixgail.trainers.rl import train_expert
from mixgail.trainers.rl_config import ExpertConfig

TARGET_SPS = 20_000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="RCCar-v0")
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--rollout-steps", type=int, default=128)
    parser.add_argument("--epochs", type=int, default=5)
    parser.add_argument("--minibatch", type=int, default=2048)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "ppo_speed.json")
    args = parser.parse_args()

    env = args.env
    try:
        from mixgail.envs.make import make_vec_env

        make_vec_env(env, 1).close()
    except Exception as exc:  # the racing envs not available: measure on Pendulum instead
        print(f"{env} unavailable ({exc}); falling back to Pendulum-v1")
        env = "Pendulum-v1"
    config = ExpertConfig.for_env(
        env, algo="ppo", steps=args.steps, seed=0, num_envs=args.num_envs,
        rollout_steps=args.rollout_steps, eval_every=0, eval_episodes=1, checkpoint_every=0,
        torch_threads=args.threads, ppo={"epochs": args.epochs, "minibatch_size": args.minibatch},
    )  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        train_expert(config, tmp)
        wall = time.perf_counter() - start
        rows = read_progress(Path(tmp) / "progress.csv")
    rollout = np.array([float(r["time/rollout_s"]) for r in rows])
    update = np.array([float(r["time/update_s"]) for r in rows])
    steady = slice(1, None) if len(rows) > 1 else slice(None)
    steady_sps = config.batch_size * len(rollout[steady]) / float((rollout[steady] + update[steady]).sum())
    result = {
        "env": env,
        "algo": "ppo",
        "env_steps": int(rows[-1]["env_steps"]),
        "num_envs": config.num_envs,
        "rollout_steps": config.rollout_steps,
        "ppo_epochs": config.ppo.epochs,
        "minibatch_size": config.ppo.minibatch_size,
        "torch_threads": args.threads,
        "steady_sps": round(steady_sps),
        "rollout_sps": round(config.batch_size * len(rollout[steady]) / float(rollout[steady].sum())),
        "end_to_end_sps": round(int(rows[-1]["env_steps"]) / wall),
        "wall_s": round(wall, 2),
        "target_sps": TARGET_SPS,
        "meets_target": steady_sps >= TARGET_SPS,
        "final_rollout_ep_return": float(rows[-1]["rollout/ep_return"]),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}",
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
    print(
        f"PPO on {env}: {result['steady_sps']:,} env steps/s steady state (updates included; "
        f"rollout alone {result['rollout_sps']:,}), {result['end_to_end_sps']:,} end to end "
        f"over {result['env_steps']:,} steps in {wall:.1f} s; target {TARGET_SPS:,}: "
        f"{'met' if result['meets_target'] else 'NOT met'}"
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
