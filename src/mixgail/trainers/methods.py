"""A Python API that reads like the paper.

    from mixgail import MixGAIL, load_demonstrations
    expert = load_demonstrations("expert")
    negative = load_demonstrations("negative")
    run = MixGAIL("mixgail/RCCar-v0", expert, negative, eta0=1.0, eta_schedule="exponential")
    run.train(500_000)
    obs, _ = gymnasium.make("mixgail/RCCar-v0").reset(seed=0)
    run.policy.act(obs[None], deterministic=True)

Each class fixes ``algo`` and passes everything else to :class:`AdversarialConfig`. ``env`` is a
Gymnasium env id or a callable that makes an env (``lambda: MyWrapper(gym.make(ID))``, for
wrappers); an env instance is refused with a message saying so. ``progress=True`` shows a
progress bar (or periodic lines off a terminal) on stderr; by default the API is quiet. A
``train(n)`` call that finds the run already at ``n`` env steps warns that it did nothing.

``out_dir`` follows the rule of every mixgail writer (:func:`mixgail.outputs.claim_output`):
an existing output is refused unless ``overwrite=True``, which replaces only a mixgail run
directory, and the output is locked from the constructor until :meth:`close` (or ``with``,
garbage collection, exit), so a `mixgail train` or another trainer on the same directory is
refused instead of mixing its files with this run's.
"""

from __future__ import annotations

import os
import sys
import weakref
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mixgail.data.demonstrations import Demonstrations
from mixgail.envs.make import EnvSource, check_env_source, env_source_id
from mixgail.errors import MixgailError
from mixgail.locking import OutputLock
from mixgail.nets.policy import Policy
from mixgail.outputs import check_output, claim_output
from mixgail.trainers.adversarial import CHECKPOINT_FILE, AdversarialTrainer
from mixgail.trainers.config import AdversarialConfig
from mixgail.trainers.factories import method_spec

MODEL_KIND = "mixgail-model"
"""The ``kind`` of a file :meth:`_Method.save` writes (a :func:`mixgail.checkpoint.save_checkpoint`
file: the method, and the trainer's checkpoint under ``run``)."""

Callback = Callable[[Any, dict[str, Any]], "bool | None"]
"""``callback(run, row) -> bool | None``: see :mod:`mixgail.callbacks`."""

_PYTHON_WORDS = {"force_name": "overwrite=True", "resume_name": ""}
"""How the output rules' messages name the Python API's arguments (the CLI's: --force, --resume)."""


