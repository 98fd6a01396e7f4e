"""mixgail against a peer library at matched settings: imitation 1.0.1's GAIL, then mixgail's
GAIL and MixGAIL beside it, on Pendulum-v1 (issue 32, item 3).

What is measured, per run (one method, one seed, a fresh process each):

- **env steps/s**: env steps of the training loop / its wall seconds, evaluations left out
  (rollout, discriminator steps, rewards, PPO update, value fits, the library's own logging);
- **peak RSS** (MiB): the run process's ``ru_maxrss``;
- **scaled performance** ``(R - R_random) / (R_expert - R_random)`` of the deterministic policy
  (mean action, normaliser frozen) every ``--eval-every`` env steps, one episode per reset seed
  1,000,000..1,000,009 (mixgail's protocol, docs/evaluation.md), R_expert / R_random the expert
  dataset's score reference: the same scale for both libraries, so the figures at equal env
  steps compare directly;
- the load average (1, 5, 15 min) before and after each run.

How: imitation needs gymnasium 0.29 and stable-baselines3 2.2.1, so it runs in a venv of its
own (``--peer-python``) through bench/peer/imitation_side.py; this script checks that venv's
imitation version (a one-line error and exit status 2 when it is missing or another version
than ``--peer-version``), makes the data, runs the methods interleaved seed by seed (the order
alternating from seed to seed), scales every evaluation with the one score reference, prints a
table and writes bench/results/peer_imitation.json. Nothing is installed or downloaded here.

The data (both libraries get the same arrays): the swing-up controller's 4,510 expert pairs and
2,255 random-torque negatives of the learning tests (tests/conftest.py, Table I's sizes), with
the controller's score reference. imitation gets the expert pairs as ``Transitions``
(:func:`mixgail.data.to_transitions`, through an .npz file); the negatives are MixGAIL's alone.

Matched (``SETTINGS``): PPO generator on 16 sub-envs x 128 steps = 2,048 env steps a round, 10
epochs of 256-row minibatches, learning rate 3e-4 (actor and value), gamma 0.99, GAE lambda
0.95, clip 0.2, no entropy bonus, gradient-norm clip 0.5, no KL early stop, advantages
standardised per minibatch; Gaussian actor in [-1, 1] action space (Pendulum's [-2, 2]
rescaled), initial log-std -0.5; policy, value and discriminator MLPs 64x64 tanh;
observations of the policy normalised with running statistics (clip 10); discriminator on
(state, action), states standardised with the expert states' mean and std, Adam 3e-4, 4 updates
a round, each on 512 generator pairs of the round's rollout and 512 expert pairs; reward
``-log D(policy)`` = imitation's ``-log sigmoid(-logit)``, not normalised; 1 torch thread, one
thread for BLAS. What cannot be matched is each library's own design (listed in
``UNMATCHED``).

The peer venv, made once by hand outside the repository (the CPU build of torch; imitation
1.0.1 leaves numpy open, its era's numpy 1.26 and the packages that go with it are pinned):

    python3 -m venv /work/peer_venv
    /work/peer_venv/bin/pip install -c constraints.txt torch==2.13.0 imitation==1.0.1
    /work/peer_venv/bin/pip install -c constraints.txt "numpy<2" "pandas<2.3" "scipy<1.14" \
        "matplotlib<3.10" "scikit-learn<1.6" "pyarrow<18" "datasets<3"

Then:

    python3 bench/peer_imitation.py --peer-python /work/peer_venv/bin/python \
        [--peer-version 1.0.1] [--steps 163840] [--seeds 0 1 2] [--eval-every 20480]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PEER_SCRIPT = HERE / "peer" / "imitation_side.py"
ENV_ID = "Pendulum-v1"
TARGET_RATIO = 10.0
"""Issue 32's target: mixgail's env steps/s at least this many times imitation's."""
EXPERT_PAIRS, NEGATIVE_PAIRS = 4510, 2255

