"""GAIL and MixGAIL with TRPO (the paper's) against PPO at matched settings: scaled
performance (final, max, first step at 0.95) and training throughput, on Pendulum-v1 and
RCCar-v0. Writes bench/results/optimizer_compare.json (rewritten after every run).

The datasets are the experiment presets' (``mixgail experiment table1 --env Pendulum-v1``,
``mixgail experiment table3 --env mixgail/RCCar-v0`` make them under runs/.../data): GAIL
uses the expert set of the base size, MixGAIL the expert and negative halves. Every other
setting is AdversarialConfig's default plus the preset's per-env training defaults (no BC
pretraining, so that the policy optimiser does the learning). TRPO and PPO runs of the same
configuration are queued next to each other, so with ``--workers 2`` each pair runs side by
side under the same load. A run whose directory under ``--runs-dir`` holds its figures
(figures.json, written when it finished) is not run again, so that a larger ``--seeds`` adds
seeds to an earlier measurement.

    python bench/optimizer_compare.py [--seeds 2] [--pendulum-steps 200000] [--rccar-steps 100000]
        [--pendulum-seeds N] [--rccar-seeds N] [--pendulum-data runs/pendulum_table1/data] [--rccar-data runs/rccar_table3/data]
        [--workers 2] [--runs-dir /tmp/optimizer_compare]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import multiprocessing
import os
import platform
import time
from pathlib import Path

DATA = {
    # env: {method: (expert dataset, negative dataset or None)}
    "Pendulum-v1": {"gail": ("expert_4510", None), "mixgail": ("expert_2272", "negative_2249")},
    "mixgail/RCCar-v0": {"gail": ("expert_4510", None), "mixgail": ("expert_2255", "negative_2255")},
}
OPTIMIZERS = ("trpo", "ppo")
THRESHOLD = 0.95


def run_one(job: dict) -> dict:
    """Train one (env, method, optimiser, seed) into ``job['out']``; its figures."""
    from mixgail.data.demonstrations import load_demonstrations
    from mixgail.experiments.presets import DEFAULT_TRAIN
    from mixgail.trainers.adversarial import AdversarialTrainer
    from mixgail.trainers.config import AdversarialConfig

    env = job["env"]
    expert = load_demonstrations(job["expert"], env=env, label="expert")
    negative = load_demonstrations(job["negative"], env=env, label="negative") if job["negative"] else None
    config = AdversarialConfig(
        algo=job["method"], env=env, steps=job["steps"], seed=job["seed"], optimizer=job["optimizer"],
        expert=job["expert"], negative=job["negative"] or "", torch_threads=1, **DEFAULT_TRAIN.get(env, {}),
    )
    load_before = os.getloadavg()[0]
    started = time.perf_counter()
    trainer = AdversarialTrainer(config, expert, negative, job["out"])
    trainer.train()
    wall = time.perf_counter() - started
    row = {
        "env": env, "method": job["method"], "optimizer": job["optimizer"], "seed": job["seed"],
        "env_steps": trainer.env_steps, **figures(Path(job["out"])),
        "train_env_steps_per_s": round(trainer.env_steps / trainer.elapsed),
        "wall_s": round(wall, 1),
        "load_avg_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }  # fmt: skip
    (Path(job["out"]) / "figures.json").write_text(json.dumps(row) + "\n")
    return row


def figures(run_dir: Path) -> dict:
    """Scores and the policy step's cost, from a run's progress.csv."""
    with (run_dir / "progress.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    evals = [(float(r["env_steps"]), float(r["scaled_performance"])) for r in rows
             if r["scaled_performance"] not in ("", "nan")]  # fmt: skip
    policy_s = [float(r["time/policy_s"]) for r in rows if r.get("time/policy_s") not in (None, "", "nan")]
    return {
        "final_scaled": evals[-1][1], "max_scaled": max(score for _, score in evals),
        "hitting_time": next((steps for steps, score in evals if score >= THRESHOLD), None),
        # Seconds per iteration of the policy step alone (time/policy_s: advantages + step).
        "policy_step_s": round(sum(policy_s) / len(policy_s), 4),
    }  # fmt: skip


def summarise(rows: list[dict]) -> list[dict]:
    """Seed means per (env, method, optimiser)."""
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for row in rows:
        groups.setdefault((row["env"], row["method"], row["optimizer"]), []).append(row)
    out = []
    for (env, method, optimizer), group in sorted(groups.items()):
        hits = [r["hitting_time"] for r in group]
        out.append({
            "env": env, "method": method, "optimizer": optimizer, "seeds": sorted(r["seed"] for r in group),
            "final_scaled_mean": round(sum(r["final_scaled"] for r in group) / len(group), 3),
            "max_scaled_mean": round(sum(r["max_scaled"] for r in group) / len(group), 3),
            "final_scaled": [round(r["final_scaled"], 3) for r in group],
            "hitting_times": hits,
            "train_env_steps_per_s_mean": round(sum(r["train_env_steps_per_s"] for r in group) / len(group)),
            "policy_step_s_mean": round(sum(r["policy_step_s"] for r in group) / len(group), 4),
        })  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--pendulum-seeds", type=int, default=None, help="default: --seeds")
    parser.add_argument("--rccar-seeds", type=int, default=None, help="default: --seeds")
    parser.add_argument("--pendulum-steps", type=int, default=200_000)
    parser.add_argument("--rccar-steps", type=int, default=100_000)
    parser.add_argument("--pendulum-data", type=Path, default=Path("runs/pendulum_table1/data"))
    parser.add_argument("--rccar-data", type=Path, default=Path("runs/rccar_table3/data"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--runs-dir", type=Path, default=Path("/tmp/optimizer_compare"))
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "optimizer_compare.json")
    args = parser.parse_args()

    budget = {"Pendulum-v1": args.pendulum_steps, "mixgail/RCCar-v0": args.rccar_steps}
    data = {"Pendulum-v1": args.pendulum_data, "mixgail/RCCar-v0": args.rccar_data}
    seeds = {"Pendulum-v1": args.pendulum_seeds or args.seeds, "mixgail/RCCar-v0": args.rccar_seeds or args.seeds}
    jobs = []
    for seed in range(max(seeds.values())):
        for env, methods in DATA.items():
            if seed >= seeds[env]:
                continue
            for method, (expert, negative) in methods.items():
                for optimizer in OPTIMIZERS:  # A/B next to each other
                    jobs.append({
                        "env": env, "method": method, "optimizer": optimizer, "seed": seed, "steps": budget[env],
                        "expert": str(data[env] / expert), "negative": str(data[env] / negative) if negative else None,
                        "out": str(args.runs_dir / env.replace("/", "_") / f"{method}-{optimizer}" / f"seed_{seed}"),
                    })  # fmt: skip
    done = [Path(job["out"]) / "figures.json" for job in jobs]
    rows: list[dict] = [json.loads(path.read_text()) for path in done if path.exists()]
    todo = [job for job, path in zip(jobs, done, strict=True) if not path.exists()]
    reused = len(rows)
    started = time.perf_counter()

    def write() -> None:
        result = {
            "what": "GAIL / MixGAIL with TRPO vs PPO (AdversarialConfig defaults otherwise; no BC)",
            "threshold": THRESHOLD, "budgets": budget, "seeds": seeds, "workers": args.workers,
            "datasets": {env: {m: list(d) for m, d in methods.items()} for env, methods in DATA.items()},
            "cpu": os.cpu_count(), "machine": platform.processor() or platform.machine(),
            "runs_reused": reused, "wall_s_new_runs": round(time.perf_counter() - started, 1),
            "load_avg_at_end": os.getloadavg(), "complete": len(rows) == len(jobs),
            "summary": summarise(rows), "runs": sorted(rows, key=lambda r: (r["env"], r["method"], r["optimizer"], r["seed"])),
        }  # fmt: skip
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")

    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        for row in pool.imap_unordered(run_one, todo):
            rows.append(row)
            print(json.dumps(row), flush=True)
            write()
    write()
    for row in summarise(rows):
        print(f"{row['env']:18s} {row['method']:8s} {row['optimizer']:5s} final {row['final_scaled_mean']:.3f} "
              f"max {row['max_scaled_mean']:.3f} hit {row['hitting_times']} {row['train_env_steps_per_s_mean']} steps/s "
              f"policy step {row['policy_step_s_mean']:.3f} s")
    if not math.isfinite(sum(r["final_scaled"] for r in rows)):
        raise SystemExit("a run ended with a non-finite score")


if __name__ == "__main__":
    main()