class _Method:
    algo = ""

    def __init__(
        self,
        env: EnvSource,
        expert: Demonstrations | None,
        negative: Demonstrations | None = None,
        config: AdversarialConfig | None = None,
        out_dir: str | os.PathLike | None = None,
        progress: bool | Callable[[dict[str, Any]], None] = False,
        overwrite: bool = False,
        unlabelled: Demonstrations | None = None,
        **overrides: Any,
    ) -> None:
        source = check_env_source(env)
        # What the given config sets (a config of another method brings its settings, not its
        # method's defaults: this method's hold, and another method's setting is refused).
        fields = config.given() if config is not None else {}
        fields.update(overrides, algo=self.algo, env=env_source_id(source))
        config = AdversarialConfig(**fields)
        self._lock: OutputLock | None = None
        self._count_from = 0
        if out_dir is not None:  # refused before any work (and checked again under the lock)
            check_output(out_dir, "run", force=overwrite, what="out_dir", **_PYTHON_WORDS)
        if progress is True:  # the CLI's console progress; quiet by default
            from mixgail.progress import ConsoleProgress

            progress = ConsoleProgress(config.steps, label=self.algo)
        self.trainer = AdversarialTrainer(config, expert, negative, out_dir, env=source, progress=progress or None,
                                          unlabelled=unlabelled)
        if out_dir is not None:
            self._claim(out_dir, overwrite)

    def _claim(self, out_dir: str | os.PathLike, overwrite: bool) -> None:
        """Hold ``out_dir``'s output lock (:func:`mixgail.outputs.claim_output`, the rule of
        every writer, CLI or not) until :meth:`close`, garbage collection or exit; with
        ``overwrite`` a mixgail run there is replaced (nothing else ever is)."""
        try:
            self._lock = claim_output(
                out_dir, "run", force=overwrite, checkpoint=CHECKPOINT_FILE,
                command=f"mixgail.{type(self).__name__}(out_dir={str(out_dir)!r}) in {sys.argv[0] or 'python'}",
                what="out_dir", **_PYTHON_WORDS,
            )  # fmt: skip
        except BaseException:
            self.trainer.close()
            raise
        self._release = weakref.finalize(self, self._lock.release)

    def close(self) -> None:
        """End the rollout workers, if any, and release ``out_dir``'s lock (the run's files stay)."""
        self.trainer.close()
        if self._lock is not None:
            self._release()

    def __enter__(self) -> _Method:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def config(self) -> AdversarialConfig:
        """The run's configuration (frozen; the trainer's, with the data's env_kwargs)."""
        return self.trainer.config

    @property
    def policy(self) -> Policy:
        """The policy being trained."""
        return self.trainer.policy

    def train(self, steps: int | None = None) -> dict[str, float]:
        """Train until ``steps`` env steps in total (default: the config's budget)."""
        if steps is not None:
            self._set_budget(int(steps))
        return self.trainer.train()

    def _set_budget(self, steps: int) -> None:
        self.trainer.config = self.trainer.config.replace(steps=steps)  # validated
        if hasattr(self.trainer.progress, "total"):
            self.trainer.progress.total = steps

    @property
    def num_timesteps(self) -> int:
        """Env steps since the last ``learn(..., reset_num_timesteps=True)`` (SB3's
        ``model.num_timesteps``). The run's own count (progress.csv's ``env_steps``, the
        x-axis of its curves and its resume point) never goes back."""
        return self.trainer.env_steps - self._count_from

    def learn(self, total_timesteps: int, callback: Callback | list[Callback] | None = None,
              reset_num_timesteps: bool = True) -> _Method:
        """Train ``total_timesteps`` more env steps, as stable-baselines3's ``learn`` (whole
        iterations: at least that many); returns the trainer.

        Args:
            total_timesteps: env steps this call trains (>= 1).
            callback: a callable ``callback(run, row) -> bool | None`` or a list of them,
                called after every iteration (:mod:`mixgail.callbacks`: its signature, and
                evaluation, checkpoint and early-stopping callbacks); one returning False
                stops training there.
            reset_num_timesteps: as SB3: True counts :attr:`num_timesteps` from 0 in this call,
                False continues the count of the previous calls. Either way the call trains
                ``total_timesteps`` steps, and progress.csv keeps the run's own count.

        Raises:
            MixgailError: ``total_timesteps`` < 1, or a callback raised (it is named).
        """
        if int(total_timesteps) < 1:
            raise MixgailError(f"total_timesteps must be >= 1, got {total_timesteps}")
        callbacks = [] if callback is None else list(callback) if isinstance(callback, (list, tuple)) else [callback]
        for cb in callbacks:
            if not callable(cb):
                raise MixgailError(f"callback {cb!r} is not callable: give callback(run, row) -> bool | None")
        if reset_num_timesteps:
            self._count_from = self.trainer.env_steps
        self._set_budget(self.trainer.env_steps + int(total_timesteps))
        self.trainer.driver.run(callbacks=[_Bound(cb, self) for cb in callbacks])
        return self

    def save(self, path: str | os.PathLike) -> Path:
        """Write everything the trainer needs to continue exactly (networks, optimisers, the
        eta schedule, RNGs, counters, the rollout's env state) to ``path``, atomically; the
        demonstrations are not in it (:meth:`load` takes them). Returns ``path``.

        Raises:
            MixgailError: ``path`` exists and is not a model mixgail saved (never overwritten).
        """
        from mixgail.checkpoint import load_checkpoint, save_checkpoint

        path = Path(path)
        if path.exists():
            try:
                load_checkpoint(path, kind=MODEL_KIND)
            except MixgailError:
                raise MixgailError(f"{path} exists and is not a model mixgail saved; refusing to overwrite it") from None
        save_checkpoint(path, {"kind": MODEL_KIND, "method": type(self).__name__, "algo": self.algo,
                               "count_from": int(self._count_from), "run": self.trainer.state_dict()})  # fmt: skip
        return path

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        env: EnvSource | None = None,
        expert: Demonstrations | None = None,
        negative: Demonstrations | None = None,
        *,
        unlabelled: Demonstrations | None = None,
        out_dir: str | os.PathLike | None = None,
        overwrite: bool = False,
        progress: bool | Callable[[dict[str, Any]], None] = False,
    ) -> _Method:
        """A trainer saved by :meth:`save`, ready to ``learn`` on exactly where it stopped.

        Args:
            path: the saved file (read weights-only).
            env: the env (id or callable; default: the saved run's env id). An id must be the
                saved run's.
            expert, negative, unlabelled: the demonstrations it was trained with, those of its
                method's roles (default: read from the paths in its config, when it has them).
            out_dir, overwrite, progress: as the constructor's (out_dir: where the continued run
                logs; None keeps it in memory).

        Raises:
            MixgailError: not a saved model, a model of another method or env, missing
                demonstrations, or settings that differ from the saved run's.
        """
        from mixgail.checkpoint import load_checkpoint
        from mixgail.data.demonstrations import load_demonstrations
        from mixgail.envs.make import canonical_env_id

        path = Path(path)
        state = load_checkpoint(path, kind=MODEL_KIND)
        if state.get("algo") != cls.algo:
            raise MixgailError(f"{path} holds a {state.get('method')} model ({state.get('algo')}), not a "
                               f"{cls.__name__} one; load it with mixgail.{state.get('method')}.load")
        saved = AdversarialConfig.from_saved(state["run"]["config"])
        if env is None:
            env = saved.env
        elif isinstance(env, str) and canonical_env_id(env) != canonical_env_id(saved.env):
            raise MixgailError(f"{path} was trained on {saved.env}, not on {env}")
        roles = method_spec(saved.algo).roles
        given = {"expert": expert, "negative": negative, "unlabelled": unlabelled}
        datasets = {role: given[role] for role in roles}
        for role in roles:
            if datasets[role] is None and getattr(saved, role):
                datasets[role] = load_demonstrations(getattr(saved, role), env=saved.env, label=role)
        if any(demos is None for demos in datasets.values()):
            need = " and ".join(f"{role}=" for role in roles)
            raise MixgailError(f"{path}: pass {need} (the demonstrations it was trained with; the file holds none)")
        run = cls.__new__(cls)
        _Method.__init__(run, env, datasets.get("expert"), datasets.get("negative"), config=saved, out_dir=out_dir,
                         progress=progress, overwrite=overwrite, unlabelled=datasets.get("unlabelled"))  # fmt: skip
        try:
            run.trainer.check_resumable(state["run"], path)  # the same settings, or a one-line error
            run.trainer.load_state_dict(state["run"])
        except BaseException:
            run.close()
            raise
        run._count_from = int(state.get("count_from", 0))
        return run


