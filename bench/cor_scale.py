"""CoR at scale: exact vs knn on 10k / 100k / 1M demonstration states.

Demonstration states come from real rollouts of the racing envs, driven by the scripted
drivers: expert = low noise, negative = high noise (and, on Racing-v0, a speed profile
scaled past the grip limit). The 10k query states come from other rollouts (other seeds):
half expert-like, half negative-like drives. A set of N demonstration states is N/2 expert +
N/2 negative states drawn (without replacement, seeded) from 500k-state pools.

``clustered-29`` is synthetic (:func:`clustered_states`): 200 Gaussian clusters of std 0.5
in 29 dimensions with centres of std 3; expert states from clusters 0-129, negative states
from clusters 70-199 (overlapping ranges); queries drawn the same way, half each. Its
queries fall in random clusters, where the driving queries follow each other along drives.

knn chooses its near field from the error budget (``--max-error``, calibration on sample
queries; ``--probe`` fixes it instead). ``--ab-old PATH`` also times, interleaved with the
new code on the same index and queries, the knn kernel of another checkout's
``cor_knn.py`` at its old fixed near field (probe 2), one thread.

For each env and size it reports build time, queries/s (wall clock, and per CPU-second of
the process: the machine is shared, so wall clock is noisy; best of 2-3 runs; knn also on one
thread), memory (array bytes and the
process RSS), and mean / p99 / max |CoR error| of knn against exact on the same queries,
plus the errors of plain truncation (near field only) and of the plain centroid tail, to
show the bias that the second-order tail removes. Exact at 1M states is computed once for
the 10k queries and cached (``--cache``); its speed is timed on ``--exact-time-queries``.

    python bench/cor_scale.py                      # everything (~15 min on 2 cores)
    python bench/cor_scale.py --sizes 10000,100000 --envs RCCar-v0
    python bench/cor_scale.py --threads 1 --ab-old ../main/src/mixgail/rewards/cor_knn.py

Writes bench/results/cor_scale.json and bench/results/cor_scale.png.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import resource
import time
from pathlib import Path

import numpy as np
import torch

from mixgail.data.rollout import RolloutState, collect_rollout
from mixgail.envs.make import make_vec_env
from mixgail.envs.scripted import make_scripted_driver
from mixgail.rewards.constraint import ConstraintReward

POOL = 500_000
"""States per pool (expert / negative) per env: 1M demonstration states at most."""

DRIVERS = {
    # env: (expert (noise, speed_scale), negative (noise, speed_scale))
    "RCCar-v0": ((0.05, 1.0), (0.4, 1.0)),
    "Racing-v0": ((0.02, 1.0), (0.1, 1.4)),
}


CLUSTERED = "clustered-29"
"""The synthetic set's name in ``--envs`` and in the results."""


def clustered_states(n: int, lo: int, hi: int, seed: int, dim: int = 29, clusters: int = 200) -> np.ndarray:
    """``(n, dim)`` float32 states from Gaussian clusters ``lo..hi-1`` of the clustered set.

    The cluster centres (``clusters`` of them, std 3 per dimension) are fixed by seed 0; each
    state is a uniformly chosen centre plus normal noise of std 0.5 (``seed``).
    """
    centres = np.random.default_rng(0).normal(size=(clusters, dim)) * 3.0
    rng = np.random.default_rng(seed)
    return (centres[rng.integers(lo, hi, size=n)] + rng.normal(size=(n, dim)) * 0.5).astype(np.float32)


def rollout_states(env_id: str, n: int, noise: float, speed_scale: float, seed: int,
                   num_envs: int = 250, steps: int = 400) -> np.ndarray:
    """``(n, obs_dim)`` float32 observations of scripted drives (noise, speed scale, seed)."""
    env = make_vec_env(env_id, num_envs)
    kwargs = {} if env_id.startswith("RCCar") else {"speed_scale": speed_scale}
    driver = make_scripted_driver(env, noise=noise, seed=seed, **kwargs)
    state = RolloutState.start(env, seed)
    chunks, got = [], 0
    while got < n:
        batch = collect_rollout(env, None, steps, state, driver=driver)
        obs = batch.obs.reshape(-1, batch.obs.shape[-1])
        chunks.append(obs)
        got += len(obs)
    env.close()
    return np.concatenate(chunks)[:n]