SETTINGS: dict[str, Any] = {
    "num_envs": 16, "rollout_steps": 128, "ppo_epochs": 10, "ppo_minibatch": 256, "lr": 3e-4,
    "gamma": 0.99, "lam": 0.95, "ppo_clip": 0.2, "entropy_coef": 0.0, "vf_coef": 0.5, "max_grad_norm": 0.5,
    "hidden": [64, 64], "log_std_init": -0.5, "disc_lr": 3e-4, "disc_minibatch": 512,
    "disc_updates_per_round": 4, "obs_clip": 10.0,
}  # fmt: skip
"""The settings both libraries run with (imitation side: bench/peer/imitation_side.py)."""

UNMATCHED = [
    "value fit: SB3's PPO fits the value net in the same minibatch steps as the policy, one Adam over both "
    "(value loss weight 0.5, one gradient-norm clip over both); mixgail fits its critic after the policy "
    "step with its own Adam, 10 epochs of 256-row minibatches at the same learning rate",
    "order within a round: imitation trains the generator on rewards of the discriminator from before the "
    "round, then steps the discriminator; mixgail steps the discriminator on the new rollout first and "
    "rewards it with the updated one (the paper's Algorithm 1)",
    "observation statistics: SB3's VecNormalize updates them at every env step; mixgail's normaliser once "
    "per rollout (the same formula, clip 10)",
    "initialisation: imitation's discriminator has PyTorch's default init, mixgail's orthogonal; both "
    "policies orthogonal with a 0.01 gain on the mean's last layer",
    "MixGAIL has no imitation counterpart: it is timed and scored beside imitation's GAIL, its ratio "
    "is given for information; the matched ratio is mixgail GAIL over imitation GAIL",
    "evaluation: imitation's policy is evaluated in the peer venv on Gymnasium 0.29's Pendulum-v1, one "
    "env per episode; mixgail's on Gymnasium 1's, the episodes batched; the reset states and the "
    "dynamics are checked equal at the start of each run of this bench (env_check)",
]
"""Differences that remain: each library's own design, not a setting either exposes."""

METHODS = (("imitation", "gail"), ("mixgail", "gail"), ("mixgail", "mixgail"))
"""(side, algo) of each run of a seed, in the order of even seeds (odd seeds run it reversed)."""
LABELS = {("imitation", "gail"): "imitation GAIL", ("mixgail", "gail"): "mixgail GAIL",
          ("mixgail", "mixgail"): "mixgail MixGAIL"}  # fmt: skip
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class BenchError(Exception):
    """A problem the bench reports in one line before it exits with status 2."""


# ---------------------------------------------------------------------------- the peer venv
def check_peer(python: Path, version: str) -> dict[str, str]:
    """The peer venv's package versions (``imitation``, ``stable-baselines3``, ...); raises
    :class:`BenchError` when ``python`` cannot run or holds no imitation or another version."""
    if not (python.is_file() and os.access(python, os.X_OK)):
        raise BenchError(f"--peer-python {python}: no such executable (make imitation's venv first: bench/peer_imitation.py's docstring)")
    proc = subprocess.run([str(python), str(PEER_SCRIPT), "--version"], capture_output=True, text=True, timeout=300)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise BenchError(f"--peer-python {python} could not run {PEER_SCRIPT.name}: {last}")
    found = json.loads(proc.stdout)
    have = found.get("imitation", "not installed")
    if have == "not installed":
        raise BenchError(f"imitation {version} is not installed in {python} "
                         f"(install it there by hand: {python} -m pip install imitation=={version})")
    if have != version:
        raise BenchError(f"{python} has imitation {have}, but --peer-version asks for {version}")
    return found


