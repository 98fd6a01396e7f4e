"""The peer side of bench/peer_imitation.py: imitation's GAIL (PPO generator) on Pendulum-v1.

Runs in the peer's own venv (imitation 1.0.1, stable-baselines3 2.2.1, gymnasium 0.29), never
in mixgail's: it imports neither mixgail nor anything outside that venv, and downloads nothing.
bench/peer_imitation.py writes the inputs and reads the result:

    PEER_PYTHON bench/peer/imitation_side.py --version
    PEER_PYTHON bench/peer/imitation_side.py --check-env SPEC.json OUT.json
    PEER_PYTHON bench/peer/imitation_side.py SPEC.json OUT.json

SPEC.json holds the settings (the bench's ``SETTINGS``), the seed, the env-step budget, the
evaluation schedule and seeds, and the path of ``expert.npz`` (``expert_npz``): imitation's ``Transitions``
fields ``obs (N, 3)``, ``acts (N, 1)`` (env scale, [-2, 2]), ``next_obs (N, 3)``, ``dones (N,)``,
plus ``disc_mean (3,)`` / ``disc_std (3,)``, the state standardisation of mixgail's
discriminator (mean and std of the demonstration states).

How the run is made to match mixgail's (bench/peer_imitation.py's docstring has the list):

- the generator is SB3's PPO on 16 ``DummyVecEnv`` sub-envs of Pendulum-v1 with its action
  space rescaled to [-1, 1] (gymnasium's ``RescaleAction``), which is mixgail's actor space: a
  Gaussian with a state-independent log-std, its samples clipped to [-1, 1] on the way to the
  env and stored unclipped;
- observations reach the policy through ``VecNormalize`` (running mean and variance, clip 10,
  rewards untouched), put above imitation's reward wrapper, so the discriminator and the
  replay buffer see raw states, as mixgail's normaliser does for its policy only;
- the discriminator is imitation's ``BasicRewardNet`` on (state, action), 64x64 tanh, with a
  fixed input standardisation (:class:`FixedStandardise`) equal to mixgail's;
- one round = one PPO rollout of ``n_steps * n_envs`` env steps and one PPO update, then
  ``n_disc_updates_per_round`` discriminator steps of ``demo_batch_size`` expert and as many
  generator pairs (imitation's own loop, ``GAIL.train``).

Timing: ``train_s`` is the wall time of ``GAIL.train`` less the evaluations made in its round
callback; env steps per second = env steps / ``train_s``. ``phase_s_per_round`` splits a round
into the rollout (``collect_rollouts``, the discriminator's rewards included), the PPO update
(``PPO.train``: policy and value) and the discriminator steps. Peak RSS is this process's
``ru_maxrss``. Evaluation: the deterministic policy (mean action) on one episode per reset seed
of Gymnasium 0.29's Pendulum-v1 (the same dynamics and reset distribution as Gymnasium 1's;
``--check-env`` lets the bench compare them), the observation normaliser frozen.
"""

from __future__ import annotations

import json
import os
import random
import resource
import sys
import tempfile
import time
from functools import partial
from importlib import metadata
from pathlib import Path
from typing import Any

ENV_ID = "Pendulum-v1"


def versions() -> dict[str, str]:
    """The versions of the peer's packages that the comparison depends on."""
    names = ("imitation", "stable-baselines3", "gymnasium", "torch", "numpy")
    found = {}
    for name in names:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def make_env(seed: int | None = None) -> Any:
    """Pendulum-v1 with actions in [-1, 1] (mixgail's actor space), reset with ``seed`` if given."""
    import gymnasium as gym
    from gymnasium.wrappers import RescaleAction

    env = RescaleAction(gym.make(ENV_ID), -1.0, 1.0)
    if seed is not None:
        env.reset(seed=seed)
    return env


def check_env(spec: dict[str, Any]) -> dict[str, Any]:
    """The reset observations ``(S, 3)`` of the evaluation seeds and the return of a fixed
    open-loop torque sequence from the first one (env scale ``2 sin(t / 10)``, 200 steps), for
    the bench to compare with Gymnasium 1's Pendulum-v1."""
    import gymnasium as gym
    import numpy as np

    resets = []
    for seed in spec["eval_seeds"]:
        obs, _ = gym.make(ENV_ID).reset(seed=seed)
        resets.append([float(x) for x in obs])
    env = gym.make(ENV_ID)
    env.reset(seed=spec["eval_seeds"][0])
    total = 0.0
    for t in range(200):
        _, reward, terminated, truncated, _ = env.step(np.array([2.0 * np.sin(t / 10.0)], dtype=np.float32))
        total += float(reward)
        if terminated or truncated:
            break
    return {"reset_obs": resets, "open_loop_return": total, "versions": versions()}