class _Bound:
    """A learn() callback as the run driver calls it: with the row only (this binds the run)."""

    def __init__(self, callback: Callback, run: _Method) -> None:
        self.callback, self.run = callback, run
        self.name = getattr(callback, "name", None) or getattr(callback, "__qualname__", None) or type(callback).__name__

    def __call__(self, row: dict[str, Any]) -> bool | None:
        return self.callback(self.run, row)


class GAIL(_Method):
    """GAIL: the discriminator's reward only (eta = 0, one critic)."""

    algo = "gail"

    def __init__(self, env: EnvSource, expert: Demonstrations, config: AdversarialConfig | None = None, **kw: Any) -> None:
        super().__init__(env, expert, None, config, **kw)


class MixGAIL(_Method):
    """MixGAIL: -log D + eta * (CoR(s, s_E, s_N) - cor_offset), two critics, eta schedule, TRPO (Algorithm 1)."""

    algo = "mixgail"


class GradientMixGAIL(_Method):
    """Gradient-affecting MixGAIL: negatives enter the discriminator's loss (eqs. 15-16)."""

    algo = "mixgail-gradient"


class TwoIWIL(_Method):
    """2IWIL (Wu et al. 2019): a semi-supervised classifier predicts the confidence of the pool's
    unlabelled pairs, then GAIL with the pool weighted by the normalised confidence
    (docs/confidence_gail.md). Takes an ``unlabelled`` pool with a per-pair confidence, of which
    the method sees that of a labelled fraction (``labelled_fraction`` of the pairs, as whole
    episodes drawn by the seed)."""

    algo = "2iwil"

    def __init__(self, env: EnvSource, unlabelled: Demonstrations, config: AdversarialConfig | None = None,
                 **kw: Any) -> None:
        super().__init__(env, None, None, config, unlabelled=unlabelled, **kw)


class ICGAIL(_Method):
    """IC-GAIL (Wu et al. 2019): D tells the pool from the policy mixed with the pool's
    non-optimal part, taken from the labelled fraction's confidences (docs/confidence_gail.md)."""

    algo = "ic-gail"

    def __init__(self, env: EnvSource, unlabelled: Demonstrations, config: AdversarialConfig | None = None,
                 **kw: Any) -> None:
        super().__init__(env, None, None, config, unlabelled=unlabelled, **kw)
