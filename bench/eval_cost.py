"""Cost of one evaluation under the fixed protocol (10 episodes, docs/evaluation.md), and its
share of a training iteration at the presets' ``eval_every``.

The policy is a real (untrained) mixgail Policy whose action is computed every step, so the
figure includes inference; the car is steered by the scripted driver so that the episodes run
their full length (an untrained policy would crash at once and understate the cost). On
Pendulum-v1 every episode is 200 steps whatever the policy does.

    python bench/eval_cost.py [--repeats 3]

Prints the figures and writes bench/results/eval_cost.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

from mixgail.envs.make import make_vec_env
from mixgail.envs.scripted import make_scripted_driver
from mixgail.evaluation import eval_protocol, run_episodes
from mixgail.experiments.presets import DEFAULT_TRAIN
from mixgail.nets.policy import Policy
from mixgail.trainers.config import AdversarialConfig

ENVS = ("mixgail/RCCar-v0", "mixgail/Racing-v0", "Pendulum-v1")


def measure(env_id: str, repeats: int) -> dict:
    probe = make_vec_env(env_id, 1)
    policy = Policy.for_env(env_id, probe.single_observation_space, probe.single_action_space)
    probe.close()
    scripted = env_id.startswith("mixgail/")

    def make_driver(env):
        steer = make_scripted_driver(env) if scripted else None

        def drive(obs: np.ndarray) -> np.ndarray:
            action = policy.act(obs, deterministic=True)  # the inference an evaluation pays
            return steer(obs) if steer is not None else action

        return drive

    protocol = eval_protocol(env_id)
    run_episodes(env_id, make_driver, protocol.seeds[:2], policy=policy)  # warm-up (numba, torch)
    times, steps = [], 0
    for _ in range(repeats):
        start = time.perf_counter()
        result = run_episodes(env_id, make_driver, protocol.seeds, policy=policy)
        times.append(time.perf_counter() - start)
        steps = int(sum(result["lengths"]))
    defaults = AdversarialConfig(env=env_id, **DEFAULT_TRAIN.get(env_id, {}))
    evaluations_per_iteration = defaults.iteration_steps / defaults.eval_every
    best = min(times)
    return {
        "env": env_id,
        "episodes": protocol.episodes,
        "episode_steps": steps,
        "seconds_per_evaluation": best,
        "seconds_per_evaluation_all": times,
        "eval_every": defaults.eval_every,
        "iteration_steps": defaults.iteration_steps,
        "seconds_per_iteration_amortised": best * evaluations_per_iteration,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    load_before = os.getloadavg()
    rows = [measure(env_id, args.repeats) for env_id in ENVS]
    print(f"{'env':<20} {'episodes':>8} {'steps':>7} {'s / evaluation':>15} {'eval_every':>10} {'s / iteration':>14}")
    for r in rows:
        print(f"{r['env']:<20} {r['episodes']:>8} {r['episode_steps']:>7} {r['seconds_per_evaluation']:>15.3f} "
              f"{r['eval_every']:>10,} {r['seconds_per_iteration_amortised']:>14.4f}")
    out = Path(__file__).parent / "results" / "eval_cost.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({
        "results": rows, "repeats": args.repeats, "torch_threads": 1,
        "loadavg_before": load_before, "loadavg_after": os.getloadavg(),
        "machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
    }, indent=2) + "\n")
    print(f"load average {load_before[0]:.2f} -> {os.getloadavg()[0]:.2f}; wrote {out}")


if __name__ == "__main__":
    main()
