"""What one TORCS controller costs per batched step, and what it costs with the other CPU busy.

A rollout worker (docs/scaling.md) is a Python controller pinned to one CPU together with its
simulators. Its CPU per batched env step is mostly fixed (one policy forward pass, the vector
env's info dict, the rollout loop), so halving its sub-envs, as 2 workers do with the
Torcs-v0 preset's 8, raises its cost per env step. This bench measures that cost directly:
``collect_rollout`` of a fresh policy on ``TorcsVectorEnv(B)`` for B in ``--batches``, in a
process pinned to one CPU with its simulators, timed with ``time.thread_time`` (the
controller thread's own CPU, not the simulators'). Each round runs every B alone on the first
CPU, then "paired": the same measurement on both CPUs at once (two controllers, as two
workers run), because a shared host can make a CPU slower while the other is busy. The host
is noisy (single rounds vary by up to 2x), so rounds are interleaved and medians reported.

    python bench/controller_cost.py [--rounds 5] [--steps 1024] [--batches 4,8]

Runs against whatever mixgail is importable (``PYTHONPATH=other/src`` measures another
tree). Prints the medians and the load average; writes bench/results/controller_cost.json.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import statistics
import sys
import time
from pathlib import Path

ENV = "mixgail/Torcs-v0"


def _measure(cpu: int, batches: list[int], steps: int, ready: mp.Queue, start: mp.Event, out: mp.Queue) -> None:
    """Controller CPU per batched step (us) for each B, on ``cpu`` (simulators inherit it)."""
    os.sched_setaffinity(0, {cpu})
    import torch

    torch.set_num_threads(1)
    from mixgail.data.rollout import RolloutState, collect_rollout
    from mixgail.envs.make import make_vec_env
    from mixgail.nets.policy import Policy

    envs = {b: make_vec_env(ENV, b) for b in batches}
    runs = {}
    for b, env in envs.items():
        space = env.single_action_space
        policy = Policy(ENV, env.single_observation_space.shape[0], space.shape[0], space.low, space.high)
        state = RolloutState.start(env, seed=cpu)
        collect_rollout(env, policy, 64, state, update_normalizer=False)  # warm-up
        runs[b] = (env, policy, state)
    ready.put(cpu)
    start.wait()
    result = {}
    for b, (env, policy, state) in runs.items():
        t = time.thread_time()
        collect_rollout(env, policy, steps, state, update_normalizer=False)
        result[b] = 1e6 * (time.thread_time() - t) / steps
    for env in envs.values():
        env.close()
    out.put((cpu, result))


def _run(cpus: list[int], batches: list[int], steps: int) -> dict[int, dict[int, float]]:
    """Each CPU's figures, every process timing at the same time (after all have warmed up)."""
    ctx = mp.get_context("spawn")
    ready, start, out = ctx.Queue(), ctx.Event(), ctx.Queue()
    procs = [ctx.Process(target=_measure, args=(cpu, batches, steps, ready, start, out)) for cpu in cpus]
    for p in procs:
        p.start()
    try:
        for _ in procs:
            ready.get(timeout=300)
        start.set()
        return dict(out.get(timeout=600) for _ in procs)
    finally:
        for p in procs:
            p.join(timeout=30)
            if p.is_alive():
                p.terminate()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=1024, help="batched steps timed per B")
    parser.add_argument("--batches", default="4,8", help="sub-env counts B, comma-separated")
    parser.add_argument("--note", default="", help="what else ran on the machine (recorded in the JSON)")
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "controller_cost.json"))
    args = parser.parse_args()
    batches = [int(b) for b in args.batches.split(",")]
    if args.rounds < 1 or args.steps < 1 or min(batches) < 1:
        sys.exit("controller_cost: --rounds, --steps and every B must be >= 1")
    from mixgail.envs.torcs.install import unavailable_reason

    why = unavailable_reason()
    if why is not None:
        sys.exit(f"controller_cost: {why}")
    cpus = sorted(os.sched_getaffinity(0))[:2]
    load_before = [round(x, 2) for x in os.getloadavg()]
    rounds = []
    for r in range(args.rounds):
        alone = _run(cpus[:1], batches, args.steps)[cpus[0]]
        paired = _run(cpus, batches, args.steps) if len(cpus) == 2 else {}
        rounds.append({"alone": alone, "paired": paired})
        line = ", ".join(f"B={b} {alone[b]:.0f}" + (f" (paired {', '.join(f'{paired[c][b]:.0f}' for c in cpus)})"
                                                    if paired else "") for b in batches)
        print(f"round {r}: controller CPU per batched step, us: {line}", flush=True)
    load_after = [round(x, 2) for x in os.getloadavg()]

    def median(values: list[float]) -> float:
        return round(statistics.median(values), 1)

    summary = {}
    for b in batches:
        alone = median([r["alone"][b] for r in rounds])
        entry = {"alone_us_per_step": alone, "alone_us_per_env_step": round(alone / b, 1)}
        if len(cpus) == 2:
            paired = median([r["paired"][c][b] for r in rounds for c in cpus])
            entry |= {"paired_us_per_step": paired, "paired_us_per_env_step": round(paired / b, 1),
                      "paired_over_alone": round(paired / alone, 3)}
        summary[str(b)] = entry
    import mixgail

    result = {
        "command": "python3 bench/controller_cost.py " + " ".join(sys.argv[1:]),
        "mixgail": str(Path(mixgail.__file__).parent),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
        "note": args.note,
        "env": ENV,
        "steps": args.steps,
        "rounds": [{"alone": {str(b): round(v, 1) for b, v in r["alone"].items()},
                    "paired": {str(c): {str(b): round(v, 1) for b, v in p.items()} for c, p in r["paired"].items()}}
                   for r in rounds],
        "median": summary,
        "load_avg_before": load_before,
        "load_avg_after": load_after,
    }
    for b, entry in summary.items():
        paired = (f"; paired {entry['paired_us_per_step']:.0f} us ({entry['paired_over_alone']:.2f}x)"
                  if "paired_us_per_step" in entry else "")
        print(f"B={b}: alone {entry['alone_us_per_step']:.0f} us per batched step "
              f"({entry['alone_us_per_env_step']:.1f} us per env step){paired}")
    print(f"median of {args.rounds} rounds; load average {load_before} -> {load_after}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
