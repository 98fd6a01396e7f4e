"""Exact CoR speed (issue 4 target: >= 100,000 queries/s at 50k demonstration states).

50k demonstration states (25k expert + 25k negative, scripted-driver rollouts, the pools of
bench/cor_scale.py) in 20 dimensions (RCCar-v0) and 29 (Racing-v0), 10k query states from
other rollouts. Reports queries/s for 1 and 2 threads (wall clock and per CPU-second of the
process: the machine is shared), the float32 kernel's error against a float64 evaluation,
the fused kernel's query group (queries per demo-state load) swept, the earlier tiled-GEMM
implementation (the last committed constraint.py without the fused kernel) as the baseline, and the FMA
ceiling of this machine for the same work:

    ceiling q/s = measured SGEMM multiply-adds/s / ((k + 1) x 50k)

(k = rank of the centred states, k + 1 multiply-adds per pair; the division and the sum
come on top, so the ceiling is optimistic). The SGEMM rate is torch.mm (MKL) on 2048 x 2048
float32 matrices with 1 and 2 threads: the most multiply-adds per second this CPU is seen to
sustain. The clock in /proc/cpuinfo (2.6 GHz here) understates it: the cores boost.

    python bench/cor_exact.py      # ~3 min; writes bench/results/cor_exact.json
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from cor_scale import demo_sets, load_pools

from mixgail.rewards import cor_exact
from mixgail.rewards.constraint import ConstraintReward


def clock_ghz() -> float:
    """The CPU clock from /proc/cpuinfo (the first "cpu MHz" line), GHz."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("cpu MHz"):
                return float(line.split(":")[1]) / 1000.0
    except OSError:
        pass
    return float("nan")


def sgemm_fma_per_s(threads: int, n: int = 2048, repeats: int = 8) -> float:
    """Multiply-adds/s of torch.mm on (n, n) float32 matrices (best of ``repeats``)."""
    torch.set_num_threads(threads)
    a, b = torch.randn(n, n), torch.randn(n, n)
    torch.mm(a, b)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        torch.mm(a, b)
        best = min(best, time.perf_counter() - t0)
    return n**3 / best


def rate(fn, queries: np.ndarray, threads: int, repeats: int = 2) -> dict[str, float]:
    """Queries/s of ``fn(queries)``: best wall clock of ``repeats``, and per CPU-second."""
    torch.set_num_threads(threads)
    fn(queries[:64])  # compile / lay out outside the timing
    best_wall, best_cpu = float("inf"), float("inf")
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        fn(queries)
        best_wall = min(best_wall, time.perf_counter() - w0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return {"qps_wall": len(queries) / best_wall, "qps_cpu": len(queries) / best_cpu * threads}


def baseline_version() -> tuple[str, type] | None:
    """The tiled-GEMM ConstraintReward this module replaced (the newest committed
    constraint.py without the fused kernel), as (commit, class); None without git history."""
    root = Path(__file__).resolve().parents[1]
    path_in_repo = "src/mixgail/rewards/constraint.py"

    def git(*cmd: str) -> str:
        return subprocess.run(["git", *cmd], cwd=root, capture_output=True, text=True, check=True).stdout

    try:
        for commit in git("log", "--format=%H", "--", path_in_repo).split():
            source = git("show", f"{commit}:{path_in_repo}")
            if "fused_kernel_sums" not in source:
                break
        else:
            return None
    except (OSError, subprocess.CalledProcessError):
        return None
    path = Path(tempfile.mkdtemp()) / "constraint_baseline.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("constraint_baseline", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return commit[:10], module.ConstraintReward


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", default="RCCar-v0,Racing-v0")
    parser.add_argument("--size", type=int, default=50_000)
    parser.add_argument("--queries", type=int, default=10_000)
    parser.add_argument("--cache", type=Path, default=Path("/tmp/mixgail_cor_bench"))
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "cor_exact.json")
    args = parser.parse_args()
    args.cache.mkdir(parents=True, exist_ok=True)
    baseline = baseline_version()
    sgemm = {str(t): sgemm_fma_per_s(t) for t in (1, 2)}
    print(f"SGEMM: {sgemm['1'] / 1e9:.1f} GFMA/s on 1 thread, {sgemm['2'] / 1e9:.1f} on 2", flush=True)
    rows = []
    for env_id in args.envs.split(","):
        pools = load_pools(env_id, args.cache, args.queries)
        expert, negative = demo_sets(pools, args.size)
        queries = pools["queries"][: args.queries]
        cor = ConstraintReward(expert, negative)
        rank = cor.expert.fused_layout().points_t.shape[0]
        row: dict = {"env": env_id, "size": args.size, "dim": int(expert.shape[1]), "rank": int(rank),
                     "queries": len(queries)}
        for threads in (1, 2):
            row[f"fused_threads{threads}"] = rate(cor, queries, threads)
        # float32 fused kernel vs a float64 evaluation of the same formula (tiled path).
        torch.set_num_threads(2)
        n_ref = 1000
        ref = ConstraintReward(expert, negative, dtype=torch.float64)(queries[:n_ref])
        err = np.abs(cor(queries[:n_ref]) - ref)
        row["float32_vs_float64"] = {"mean": float(err.mean()), "max": float(err.max()), "queries": n_ref}
        # Other alphas: fused when alpha + 1 is an integer <= 16 (products of 1 / u and a
        # square root), else the tiled GEMM path of this module.
        for alpha in (2.0, 3.0, 9.0):
            row[f"fused_alpha{alpha:g}_threads2"] = rate(ConstraintReward(expert, negative, alpha=alpha),
                                                         queries, 2, repeats=1)
        tiled = ConstraintReward(expert, negative, alpha=1.0 + 1e-12)
        row["tiled_alpha_not_1_threads2"] = rate(tiled, queries[:2000], 2, repeats=1)
        if baseline is not None:
            row["baseline_commit"] = baseline[0]
            row["baseline_tiled_threads2"] = rate(baseline[1](expert, negative), queries[:2000], 2, repeats=1)
        # Query group sweep (queries sharing each demo-state load), 1 thread.
        sweep = {}
        original = cor_exact._QUERY_GROUP
        try:
            for group in (2, 3, 4):
                cor_exact._QUERY_GROUP = group
                cor_exact._fused_kernel.cache_clear()
                sweep[str(group)] = rate(cor, queries[:4000], 1)["qps_cpu"]
        finally:
            cor_exact._QUERY_GROUP = original
            cor_exact._fused_kernel.cache_clear()
        row["query_group_sweep_qps_cpu_1thread"] = sweep
        pairs = (rank + 1) * args.size  # multiply-adds per query
        row["sgemm_ceiling_qps"] = {t: f / pairs for t, f in sgemm.items()}
        row["fused_fma_per_s_threads1"] = row["fused_threads1"]["qps_wall"] * pairs
        row["clock_ghz_cpuinfo"] = clock_ghz()
        print(json.dumps(row), flush=True)
        rows.append(row)
    result = {"target_qps": 100_000, "cpu": os.cpu_count(), "sgemm_fma_per_s": sgemm, "load_avg_at_end": os.getloadavg(), "rows": rows,
              "note": "taken on a shared 2-core machine under contention; qps_cpu = queries per CPU-second "
                      "of the process x threads"}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