def fixed_standardise(num_features: int, mean: Any, std: Any) -> Any:
    """An ``nn.Module`` mapping ``x (B, F)`` to ``(x - mean) / std``, constant (not learned, not
    updated): mixgail's discriminator standardises states with the demonstration statistics
    and passes actor-space actions through, so ``mean`` / ``std`` are ``(F,)`` with 0 / 1 for
    the action entries. ``num_features`` is what imitation's ``build_mlp`` passes."""
    import torch as th

    class FixedStandardise(th.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.register_buffer("mean", th.as_tensor(mean, dtype=th.float32))
            self.register_buffer("std", th.as_tensor(std, dtype=th.float32).clamp_min(1e-6))
            if self.mean.shape != (num_features,):
                raise ValueError(f"standardisation of shape {tuple(self.mean.shape)} for {num_features} features")

        def forward(self, x: th.Tensor) -> th.Tensor:
            return (x - self.mean) / self.std

    return FixedStandardise()


def load_transitions(path: str, low: Any, high: Any) -> tuple[Any, Any, Any]:
    """``expert.npz`` -> (imitation ``Transitions`` with actions mapped to [-1, 1], the
    discriminator's input mean ``(D + A,)``, its std ``(D + A,)``)."""
    import numpy as np
    from imitation.data.types import Transitions

    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    data = np.load(path)
    center, half = (high + low) / 2.0, (high - low) / 2.0
    acts = ((data["acts"] - center) / half).astype(np.float32)
    n = len(data["obs"])
    transitions = Transitions(
        obs=data["obs"].astype(np.float32), acts=acts, next_obs=data["next_obs"].astype(np.float32),
        dones=data["dones"].astype(bool), infos=np.array([{}] * n, dtype=object),
    )
    act_dim = acts.shape[1]
    mean = np.concatenate([data["disc_mean"], np.zeros(act_dim)])
    std = np.concatenate([data["disc_std"], np.ones(act_dim)])
    return transitions, mean, std


def evaluate(policy: Any, normalizer: Any, seeds: list[int]) -> list[float]:
    """One episode per reset seed with the mean action; returns the true returns ``(S,)``.

    ``normalizer`` is the run's ``VecNormalize`` (its ``normalize_obs`` reads the running
    statistics without updating them)."""
    import numpy as np

    returns = []
    for seed in seeds:
        env = make_env()
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            action, _ = policy.predict(normalizer.normalize_obs(obs[None]), deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(np.clip(action[0], -1.0, 1.0))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns


def _timed(method: Any, totals: dict[str, float], phase: str) -> Any:
    """``method`` with its wall seconds added to ``totals[phase]`` at every call."""

    def timed(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return method(*args, **kwargs)
        finally:
            totals[phase] += time.perf_counter() - start

    return timed


def train(spec: dict[str, Any]) -> dict[str, Any]:
    """Train imitation's GAIL for ``spec["steps"]`` env steps with ``spec["settings"]``; returns
    the run's figures (env steps, seconds, env steps/s, peak RSS, evaluations)."""
    import numpy as np
    import torch as th
    from imitation.algorithms.adversarial.gail import GAIL
    from imitation.rewards.reward_nets import BasicRewardNet
    from imitation.util import logger as imit_logger
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    s, seed = spec["settings"], int(spec["seed"])
    th.set_num_threads(int(spec["torch_threads"]))
    random.seed(seed)
    np.random.seed(seed)
    th.manual_seed(seed)

    venv = DummyVecEnv([make_env for _ in range(s["num_envs"])])
    venv.seed(seed)  # sub-env i: seed + i, as mixgail seeds its sub-envs
    env_space = make_env().env.action_space  # the unscaled env's bounds, those of the demonstrations' actions
    demos, disc_mean, disc_std = load_transitions(spec["expert_npz"], env_space.low, env_space.high)
    hidden = list(s["hidden"])
    gen = PPO(
        "MlpPolicy", venv, n_steps=s["rollout_steps"], batch_size=s["ppo_minibatch"], n_epochs=s["ppo_epochs"],
        learning_rate=s["lr"], gamma=s["gamma"], gae_lambda=s["lam"], clip_range=s["ppo_clip"],
        ent_coef=s["entropy_coef"], vf_coef=s["vf_coef"], max_grad_norm=s["max_grad_norm"], target_kl=None,
        policy_kwargs={"net_arch": {"pi": hidden, "vf": hidden}, "activation_fn": th.nn.Tanh,
                       "log_std_init": s["log_std_init"]},
        seed=seed, device="cpu", verbose=0,
    )  # fmt: skip
    reward_net = BasicRewardNet(
        venv.observation_space, venv.action_space, use_state=True, use_action=True, use_next_state=False,
        use_done=False, hid_sizes=hidden, activation=th.nn.Tanh,
        normalize_input_layer=partial(fixed_standardise, mean=disc_mean, std=disc_std),
    )  # fmt: skip
    log_dir = tempfile.mkdtemp(prefix="peer-imitation-")
    trainer = GAIL(
        demonstrations=demos, demo_batch_size=s["disc_minibatch"], venv=venv, gen_algo=gen, reward_net=reward_net,
        n_disc_updates_per_round=s["disc_updates_per_round"], disc_opt_kwargs={"lr": s["disc_lr"]},
        gen_train_timesteps=s["num_envs"] * s["rollout_steps"], allow_variable_horizon=False,
        custom_logger=imit_logger.configure(log_dir, format_strs=[]), log_dir=log_dir, init_tensorboard=False,
    )  # fmt: skip
    # The policy sees normalised observations; the reward wrapper and the buffer below keep raw ones.
    normalizer = VecNormalize(trainer.venv_wrapped, norm_obs=True, norm_reward=False, clip_obs=s["obs_clip"],
                              gamma=s["gamma"], epsilon=1e-8)  # fmt: skip
    trainer.venv_train = normalizer
    gen.set_env(normalizer)

    phases = {"rollout": 0.0, "ppo_update": 0.0, "discriminator": 0.0}
    gen.collect_rollouts = _timed(gen.collect_rollouts, phases, "rollout")  # rewards from D included
    gen.train = _timed(gen.train, phases, "ppo_update")  # policy and value, one optimiser
    trainer.train_disc = _timed(trainer.train_disc, phases, "discriminator")

    round_steps = trainer.gen_train_timesteps
    evals: list[dict[str, Any]] = []
    eval_seconds = 0.0

    def evaluate_now(env_steps: int) -> None:
        nonlocal eval_seconds
        start = time.perf_counter()
        returns = evaluate(gen.policy, normalizer, spec["eval_seeds"])
        eval_seconds += time.perf_counter() - start
        evals.append({"env_steps": env_steps, "returns": returns, "return_mean": float(np.mean(returns))})

    def after_round(index: int) -> None:
        done = (index + 1) * round_steps
        if done % spec["eval_every"] == 0 or done >= spec["steps"]:
            evaluate_now(done)

    evaluate_now(0)
    eval_seconds = 0.0  # the evaluation before training is not inside GAIL.train
    start = time.perf_counter()
    trainer.train(int(spec["steps"]), callback=after_round)
    wall = time.perf_counter() - start
    env_steps = (int(spec["steps"]) // round_steps) * round_steps
    train_s = wall - eval_seconds
    return {
        "side": "imitation", "algo": "gail", "seed": seed, "env_steps": env_steps,
        "train_s": train_s, "eval_s": eval_seconds, "env_steps_per_s": env_steps / train_s,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "evals": evals, "versions": versions(), "policy_num_timesteps": int(gen.num_timesteps),
        "phase_s_per_round": {k: v / (env_steps // round_steps) for k, v in phases.items()},
    }  # fmt: skip


def main(argv: list[str]) -> int:
    if argv[:1] == ["--version"]:
        print(json.dumps(versions()))
        return 0
    check = argv[:1] == ["--check-env"]
    args = argv[1:] if check else argv
    if len(args) != 2:
        print("usage: imitation_side.py [--version | [--check-env] SPEC.json OUT.json]", file=sys.stderr)
        return 2
    spec = json.loads(Path(args[0]).read_text())
    result = check_env(spec) if check else train(spec)
    tmp = Path(args[1]).with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=1))
    os.replace(tmp, args[1])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
