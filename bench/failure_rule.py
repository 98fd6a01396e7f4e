"""Crash rates of an expert set on a task where success ends the episode, under the old rule
(every termination is a crash) and the midpoint rule (mixgail/data/failure.py).

MountainCarContinuous-v0 terminates when the car reaches the flag. The expert is an
energy-pumping driver (a = sign(velocity)); its reference and a random policy's are measured on
10 evaluation episodes from reset seed 2,000,000; then ``--pairs`` expert pairs are collected
under each rule.

    python bench/failure_rule.py [--pairs 5000]

Writes bench/results/failure_rule.json.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

from mixgail.data.collect import DemoSource, collect_demonstrations
from mixgail.data.failure import FailureRule
from mixgail.envs.make import make_vec_env
from mixgail.evaluation import reference_from_driver

ENV = "MountainCarContinuous-v0"
EVAL_SEEDS = tuple(range(2_000_000, 2_000_010))


def pump(env):
    """The expert: push in the direction of motion (B, 2) -> (B, 1)."""
    return lambda obs: np.sign(obs[:, 1:2] + 1e-6).astype(np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=5000)
    args = parser.parse_args()
    reference = reference_from_driver(ENV, pump, "pump", EVAL_SEEDS)
    result = {"env": ENV, "pairs": args.pairs, "load_average": os.getloadavg()[0],
              "expert_returns": list(reference.expert_returns), "random_returns": list(reference.random_returns),
              "rules": {}}
    for name, rule in (("any termination", None), ("midpoint", FailureRule.for_env(ENV, reference=reference))):
        env = make_vec_env(ENV, 4)
        try:
            demos = collect_demonstrations(env, DemoSource("pump", driver=pump(env)), args.pairs, "expert", 0, ENV,
                                           failure=rule)
        finally:
            env.close()
        returns = demos.episode_returns
        result["rules"][name] = {"rule": (rule or FailureRule.for_env(ENV)).describe(), "episodes": demos.num_episodes,
                                 "crash_rate": demos.crash_rate, "return_min": float(returns.min()),
                                 "return_max": float(returns.max())}
        print(f"{name}: {demos.num_episodes} episodes, returns {returns.min():.1f}-{returns.max():.1f}, "
              f"crash rate {demos.crash_rate:.2f} ({result['rules'][name]['rule']})")
    print(f"expert {reference.expert_return:.2f}, random {reference.random_return:.2f} on {len(EVAL_SEEDS)} episodes")
    out = Path(__file__).parent / "results" / "failure_rule.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