def load_pools(env_id: str, cache: Path, num_queries: int) -> dict[str, np.ndarray]:
    """Expert / negative pools and the query states, generated once and cached as .npy."""
    if env_id == CLUSTERED:
        return {"expert": clustered_states(POOL, 0, 130, seed=1000),
                "negative": clustered_states(POOL, 70, 200, seed=2000),
                "queries": np.concatenate([clustered_states(num_queries // 2, 0, 130, seed=3000),
                                           clustered_states(num_queries - num_queries // 2, 70, 200, seed=3001)])}
    (expert_drv, negative_drv) = DRIVERS[env_id]
    specs = {
        "expert": lambda: rollout_states(env_id, POOL, *expert_drv, seed=1000),
        "negative": lambda: rollout_states(env_id, POOL, *negative_drv, seed=2000),
        "queries": lambda: np.concatenate([
            rollout_states(env_id, num_queries // 2, *expert_drv, seed=3000, num_envs=50, steps=500),
            rollout_states(env_id, num_queries - num_queries // 2, *negative_drv, seed=3001, num_envs=50, steps=500),
        ]),
    }
    pools = {}
    for name, make in specs.items():
        path = cache / f"{env_id}_{name}_{num_queries if name == 'queries' else POOL}.npy"
        if not path.exists():
            np.save(path, make())
        pools[name] = np.load(path)
    return pools


def demo_sets(pools: dict[str, np.ndarray], size: int) -> tuple[np.ndarray, np.ndarray]:
    """``size`` demonstration states: size/2 expert + size/2 negative, seeded subsample."""
    rng = np.random.default_rng(size)
    half = size // 2
    return (pools["expert"][rng.choice(len(pools["expert"]), half, replace=False)],
            pools["negative"][rng.choice(len(pools["negative"]), size - half, replace=False)])


def rss_mb() -> float:
    """Current resident set size of this process, MB."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def exact_nbytes(cor: ConstraintReward) -> int:
    """Bytes of the exact method's arrays: standardised points + the fused kernel's layout."""
    total = 0
    for demo in (cor.expert, cor.negative):
        layout = demo.fused_layout()
        total += demo.points.numel() * demo.points.element_size() + layout.points_t.nbytes + layout.sq_norms.nbytes
    return total


def timed(fn, *args, repeats: int = 1) -> tuple[object, float, float]:
    """(result, best wall seconds, best process CPU seconds) over ``repeats`` calls."""
    best_wall = best_cpu = float("inf")
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn(*args)
        best_wall, best_cpu = min(best_wall, time.perf_counter() - w0), min(best_cpu, time.process_time() - c0)
    return out, best_wall, best_cpu


def cor_from_log_sums(log_e: np.ndarray, log_n: np.ndarray, n_e: int, n_n: int) -> np.ndarray:
    """CoR (kernel-ratio) from log kernel *sums* over sets of n_e / n_n states."""
    return 1.0 / (1.0 + np.exp((log_n - np.log(n_n)) - (log_e - np.log(n_e))))


def error_stats(values: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    err = np.abs(values - reference)
    return {"mean": float(err.mean()), "p99": float(np.quantile(err, 0.99)), "max": float(err.max())}


def run_size(env_id: str, pools: dict[str, np.ndarray], size: int, args: argparse.Namespace) -> dict:
    expert, negative = demo_sets(pools, size)
    queries = pools["queries"]
    row: dict = {"env": env_id, "size": size, "dim": int(expert.shape[1]), "queries": len(queries)}
    threads = torch.get_num_threads()

    # ---- exact: values cached (1M states x 10k queries is slow), speed on a subset.
    cache = args.cache / f"exact_{env_id}_{size}_{len(queries)}.npy"
    rss0 = rss_mb()
    def build_exact() -> ConstraintReward:
        cor = ConstraintReward(expert, negative, method="exact")
        cor.expert.fused_layout(), cor.negative.fused_layout()  # built on first use otherwise
        return cor

    exact, build_s, _ = timed(build_exact)
    exact(queries[:64])  # compile / lay out outside the timing
    n_time = len(queries) if size <= 100_000 else min(args.exact_time_queries, len(queries))
    ref_sub, wall, cpu = timed(exact, queries[:n_time], repeats=2 if size <= 100_000 else 1)
    row["exact"] = {"build_s": build_s, "qps_wall": n_time / wall, "qps_cpu": n_time / cpu * threads,
                    "timed_queries": n_time,
                    "array_mb": exact_nbytes(exact) / 2**20,
                    "rss_delta_mb": rss_mb() - rss0}
    if cache.exists():
        reference = np.load(cache)
    else:
        reference = ref_sub if n_time == len(queries) else exact(queries)
        np.save(cache, reference)
    if size <= 100_000:  # float32 exact against a float64 evaluation of the same formula
        n_ref = min(len(queries), 2000 if size <= 10_000 else 500)
        ref64 = ConstraintReward(expert, negative, method="exact", dtype=torch.float64)(queries[:n_ref])
        row["exact"]["float32_vs_float64"] = error_stats(reference[:n_ref], ref64)
    del exact

    # ---- knn
    rss0 = rss_mb()
    knn, build_s, _ = timed(lambda: ConstraintReward(expert, negative, method="knn", knn_probe=args.probe,
                                                     max_error=args.max_error))
    knn(queries[:64])
    values, wall, cpu = timed(knn, queries, repeats=3)
    torch.set_num_threads(1)
    _, wall1, _ = timed(knn, queries, repeats=2)
    torch.set_num_threads(threads)
    index = knn._knn
    row["knn"] = {"build_s": build_s, "qps_wall": len(queries) / wall, "qps_cpu": len(queries) / cpu * threads,
                  "qps_wall_1thread": len(queries) / wall1,
                  "clusters": [index["expert"].num_clusters, index["negative"].num_clusters],
                  "probe": knn.knn_probe,
                  "max_error_budget": args.max_error if args.probe is None else None,
                  "calibration": None if knn.knn_calibration is None else
                  {str(p): e for p, e in knn.knn_calibration.items()},
                  "index_mb": sum(i.nbytes() for i in index.values()) / 2**20,
                  "rss_delta_mb": rss_mb() - rss0,
                  "error": error_stats(values, reference)}
    # The tails the second-order one replaces: plain truncation and count * K(x, centroid), at
    # the fixed near field (probe 0 would leave truncation nothing to sum).
    x = knn._standardise(torch.as_tensor(queries, dtype=torch.float64)).numpy()
    tail_probe = args.probe or 2
    row["knn"]["tail_probe"] = tail_probe
    for tail in ("none", "centroid"):
        log_e = index["expert"].log_kernel_sums(x, 1.0, tail_probe, tail)
        log_n = index["negative"].log_kernel_sums(x, 1.0, tail_probe, tail)
        row["knn"][f"error_tail_{tail}"] = error_stats(cor_from_log_sums(log_e, log_n, len(expert), len(negative)),
                                                       reference)
    if args.ab_old is not None:
        row["ab_1thread"] = ab_old_new(knn, x, reference, len(expert), len(negative), args.ab_old)
    print(json.dumps(row), flush=True)
    return row


def ab_old_new(knn: ConstraintReward, x: np.ndarray, reference: np.ndarray, n_e: int, n_n: int,
               old_source: Path, old_probe: int = 2, rounds: int = 3) -> dict:
    """Queries/s (best of ``rounds``, interleaved old / new, one thread) and errors of the old
    knn kernel (``old_source``, a cor_knn.py of another checkout, at ``old_probe``) against
    this one at its chosen probe, both on the same partition (the saved index) and queries."""
    spec = importlib.util.spec_from_file_location("cor_knn_old", old_source)
    assert spec is not None and spec.loader is not None
    old_module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(old_module)
    new = knn._knn
    points = {name: knn._demo(name).points.to(torch.float32).numpy() for name in new}
    old = {name: old_module.ClusterIndex.from_state_dict(new[name].state_dict(), points[name]) for name in new}
    runs = {"old": (old, old_probe), "new": (new, knn.knn_probe)}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    best = {name: float("inf") for name in runs}
    values = {}
    try:
        for name, (index, probe) in runs.items():  # compile outside the timing
            index["expert"].log_kernel_sums(x[:64], 1.0, probe)
        for _ in range(rounds):
            for name, (index, probe) in runs.items():
                t0 = time.perf_counter()
                log_e = index["expert"].log_kernel_sums(x, 1.0, probe)
                log_n = index["negative"].log_kernel_sums(x, 1.0, probe)
                best[name] = min(best[name], time.perf_counter() - t0)
                values[name] = cor_from_log_sums(log_e, log_n, n_e, n_n)
    finally:
        torch.set_num_threads(threads)
    return {name: {"probe": probe, "qps": len(x) / best[name], "error": error_stats(values[name], reference)}
            for name, (_, probe) in runs.items()} | {"load_avg": os.getloadavg()}


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for env_id, marker in zip([*DRIVERS, CLUSTERED], "os^"):
        sel = sorted((r for r in rows if r["env"] == env_id), key=lambda r: r["size"])
        if not sel:
            continue
        sizes = [r["size"] for r in sel]
        for method, colour in (("exact", "C0"), ("knn", "C1")):
            axes[0].plot(sizes, [1e6 / r[method]["qps_cpu"] for r in sel], marker=marker, color=colour,
                         label=f"{method}, {env_id} ({sel[0]['dim']}-dim)")
            axes[1].plot(sizes, [r[method]["build_s"] for r in sel], marker=marker, color=colour,
                         label=f"{method}, {env_id}")
    axes[0].set(xscale="log", yscale="log", xlabel="demonstration states",
                ylabel="us per query (process CPU time / threads)", title="CoR query cost")
    axes[1].set(xscale="log", yscale="log", xlabel="demonstration states", ylabel="seconds", title="build time")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", default=f"RCCar-v0,Racing-v0,{CLUSTERED}")
    parser.add_argument("--sizes", default="10000,100000,1000000")
    parser.add_argument("--queries", type=int, default=10_000)
    parser.add_argument("--probe", type=int, default=None, help="fixed knn near field (default: from --max-error)")
    parser.add_argument("--max-error", type=float, default=0.01, help="knn's budget of max |CoR error|")
    parser.add_argument("--ab-old", type=Path, default=None, help="an old cor_knn.py to time against (A/B)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--exact-time-queries", type=int, default=1000)
    parser.add_argument("--cache", type=Path, default=Path("/tmp/mixgail_cor_bench"))
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "cor_scale.json")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    args.cache.mkdir(parents=True, exist_ok=True)
    load_at_start = os.getloadavg()
    rows = []
    for env_id in args.envs.split(","):
        pools = load_pools(env_id, args.cache, args.queries)
        for size in (int(s) for s in args.sizes.split(",")):
            rows.append(run_size(env_id, pools, size, args))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    result = {"threads": args.threads, "cpu": os.cpu_count(), "load_avg_at_start": load_at_start,
              "load_avg_at_end": os.getloadavg(),
              "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "rows": rows,
              "note": "taken on a shared 2-core machine under contention; qps_cpu = queries per "
                      "CPU-second of the process x threads"}
    args.out.write_text(json.dumps(result, indent=2))
    plot(rows, args.out.with_suffix(".png"))
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
