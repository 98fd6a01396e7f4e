"""What two CPUs give on this machine: the ceiling of any 2-worker speedup (issue 17).

One CPU-bound process (a pure-Python integer loop, no memory traffic to speak of) runs alone
on each CPU in turn, then one per CPU at the same time. On independent cores the pair does 2x
the work of one alone per second. On a virtual machine whose CPUs are hyperthreads of one core,
or share it with other guests, the pair does less. No rollout worker layout can beat that
ratio. Rounds alternate alone / together, because the host is shared and noisy.

    python bench/cpu_scaling.py [--rounds 5] [--iterations 15000000]

Prints each round and the median with the load average; writes bench/results/cpu_scaling.json.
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


def _spin(cpu: int, iterations: int, start: mp.Event, out: mp.Queue) -> None:
    os.sched_setaffinity(0, {cpu})
    start.wait()
    t = time.perf_counter()
    total = 0
    for i in range(iterations):
        total += i * i % 7
    out.put((cpu, time.perf_counter() - t))


def _run(cpus: list[int], iterations: int) -> dict[int, float]:
    """Seconds each CPU's loop took, all of them started together."""
    ctx = mp.get_context("fork")
    start, out = ctx.Event(), ctx.Queue()
    procs = [ctx.Process(target=_spin, args=(cpu, iterations, start, out)) for cpu in cpus]
    for p in procs:
        p.start()
    time.sleep(0.2)  # every process is waiting on the event
    start.set()
    seconds = dict(out.get() for _ in procs)
    for p in procs:
        p.join()
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--iterations", type=int, default=15_000_000, help="loop length (about 0.75 s alone)")
    parser.add_argument("--note", default="", help="what else ran on the machine (recorded in the JSON)")
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "cpu_scaling.json"))
    args = parser.parse_args()
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        sys.exit("cpu_scaling: this process may use only one CPU")
    cpus = cpus[:2]
    load_before = [round(x, 2) for x in os.getloadavg()]
    rounds = []
    for r in range(args.rounds):
        alone = {cpu: _run([cpu], args.iterations)[cpu] for cpu in cpus}
        together = _run(cpus, args.iterations)
        # Work per second: one loop alone (the mean over the CPUs) against the pair together.
        one = statistics.mean(1.0 / s for s in alone.values())
        two = sum(1.0 / s for s in together.values())
        rounds.append({"alone_s": alone, "together_s": together, "ratio": round(two / one, 3)})
        print(f"round {r}: alone {', '.join(f'{s:.3f}' for s in alone.values())} s, together "
              f"{', '.join(f'{s:.3f}' for s in together.values())} s: the pair does {two / one:.2f}x one",
              flush=True)
    load_after = [round(x, 2) for x in os.getloadavg()]
    ratios = [r["ratio"] for r in rounds]
    result = {
        "command": "python3 bench/cpu_scaling.py " + " ".join(sys.argv[1:]),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
        "note": args.note,
        "cpus": cpus,
        "rounds": rounds,
        "median_ratio": round(statistics.median(ratios), 3),
        "min_ratio": min(ratios),
        "max_ratio": max(ratios),
        "load_avg_before": load_before,
        "load_avg_after": load_after,
    }
    print(f"two CPUs do {result['median_ratio']:.2f}x the work of one (median of {len(ratios)} rounds, "
          f"{result['min_ratio']:.2f}-{result['max_ratio']:.2f}; load average {load_before} -> {load_after})")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
