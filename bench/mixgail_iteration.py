"""Throughput of a whole MixGAIL iteration on batched RCCar-v0 (issue 4 target: >= 10,000
env steps/s): rollout, discriminator step, rewards (-log D and exact CoR), TRPO step, both
critics, eta. Also GAIL for comparison. Prints the figures and writes
bench/results/mixgail_iteration.json.

    python bench/mixgail_iteration.py [--iterations 20] [--num-envs 64] [--rollout-steps 64]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import torch

from mixgail.data.collect import collect
from mixgail.trainers.adversarial import AdversarialTrainer
from mixgail.trainers.config import AdversarialConfig

ENV = "mixgail/RCCar-v0"


def measure(algo: str, expert, negative, args) -> dict:
    config = AdversarialConfig(
        algo=algo, env=ENV, steps=10**9, seed=0, num_envs=args.num_envs, rollout_steps=args.rollout_steps,
        eval_every=10**9, torch_threads=args.threads, disc_minibatch=1024, critic_minibatch=1024,
    )
    trainer = AdversarialTrainer(config, expert, negative if algo != "gail" else None)
    for _ in range(3):  # warm-up: numba and torch first calls
        trainer.iterate()
    phases: dict[str, float] = {}
    start = time.perf_counter()
    for _ in range(args.iterations):
        stats = trainer.iterate()
        for key, value in stats.items():
            if key.startswith("time/") and key.endswith("_s"):
                phases[key[5:-2]] = phases.get(key[5:-2], 0.0) + value
    wall = time.perf_counter() - start
    steps = args.iterations * config.iteration_steps
    return {
        "env_steps_per_s": round(steps / wall),
        "env_steps": steps,
        "wall_s": round(wall, 3),
        "seconds_per_phase": {k: round(v, 3) for k, v in phases.items()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--rollout-steps", type=int, default=64)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "mixgail_iteration.json"))
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    # The paper's Table III sizes.
    expert = collect(ENV, "scripted", 2255, "expert", seed=0, num_envs=4)
    negative = collect(ENV, "scripted", 2255, "negative", seed=1, noise=1.0, crashed_only=True, num_envs=4)
    result = {
        "env": ENV,
        "num_envs": args.num_envs,
        "rollout_steps": args.rollout_steps,
        "torch_threads": args.threads,
        "expert_pairs": expert.num_pairs,
        "negative_pairs": negative.num_pairs,
        "mixgail": measure("mixgail", expert, negative, args),
        "gail": measure("gail", expert, None, args),
        "target_env_steps_per_s": 10_000,
        "load_avg_1m": round(os.getloadavg()[0], 2),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}",
    }
    result["meets_target"] = result["mixgail"]["env_steps_per_s"] >= 10_000
    for algo in ("mixgail", "gail"):
        r = result[algo]
        print(f"{algo:8s} {r['env_steps_per_s']:>8,} env steps/s  phases (s): {r['seconds_per_phase']}")
    print(f"target >= 10,000 env steps/s for MixGAIL: {'met' if result['meets_target'] else 'NOT met'} "
          f"(load average {result['load_avg_1m']})")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
