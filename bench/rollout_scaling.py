"""Rollout workers (issue 17): env steps/s of MixGAIL training on Torcs-v0 and Racing-v0 with
1 and 2 local workers, the learner's own time per env step, and where a cluster saturates.

Four trainers per env live side by side, with Table I's data sizes: the learner's own env (0
workers, the default), 1 worker and 2 workers with the env's preset settings (Torcs-v0: 8
sub-envs x 256 steps, Racing-v0: 16 x 256), and 2 workers with twice the sub-envs for half the
steps (Torcs-v0: 16 x 128). The last is the same batch per iteration, so the same learner work,
but each worker steps as many sub-envs as the single worker does; with the preset's sub-envs
split in two, each worker's fixed cost per batched step (policy forward pass, info dict, loop)
is paid per half as many env steps (bench/controller_cost.py, docs/scaling.md). After a warm-up
their iterations are timed interleaved (0, 1, 2, 2', 0, 1, 2, 2', ...), because this host is
shared and noisy: each round sees about the same load. Per configuration:

- rollout rate: env steps per second of the rollout phase (weights out, collection,
  batches back, concatenation, normaliser update): what the workers parallelise; ``speedup``
  is the 2-worker rate over the 1-worker rate with the preset's sub-envs (target on Torcs-v0:
  >= 1.7), ``speedup_doubled_envs`` the same with twice the sub-envs for the 2 workers;
- training rate: env steps per second of whole iterations (the learner's steps included);
- learner time per env step: discriminator, rewards (-log D, CoR), TRPO step and critic fits,
  which run in the learner whatever the workers; and the transport per env step (rollout
  phase minus the slowest worker's own collection).

CPU accounting (Linux /proc), for the runs with workers: the CPU seconds of the worker
processes and of the simulators (every other process under the bench) over each timed
iteration, as cores busy during its rollout phase. They run only in the rollout phase; the
learner waits on them then, except for the transport, which counts as one busy core. One worker
keeping U cores busy bounds the 2-worker speedup on this machine at ``os.cpu_count() / U``
(``speedup_bound``): 2 workers cannot use more cores than there are. Only meaningful on a quiet
machine: under load the processes wait for a core, and U reads low.

The model (stated in the JSON and printed): with W workers of B_w sub-envs each (num_envs =
W * B_w, T steps), an iteration of S = T * W * B_w env steps takes S / (W * r_w) for the
rollout (r_w: one worker's own rate) plus S * c in the learner (c: learner + transport time per
env step), so the rate is 1 / (1 / (W * r_w) + c): it saturates at 1 / c, half of it at
W = 1 / (c * r_w) workers, and is learner-bound beyond. For a 64-core cluster: W = 63 (one core
for the learner). Evaluation (in the learner, every eval_every steps) is left out here.

    python bench/rollout_scaling.py [--rounds 12] [--envs Torcs-v0,Racing-v0] [--note TEXT]

Prints the figures and the load average, writes bench/results/rollout_scaling.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import torch

from mixgail.data.collect import collect
from mixgail.experiments.presets import DEFAULT_TRAIN
from mixgail.trainers.adversarial import AdversarialTrainer
from mixgail.trainers.config import AdversarialConfig

EXPERT_PAIRS, NEGATIVE_PAIRS = 6147, 6085  # Table I on Racing-v0 / Torcs-v0 (README)
LEARNER_PHASES = ("discriminator", "rewards", "policy", "critics")
# name: (rollout workers, sub-envs per preset sub-env, and the rollout's steps divided by the same)
CONFIGS = {"own_env": (0, 1), "workers_1": (1, 1), "workers_2": (2, 1), "workers_2_doubled_envs": (2, 2)}
CORES = 64


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


_TICK = os.sysconf("SC_CLK_TCK")


def _tree_cpu() -> dict[str, float]:
    """CPU seconds (user + system) so far of this process ("learner"), the Python processes
    below it ("workers": the rollout workers, children of a forkserver or of this process) and
    every other process below it ("sims": TORCS and its helpers)."""
    me = os.getpid()
    parent, cpu, python = {}, {}, set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                if b"python" in f.read().split(b"\0", 1)[0]:
                    python.add(int(entry))
        except OSError:  # the process ended while we looked
            continue
        parent[int(entry)] = int(fields[1])  # field 4, ppid (fields counted after the comm)
        cpu[int(entry)] = (int(fields[11]) + int(fields[12])) / _TICK  # fields 14-15, utime + stime

    def under_me(pid: int) -> bool:
        while pid > 1:
            pid = parent.get(pid, 0)
            if pid == me:
                return True
        return False

    out = {"learner": cpu.get(me, 0.0), "workers": 0.0, "sims": 0.0}
    for pid, seconds in cpu.items():
        if pid != me and under_me(pid):
            out["workers" if pid in python else "sims"] += seconds
    return out


def _trainers(env: str, expert, negative) -> dict[str, AdversarialTrainer]:
    preset = DEFAULT_TRAIN[env]
    out = {}
    for name, (workers, factor) in CONFIGS.items():
        config = AdversarialConfig(
            algo="mixgail", env=env, steps=10**12, seed=0, num_envs=preset["num_envs"] * factor,
            rollout_steps=preset["rollout_steps"] // factor, eval_every=10**12, eval_episodes=1,
            rollout_workers=workers,
        )  # fmt: skip
        out[name] = AdversarialTrainer(config, expert, negative)
    return out


def _rollout_cores(cpu: dict[str, float], t: dict[str, float]) -> dict[str, float]:
    """Cores busy during the rollout phase of a run with workers (see the module docstring)."""
    # The learner waits on the workers except in the transport (weights out, batches in and
    # concatenated), which counts as one busy core.
    parts = {"learner": t["rollout"] - t["workers"], "workers": cpu["workers"], "sims": cpu["sims"]}
    out = {k: round(v / t["rollout"], 3) for k, v in parts.items()}
    out["total"] = round(sum(parts.values()) / t["rollout"], 3)
    return out


def measure(env: str, rounds: int, warmup: int) -> dict:
    print(f"{env}: collecting {EXPERT_PAIRS:,} expert and {NEGATIVE_PAIRS:,} negative pairs", flush=True)
    expert = collect(env, "scripted", EXPERT_PAIRS, "expert", seed=0, num_envs=4)
    negative = collect(env, "scripted", NEGATIVE_PAIRS, "negative", seed=1, noise=1.0, num_envs=4,
                       score_reference=False)
    trainers = _trainers(env, expert, negative)
    steps_per_iteration = trainers["own_env"].config.iteration_steps
    assert all(t.config.iteration_steps == steps_per_iteration for t in trainers.values())
    totals = {name: {"wall": 0.0, "rollout": 0.0, "workers": 0.0, "learner": 0.0} for name in CONFIGS}
    cpu_totals = {name: {"learner": 0.0, "workers": 0.0, "sims": 0.0} for name in CONFIGS}
    load_before = _load()
    try:
        for round_ in range(warmup + rounds):
            for w, trainer in trainers.items():
                cpu_before = _tree_cpu()
                started = time.perf_counter()
                stats = trainer.iterate()
                wall = time.perf_counter() - started
                cpu_after = _tree_cpu()
                if round_ < warmup:  # numba, torch and TORCS first calls
                    continue
                for part in cpu_totals[w]:
                    cpu_totals[w][part] += cpu_after[part] - cpu_before[part]
                t = totals[w]
                t["wall"] += wall
                t["rollout"] += stats["time/rollout_s"]
                t["workers"] += stats.get("time/workers_s", stats["time/rollout_s"])
                t["learner"] += sum(stats[f"time/{phase}_s"] for phase in LEARNER_PHASES)
    finally:
        for trainer in trainers.values():
            trainer.close()
    load_after = _load()
    steps = rounds * steps_per_iteration
    per = {}
    for name, t in totals.items():
        w = CONFIGS[name][0]
        per[name] = {
            "num_envs": trainers[name].config.num_envs,
            "rollout_steps": trainers[name].config.rollout_steps,
            "rollout_env_steps_per_s": round(steps / t["rollout"]),
            "training_env_steps_per_s": round(steps / t["wall"]),
            "worker_env_steps_per_s": round(steps / t["workers"]) if w else None,
            "learner_us_per_env_step": round(1e6 * t["learner"] / steps, 2),
            "transport_us_per_env_step": round(1e6 * (t["rollout"] - t["workers"]) / steps, 2) if w else None,
            # Without workers the learner's stepping and its own phases share one process.
            "rollout_cores": _rollout_cores(cpu_totals[name], t) if w else None,
        }
    one, two, doubled = per["workers_1"], per["workers_2"], per["workers_2_doubled_envs"]
    cores = os.cpu_count() or 1
    # The model's parameters: one worker's own rate with a worker's share of the envs (the
    # 1-worker run holds them all), and the learner's serial cost per env step with the
    # transport of the 2-worker run.
    r_w = one["worker_env_steps_per_s"]
    c = (two["learner_us_per_env_step"] + two["transport_us_per_env_step"]) * 1e-6
    workers_at_cores = CORES - 1

    def rate(workers: int) -> float:
        return 1.0 / (1.0 / (workers * r_w) + c)

    return {
        "env": env,
        "num_envs": trainers["own_env"].config.num_envs,
        "rollout_steps": trainers["own_env"].config.rollout_steps,
        "expert_pairs": expert.num_pairs,
        "negative_pairs": negative.num_pairs,
        "rounds": rounds,
        "env_steps_per_config": steps,
        **per,
        "speedup": round(two["rollout_env_steps_per_s"] / one["rollout_env_steps_per_s"], 3),
        "speedup_doubled_envs": round(doubled["rollout_env_steps_per_s"] / one["rollout_env_steps_per_s"], 3),
        "speedup_bound": round(min(2.0, cores / one["rollout_cores"]["total"]), 3),
        "training_speedup": round(two["training_env_steps_per_s"] / one["training_env_steps_per_s"], 3),
        "training_speedup_doubled_envs": round(
            doubled["training_env_steps_per_s"] / one["training_env_steps_per_s"], 3),
        "model": {
            "worker_env_steps_per_s": r_w,
            "learner_s_per_env_step": c,
            "saturation_env_steps_per_s": round(1.0 / c),
            "half_saturation_workers": round(1.0 / (c * r_w), 2),
            f"env_steps_per_s_at_{CORES}_cores": round(rate(workers_at_cores)),
            f"learner_share_at_{CORES}_cores": round(c * rate(workers_at_cores), 3),
            "formula": "rate(W) = 1 / (1 / (W * r_w) + c), W workers of num_envs sub-envs each; "
                       f"{CORES} cores = {workers_at_cores} workers + the learner",
        },
        "load_avg_before": load_before,
        "load_avg_after": load_after,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=12, help="timed iterations per configuration")
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--envs", default="Torcs-v0,Racing-v0")
    parser.add_argument("--note", default="", help="what else ran on the machine (recorded in the JSON)")
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "rollout_scaling.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    result: dict = {
        "command": "python3 bench/rollout_scaling.py " + " ".join(sys.argv[1:]),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}",
        "note": args.note,
        "target_torcs_speedup": 1.7,
        "envs": {},
    }
    for name in args.envs.split(","):
        env = f"mixgail/{name.strip()}"
        if env == "mixgail/Torcs-v0":
            from mixgail.envs.torcs.install import unavailable_reason

            reason = unavailable_reason()
            if reason is not None:
                print(f"{env}: skipped ({reason})")
                result["envs"][env] = {"skipped": reason}
                continue
        r = measure(env, args.rounds, args.warmup)
        result["envs"][env] = r
        print(f"{env} ({r['num_envs']} sub-envs x {r['rollout_steps']} steps; load average "
              f"{r['load_avg_before']} -> {r['load_avg_after']}):")
        names = {"own_env": "own env", "workers_1": "1 worker", "workers_2": "2 workers",
                 "workers_2_doubled_envs": "2 workers"}
        labels = {key: f"{name} ({r[key]['num_envs']} x {r[key]['rollout_steps']})" for key, name in names.items()}
        for key, label in labels.items():
            p = r[key]
            print(f"  {label:20s} rollout {p['rollout_env_steps_per_s']:>8,} env steps/s, training "
                  f"{p['training_env_steps_per_s']:>7,}/s, learner {p['learner_us_per_env_step']:.1f} us/step"
                  + (f", transport {p['transport_us_per_env_step']:.1f} us/step" if p["transport_us_per_env_step"]
                     is not None else ""))
        m = r["model"]
        for key in ("workers_1", "workers_2", "workers_2_doubled_envs"):
            c, label = r[key]["rollout_cores"], labels[key]
            print(f"  {label:20s} cores busy in the rollout: {c['total']:.2f} (learner {c['learner']:.2f}, "
                  f"workers {c['workers']:.2f}, simulators {c['sims']:.2f})")
        print(f"  speedup 2 vs 1 worker, same sub-envs: rollout {r['speedup']:.2f}x, training "
              f"{r['training_speedup']:.2f}x; bound on {os.cpu_count()} cores from the 1-worker rollout's "
              f"cores: {r['speedup_bound']:.2f}x")
        print(f"  speedup 2 vs 1 worker, twice the sub-envs for half the steps (same batch): rollout "
              f"{r['speedup_doubled_envs']:.2f}x, training {r['training_speedup_doubled_envs']:.2f}x")
        print(f"  model: saturates at {m['saturation_env_steps_per_s']:,} env steps/s (learner-bound), half of it "
              f"at {m['half_saturation_workers']} workers; {CORES} cores: {m[f'env_steps_per_s_at_{CORES}_cores']:,} "
              f"env steps/s, learner {100 * m[f'learner_share_at_{CORES}_cores']:.0f}% of the time")
    torcs = result["envs"].get("mixgail/Torcs-v0", {})
    if "speedup" in torcs:
        target = result["target_torcs_speedup"]
        result["meets_target"] = torcs["speedup"] >= target
        result["meets_target_doubled_envs"] = torcs["speedup_doubled_envs"] >= target
        doubled = torcs["workers_2_doubled_envs"]
        for key, what in (("", f"the preset's {torcs['num_envs']} sub-envs"),
                          ("_doubled_envs", f"{doubled['num_envs']} sub-envs x {doubled['rollout_steps']} steps")):
            print(f"target 2 workers >= 1.7x one on Torcs-v0 with {what}: "
                  f"{'met' if result['meets_target' + key] else 'NOT met'} ({torcs['speedup' + key]:.2f}x; "
                  f"load average {torcs['load_avg_before']} -> {torcs['load_avg_after']})")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