# ---------------------------------------------------------------------------- data
def _test_fixtures() -> Any:
    """tests/conftest.py as a module: the learning tests' Pendulum datasets, made by the
    library's own collection path (imported by file, not through pytest)."""
    spec = importlib.util.spec_from_file_location("_peer_bench_fixtures", ROOT / "tests" / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def make_data(work: Path) -> dict[str, Any]:
    """Write the expert and negative datasets (mixgail's format) and ``expert.npz`` (imitation's
    ``Transitions`` fields plus the discriminator's state standardisation ``disc_mean`` /
    ``disc_std (3,)``) under ``work``; returns their paths and the score reference."""
    from mixgail.data import to_transitions
    from mixgail.data.demonstrations import save_demonstrations

    fixtures = _test_fixtures()
    expert = fixtures.pendulum_expert_demos(EXPERT_PAIRS)
    negative = fixtures.pendulum_random_demos(NEGATIVE_PAIRS)
    paths = {"expert": work / "expert", "negative": work / "negative", "npz": work / "expert.npz"}
    save_demonstrations(expert, paths["expert"])
    save_demonstrations(negative, paths["negative"])
    fields = to_transitions(expert)
    np.savez(paths["npz"], obs=fields["obs"], acts=fields["acts"], next_obs=fields["next_obs"], dones=fields["dones"],
             disc_mean=expert.states.mean(0), disc_std=expert.states.std(0))  # fmt: skip
    return {**{k: str(v) for k, v in paths.items()}, "reference": expert.score_reference}


def env_check(peer_python: Path, work: Path, seeds: list[int]) -> dict[str, Any]:
    """Gymnasium 0.29's Pendulum-v1 (peer venv) against Gymnasium 1's (here): the reset
    observations of the evaluation seeds and the return of a fixed open-loop torque sequence."""
    import gymnasium as gym

    spec_path, out = work / "check_spec.json", work / "check_out.json"
    spec_path.write_text(json.dumps({"eval_seeds": seeds}))
    subprocess.run([str(peer_python), str(PEER_SCRIPT), "--check-env", str(spec_path), str(out)], check=True,
                   capture_output=True, timeout=300)  # fmt: skip
    peer = json.loads(out.read_text())
    ours = [gym.make(ENV_ID).reset(seed=s)[0] for s in seeds]
    env = gym.make(ENV_ID)
    env.reset(seed=seeds[0])
    total = sum(float(env.step(np.array([2.0 * np.sin(t / 10.0)], dtype=np.float32))[1]) for t in range(200))
    reset_diff = float(np.max(np.abs(np.asarray(peer["reset_obs"]) - np.asarray(ours))))
    return {"gymnasium_here": gym.__version__, "gymnasium_peer": peer["versions"]["gymnasium"],
            "max_reset_obs_diff": reset_diff, "open_loop_return_here": total,
            "open_loop_return_peer": peer["open_loop_return"],
            "same": reset_diff == 0.0 and abs(total - peer["open_loop_return"]) < 1e-3}  # fmt: skip


# ---------------------------------------------------------------------------- mixgail's runs
def mixgail_config(algo: str, seed: int, steps: int, eval_every: int, expert: str, negative: str) -> Any:
    """mixgail's :class:`AdversarialConfig` with ``SETTINGS`` (the method's defaults otherwise:
    MixGAIL's centred CoR with a constant eta 1)."""
    from mixgail.trainers.config import AdversarialConfig

    s, hidden = SETTINGS, tuple(SETTINGS["hidden"])
    return AdversarialConfig(
        algo=algo, env=ENV_ID, steps=steps, seed=seed, num_envs=s["num_envs"], rollout_steps=s["rollout_steps"],
        gamma=s["gamma"], lam=s["lam"], policy_hidden=hidden, critic_hidden=hidden, disc_hidden=hidden,
        log_std_init=s["log_std_init"], optimizer="ppo", ppo_lr=s["lr"], ppo_epochs=s["ppo_epochs"],
        ppo_minibatch=s["ppo_minibatch"], ppo_clip=s["ppo_clip"], ppo_target_kl=0.0,
        ppo_max_grad_norm=s["max_grad_norm"], entropy_coef=s["entropy_coef"], critic_lr=s["lr"],
        critic_epochs=s["ppo_epochs"], critic_minibatch=s["ppo_minibatch"], disc_lr=s["disc_lr"],
        disc_epochs=1, disc_minibatch=s["disc_minibatch"], eval_every=eval_every, eval_episodes=10,
        checkpoint_every=10**9, torch_threads=1, reward_form="-logD", expert=expert,
        negative=negative if algo != "gail" else "",
    )  # fmt: skip


class _TimedEvaluation:
    """Wraps the run driver's evaluation callable and sums the seconds it takes."""

    def __init__(self, evaluation: Any) -> None:
        self.evaluation, self.seconds = evaluation, 0.0

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return self.evaluation(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - start


def run_mixgail(spec: dict[str, Any]) -> dict[str, Any]:
    """One mixgail run in this process (the child mode): the figures imitation_side.py reports,
    with the same definitions. ``train_s``: wall seconds of ``trainer.train()`` less its
    evaluations (``iterate_s``: the iterations alone); ``phase_s_per_round``: the mean seconds of
    each phase of an iteration (progress.csv's ``time/<phase>_s``)."""
    from mixgail.data.demonstrations import load_demonstrations
    from mixgail.trainers.adversarial import AdversarialTrainer

    config = mixgail_config(spec["algo"], spec["seed"], spec["steps"], spec["eval_every"], spec["expert"],
                            spec["negative"])  # fmt: skip
    expert = load_demonstrations(config.expert, env=ENV_ID, label="expert")
    negative = load_demonstrations(config.negative, env=ENV_ID, label="negative") if config.negative else None
    rows: list[dict[str, Any]] = []
    trainer = AdversarialTrainer(config, expert, negative, out_dir=None, progress=rows.append)
    timed = trainer.driver.evaluation = _TimedEvaluation(trainer.driver.evaluation)
    start = time.perf_counter()
    trainer.train()
    wall = time.perf_counter() - start
    train_s = wall - timed.seconds
    evals = [{"env_steps": int(r["env_steps"]), "return_mean": float(r["eval_return"])}
             for r in rows if math.isfinite(float(r["eval_return"]))]  # fmt: skip
    iterations = [r for r in rows if "time/policy_s" in r]
    phases = {name: statistics.fmean(float(r[f"time/{name}_s"]) for r in iterations)
              for name in ("rollout", "discriminator", "rewards", "policy", "critics")}  # fmt: skip
    return {
        "side": "mixgail", "algo": spec["algo"], "seed": spec["seed"], "env_steps": trainer.env_steps,
        "train_s": train_s, "iterate_s": float(rows[-1]["time/elapsed"]), "eval_s": timed.seconds,
        "env_steps_per_s": trainer.env_steps / train_s,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, "evals": evals,
        "phase_s_per_round": phases,
    }  # fmt: skip


# ---------------------------------------------------------------------------- the runs
def run_child(side: str, spec: dict[str, Any], peer_python: Path, work: Path) -> dict[str, Any]:
    """Run one (side, algo, seed) in a fresh process; returns its figures with the load average
    ``[1, 5, 15 min]`` before and after and the process's wall seconds (start-up included)."""
    name = f"{side}-{spec['algo']}-seed{spec['seed']}"
    spec_path, out, log = work / f"{name}.spec.json", work / f"{name}.json", work / f"{name}.log"
    spec_path.write_text(json.dumps(spec))
    if side == "imitation":
        cmd = [str(peer_python), str(PEER_SCRIPT), str(spec_path), str(out)]
    else:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--mixgail-child", str(spec_path), str(out)]
    load_before = [round(x, 2) for x in os.getloadavg()]
    start = time.perf_counter()
    with log.open("w") as handle:
        proc = subprocess.run(cmd, stdout=handle, stderr=subprocess.STDOUT, env={**os.environ, **THREAD_ENV})
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        tail = log.read_text().strip().splitlines()[-1:] or ["no output"]
        raise BenchError(f"the {name} run failed (exit {proc.returncode}): {tail[0]} (log: {log})")
    result = json.loads(out.read_text())
    return {**result, "load_before": load_before, "load_after": [round(x, 2) for x in os.getloadavg()],
            "process_wall_s": wall}  # fmt: skip


def scale_evals(result: dict[str, Any], reference: Any) -> None:
    """Add ``scaled`` to each evaluation of ``result`` and the run's ``final_scaled`` /
    ``best_scaled`` (the expert dataset's :class:`ScoreReference`, the same for every run)."""
    for row in result["evals"]:
        row["scaled"] = reference.scale(row["return_mean"])
    result["final_scaled"] = result["evals"][-1]["scaled"]
    result["best_scaled"] = max(row["scaled"] for row in result["evals"])


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Per method: env steps/s (median, min, max over seeds), peak RSS (max, MiB), the
    seed-mean scaled performance at each evaluation step, the seed-mean seconds of each phase
    of a round (2,048 env steps); and the ratios to imitation's GAIL
    (medians, and the median of the per-seed ratios, each seed's runs adjacent in time)."""
    methods: dict[str, Any] = {}
    for key, label in LABELS.items():
        mine = [r for r in runs if (r["side"], r["algo"]) == key]
        sps = [r["env_steps_per_s"] for r in mine]
        steps = sorted({e["env_steps"] for r in mine for e in r["evals"]})
        curve = {str(s): statistics.fmean(e["scaled"] for r in mine for e in r["evals"] if e["env_steps"] == s)
                 for s in steps}  # fmt: skip
        methods[label] = {
            "seeds": [r["seed"] for r in mine], "env_steps_per_s_median": statistics.median(sps),
            "env_steps_per_s_min": min(sps), "env_steps_per_s_max": max(sps),
            "peak_rss_mib_max": max(r["peak_rss_mib"] for r in mine),
            "final_scaled_mean": statistics.fmean(r["final_scaled"] for r in mine),
            "final_scaled_per_seed": [r["final_scaled"] for r in mine],
            "best_scaled_mean": statistics.fmean(r["best_scaled"] for r in mine), "scaled_mean_by_env_steps": curve,
            "phase_s_per_round_mean": {phase: statistics.fmean(r["phase_s_per_round"][phase] for r in mine)
                                       for phase in mine[0]["phase_s_per_round"]},
        }  # fmt: skip
    peer = methods["imitation GAIL"]["env_steps_per_s_median"]
    by_seed = {r["seed"]: r for r in runs if r["side"] == "imitation"}
    ratios = {}
    for label in ("mixgail GAIL", "mixgail MixGAIL"):
        algo = "gail" if label == "mixgail GAIL" else "mixgail"
        paired = [r["env_steps_per_s"] / by_seed[r["seed"]]["env_steps_per_s"]
                  for r in runs if r["side"] == "mixgail" and r["algo"] == algo]  # fmt: skip
        ratios[label] = {"of_medians": methods[label]["env_steps_per_s_median"] / peer,
                         "median_per_seed": statistics.median(paired), "per_seed": paired}  # fmt: skip
    return {"methods": methods, "ratio_to_imitation_gail": ratios}


def print_table(runs: list[dict[str, Any]], summary: dict[str, Any]) -> None:
    print(f"{'method':<17}{'seed':>5}{'env steps':>11}{'steps/s':>10}{'peak RSS MiB':>14}"
          f"{'final scaled':>14}{'best':>7}  load before/after (1 min)")  # fmt: skip
    for r in runs:
        print(f"{LABELS[(r['side'], r['algo'])]:<17}{r['seed']:>5}{r['env_steps']:>11,}{r['env_steps_per_s']:>10,.0f}"
              f"{r['peak_rss_mib']:>14.0f}{r['final_scaled']:>14.3f}{r['best_scaled']:>7.3f}"
              f"  {r['load_before'][0]:.2f} / {r['load_after'][0]:.2f}")  # fmt: skip
    for label, method in summary["methods"].items():
        phases = ", ".join(f"{phase} {sec:.3f}" for phase, sec in method["phase_s_per_round_mean"].items())
        print(f"{label}: seconds per round of 2,048 env steps, seed mean: {phases}")
    for label, ratio in summary["ratio_to_imitation_gail"].items():
        print(f"{label} / imitation GAIL env steps/s: {ratio['of_medians']:.2f}x (medians), "
              f"{ratio['median_per_seed']:.2f}x (median of per-seed ratios); target {TARGET_RATIO:.0f}x")  # fmt: skip


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--peer-python", type=Path, default=os.environ.get("MIXGAIL_PEER_PYTHON") or None,
                        help="python of the venv that holds imitation (default: $MIXGAIL_PEER_PYTHON)")
    parser.add_argument("--peer-version", default="1.0.1", help="the imitation version the venv must hold")
    parser.add_argument("--steps", type=int, default=163_840, help="env steps per run (a multiple of 2,048)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--eval-every", type=int, default=20_480, help="env steps between evaluations (a multiple of 2,048)")
    parser.add_argument("--work", type=Path, default=None, help="where the data, specs and run logs go (default: a temporary directory)")
    parser.add_argument("--out", type=Path, default=HERE / "results" / "peer_imitation.json")
    parser.add_argument("--mixgail-child", nargs=2, type=Path, metavar=("SPEC", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    round_steps = SETTINGS["num_envs"] * SETTINGS["rollout_steps"]
    for name in ("steps", "eval_every"):
        value = getattr(args, name)
        if value <= 0 or value % round_steps:
            parser.error(f"--{name.replace('_', '-')} must be a positive multiple of {round_steps}, got {value}")
    return args


def mixgail_source() -> dict[str, Any]:
    """The mixgail code the runs imported: the checkout's commit and the files under src/ that
    differ from it (the tree is shared with other work; an empty list is that commit exactly)."""

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True).stdout.strip()

    changed = [line[3:] for line in git("status", "--porcelain", "--", "src").splitlines()]
    return {"commit": git("rev-parse", "HEAD"), "uncommitted_src_files": changed}


def bench(args: argparse.Namespace, work: Path) -> dict[str, Any]:
    """Check the peer, make the data, run every (method, seed) interleaved; returns the result."""
    if args.peer_python is None:
        raise BenchError("--peer-python is required (or set MIXGAIL_PEER_PYTHON): the python of imitation's venv")
    peer_versions = check_peer(args.peer_python, args.peer_version)
    source_at_start = mixgail_source()
    data = make_data(work)
    reference = data.pop("reference")
    eval_seeds = list(reference.eval_seeds)
    check = env_check(args.peer_python, work, eval_seeds)
    if not check["same"]:
        raise BenchError(f"Pendulum-v1 differs between the two Gymnasium versions: {check}")
    started = time.time()
    runs = []
    for i, seed in enumerate(args.seeds):
        for side, algo in METHODS if i % 2 == 0 else reversed(METHODS):
            spec = {"algo": algo, "seed": seed, "steps": args.steps, "eval_every": args.eval_every,
                    "eval_seeds": eval_seeds, "settings": SETTINGS, "torch_threads": 1, "expert": data["expert"],
                    "negative": data["negative"], "expert_npz": data["npz"]}  # fmt: skip
            result = run_child(side, spec, args.peer_python, work)
            scale_evals(result, reference)
            runs.append(result)
            print(f"  {LABELS[(side, algo)]} seed {seed}: {result['env_steps_per_s']:,.0f} env steps/s, final scaled "
                  f"{result['final_scaled']:.3f} (load {result['load_before'][0]:.2f})", flush=True)  # fmt: skip
    runs.sort(key=lambda r: (list(LABELS).index((r["side"], r["algo"])), r["seed"]))
    summary = summarise(runs)
    import torch

    return {
        "benchmark": "peer_imitation", "env": ENV_ID, "env_steps_per_run": args.steps, "seeds": args.seeds,
        "eval_every": args.eval_every, "eval_seeds": eval_seeds, "settings": SETTINGS, "unmatched": UNMATCHED,
        "data": {"expert_pairs": EXPERT_PAIRS, "negative_pairs": NEGATIVE_PAIRS,
                 "source": "tests/conftest.py swing-up controller / uniform random torques",
                 "score_reference": reference.to_dict()},
        "peer": {"python": str(args.peer_python), "versions": peer_versions},
        "mixgail_side": {"python": sys.version.split()[0], "torch": torch.__version__, "numpy": np.__version__,
                         "source_at_start": source_at_start, "source_at_end": mixgail_source()},
        "env_check": check, "summary": summary, "target_ratio": TARGET_RATIO,
        "meets_target": summary["ratio_to_imitation_gail"]["mixgail GAIL"]["of_medians"] >= TARGET_RATIO,
        "runs": runs, "wall_s": time.time() - started,
        "load_avg_at_end": [round(x, 2) for x in os.getloadavg()],
        "host": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, {platform.platform()}",
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.mixgail_child is not None:
        spec_path, out = args.mixgail_child
        out.write_text(json.dumps(run_mixgail(json.loads(spec_path.read_text())), indent=1))
        return 0
    try:
        if args.work is not None:
            args.work.mkdir(parents=True, exist_ok=True)
            result = bench(args, args.work)
        else:
            with tempfile.TemporaryDirectory(prefix="peer_imitation-") as tmp:
                result = bench(args, Path(tmp))
    except BenchError as exc:
        print(f"peer_imitation: {exc}", file=sys.stderr)
        return 2
    print_table(result["runs"], result["summary"])
    from mixgail.checkpoint import atomic_write_text

    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
