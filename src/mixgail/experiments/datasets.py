"""The demonstration data of an experiment, made once and shared by all its runs.

- Expert data: the env's scripted driver (the stand-in for the paper's human driver and PPO
  expert) for the built-in envs, or a given expert policy checkpoint.
- Negative data, as the paper makes it: drives of an *under-trained* policy that end in a
  crash. A short PPO run on the true reward writes checkpoints; each is evaluated, and the
  one that gets furthest while still crashing in most episodes is kept (it crashes where the
  task is hard, e.g. in corners, which is what CoR should learn to avoid). Only its episodes
  that end in a crash are kept (``crashed_only``).

Everything lands in ``DIR/data``; files that exist are reused, so sweeps and reruns share
them. ``DIR/data/negative_source.json`` records which checkpoint made the negatives and why.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mixgail.checkpoint import atomic_write_text
from mixgail.data.collect import collect
from mixgail.data.demonstrations import load_demonstrations, save_demonstrations
from mixgail.errors import MixgailError

Log = Callable[[str], None]


def expert_dataset(env: str, pairs: int, data_dir: Path, seed: int = 1000, policy: str = "scripted",
                   log: Log = print, env_kwargs: dict | None = None) -> Path:
    """``data_dir/expert_<pairs>``: exactly ``pairs`` expert pairs (made if missing)."""
    path = data_dir / f"expert_{pairs}"
    if not path.exists():
        log(f"collecting {pairs:,} expert pairs on {env} ({policy})")
        demos = collect(env, policy, pairs, "expert", seed=seed, num_envs=8, deterministic=policy != "scripted",
                        env_kwargs=env_kwargs)
        save_demonstrations(demos, path)
    return path


def negative_source(env: str, data_dir: Path, train_steps: int, seed: int = 2000, log: Log = print,
                    env_kwargs: dict | None = None) -> Path:
    """An under-trained policy checkpoint that crashes (made once; see the module doc)."""
    from mixgail.evaluation import evaluate
    from mixgail.nets.policy import Policy
    from mixgail.trainers.rl import ExpertConfig, train_expert

    record = data_dir / "negative_source.json"
    if record.exists():
        chosen = Path(json.loads(record.read_text())["checkpoint"])
        if chosen.exists():
            return chosen
    run = data_dir / "undertrained_ppo"
    log(f"training an under-trained PPO policy on {env} for {train_steps:,} steps (negative demonstrations)")
    config = ExpertConfig(
        # Fine-grained checkpoints: on an easy course PPO goes from crashing to driving it in a
        # few thousand steps, and the interesting negatives lie in between.
        env=env, algo="ppo", steps=train_steps, seed=seed, checkpoint_every=max(train_steps // 30, 1),
        eval_every=train_steps, eval_episodes=4, env_kwargs=dict(env_kwargs or {}),
    )
    train_expert(config, run, resume=(run / "config.json").exists() and not (run / "policy.pt").exists())
    candidates = []
    for ckpt in sorted((run / "checkpoints").glob("policy_*.pt"), key=lambda p: int(p.stem.split("_")[1])):
        policy = Policy.load(ckpt, env_id=env)
        # Choosing the source is not scoring: its own 8 start states, not the evaluation ones.
        result = evaluate(env, policy, range(seed + 1, seed + 9), env_kwargs=env_kwargs)
        crash = _crash_rate(result)
        candidates.append({"checkpoint": str(ckpt), "return_mean": float(result["return_mean"]), "crash_rate": crash})
    if not candidates:
        raise MixgailError(f"{run}: the PPO run wrote no checkpoints")
    crashing = [c for c in candidates if c["crash_rate"] >= 0.5]
    chosen = max(crashing, key=lambda c: c["return_mean"]) if crashing else candidates[0]
    reason = (
        "the furthest-driving checkpoint that still crashes in >= 50% of its evaluation episodes"
        if crashing else "no checkpoint crashed in >= 50% of episodes; the earliest one was taken"
    )
    atomic_write_text(record, json.dumps({**chosen, "reason": reason, "candidates": candidates}, indent=2) + "\n")
    log(f"negative source: {Path(chosen['checkpoint']).name} (return {chosen['return_mean']:.3f}, "
        f"crash rate {chosen['crash_rate']:.2f})")
    return Path(chosen["checkpoint"])


def _crash_rate(result: dict) -> float:
    """Fraction of evaluation episodes that crashed, from whichever key the env reports."""
    for key in ("crash_rate", "crashed_mean", "collision_mean"):
        if key in result:
            return float(result[key])
    if "collisions_mean" in result:  # a count per episode (Racing-v0)
        return float(np.mean(np.asarray(result.get("collisions", [result["collisions_mean"]])) > 0))
    return 0.0


def negative_dataset(env: str, pairs: int, data_dir: Path, train_steps: int, seed: int = 3000,
                     log: Log = print, env_kwargs: dict | None = None) -> Path:
    """``data_dir/negative_<pairs>``: exactly ``pairs`` pairs from crashing drives."""
    path = data_dir / f"negative_{pairs}"
    if not path.exists():
        source = negative_source(env, data_dir, train_steps, log=log, env_kwargs=env_kwargs)
        log(f"collecting {pairs:,} negative pairs (crashed episodes only) from {source.name}")
        demos = collect(env, str(source), pairs, "negative", seed=seed, crashed_only=True, num_envs=8,
                        env_kwargs=env_kwargs)
        save_demonstrations(demos, path)
    return path


def describe(path: Path) -> str:
    demos = load_demonstrations(path)
    return (f"{path.name}: {demos.num_pairs:,} pairs, {demos.num_episodes} episodes, "
            f"mean return {demos.mean_return:.3f}, crash rate {demos.crash_rate:.2f}")
