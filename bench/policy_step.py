"""The rollout's per-step policy call: ``Policy.sample_with_noise`` against the same forward
pass through ``nn.Module.__call__``, interleaved in one process.

A rollout controller calls the policy once per batched env step, on a handful of rows
(a TORCS worker: 4-8), where the per-call overhead of torch, not the arithmetic, is most of
the cost (docs/scaling.md). ``sample_with_noise`` runs the normaliser's ``forward`` and the
actor's layers as functions (``mixgail.nets.mlp.run_inline``); the "modules" variant is the
path it replaced: ``normalizer(obs)`` and ``mean_net(obs_norm)`` as module calls, then the
same noise and sum. Both give the same bits (checked here on every B before timing).

Timing: ``time.thread_time`` of this thread over ``--calls`` calls per variant and B, the
variants alternating for ``--rounds`` rounds, medians reported; one torch thread.

    python bench/policy_step.py [--rounds 7] [--calls 5000] [--batches 1,4,8,16]

Prints the medians and the load average; writes bench/results/policy_step.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

from mixgail.nets.policy import Policy

ENV = "mixgail/Torcs-v0"
OBS_DIM, ACT_DIM = 29, 3  # Torcs-v0's observation and action sizes


def _module_calls(policy: Policy, obs: np.ndarray, generator: torch.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The forward pass through module calls (what ``sample_with_noise`` did before)."""
    with torch.inference_mode():
        obs_norm = policy.normalizer(torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32)))
        mean = policy.actor.mean_net(obs_norm)
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype)
        actions = mean + policy.actor.log_std.exp() * noise
    return actions.numpy(), noise.numpy()


def _policy() -> Policy:
    policy = Policy(ENV, OBS_DIM, ACT_DIM, np.array([-1.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0]))
    rng = np.random.default_rng(0)
    policy.normalizer.update(rng.normal(2.0, 3.0, (4096, OBS_DIM)).astype(np.float32))
    return policy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--calls", type=int, default=5000, help="calls per variant, B and round")
    parser.add_argument("--batches", default="1,4,8,16", help="rows B per call, comma-separated")
    parser.add_argument("--note", default="", help="what else ran on the machine (recorded in the JSON)")
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "policy_step.json"))
    args = parser.parse_args()
    batches = [int(b) for b in args.batches.split(",")]
    if args.rounds < 1 or args.calls < 1 or min(batches) < 1:
        sys.exit("policy_step: --rounds, --calls and every B must be >= 1")
    torch.set_num_threads(1)
    policy = _policy()
    variants = {"inline": policy.sample_with_noise, "modules": lambda o, g: _module_calls(policy, o, g)}
    rng = np.random.default_rng(1)
    obs = {b: rng.normal(2.0, 3.0, (b, OBS_DIM)).astype(np.float32) for b in batches}
    for b in batches:  # same bits, or the timing compares different things
        (a1, n1), (a2, n2) = (f(obs[b], torch.Generator().manual_seed(b)) for f in variants.values())
        if not (np.array_equal(a1, a2) and np.array_equal(n1, n2)):
            sys.exit(f"policy_step: the two variants differ at B = {b}")
    load_before = [round(x, 2) for x in os.getloadavg()]
    times: dict[str, dict[int, list[float]]] = {v: {b: [] for b in batches} for v in variants}
    for _ in range(args.rounds):
        for b in batches:
            for name, call in variants.items():
                generator = torch.Generator().manual_seed(0)
                for _ in range(min(200, args.calls)):  # warm-up
                    call(obs[b], generator)
                started = time.thread_time()
                for _ in range(args.calls):
                    call(obs[b], generator)
                times[name][b].append(1e6 * (time.thread_time() - started) / args.calls)
    load_after = [round(x, 2) for x in os.getloadavg()]
    summary = {}
    for b in batches:
        inline, modules = (round(statistics.median(times[v][b]), 1) for v in ("inline", "modules"))
        summary[str(b)] = {"inline_us_per_call": inline, "modules_us_per_call": modules,
                           "saved_us_per_call": round(modules - inline, 1),
                           "inline_over_modules": round(inline / modules, 3)}
        print(f"B={b:>3}: inline {inline:.1f} us per call, modules {modules:.1f} us "
              f"({inline / modules:.2f}x)")
    print(f"median of {args.rounds} rounds of {args.calls:,} calls; load average {load_before} -> {load_after}")
    result = {
        "command": "python3 bench/policy_step.py " + " ".join(sys.argv[1:]),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}",
        "note": args.note,
        "median": summary,
        "rounds": {v: {str(b): [round(t, 1) for t in ts] for b, ts in per.items()} for v, per in times.items()},
        "load_avg_before": load_before,
        "load_avg_after": load_after,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
