"""`mixgail experiment PRESET`: data -> runs (local pool or Ray) -> report.

Layout of an experiment directory::

    DIR/data/expert_<N>, negative_<N>, negative_source.json, undertrained_ppo/
             (a column with its own negatives, the "when" preset's: negative_<N>_<choice>[_w<K>],
             negative_source_<choice>.json; a column that takes a pool, the baselines preset's:
             pool_<E>_<N>, the episodes of expert_<E> and negative_<N> mixed)
    DIR/<method>/seed_<k>/   config.json, progress.csv, tb/, checkpoint.pt, policy.pt, done.json
    DIR/table.md, table.csv, curves.png
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mixgail.data.demonstrations import load_demonstrations
from mixgail.envs.profiles import env_profile
from mixgail.errors import MixgailError
from mixgail.experiments.datasets import (
    check_expert_source,
    check_negative_source,
    check_negative_window,
    dataset_path,
    describe,
    expert_dataset,
    expert_source,
    negative_dataset,
    negative_record,
    pool_dataset,
    pool_path,
    resolve_expert_source,
    resolve_negative_source,
)
from mixgail.experiments.budget import size_budget
from mixgail.experiments.presets import (
    TASK_SIZED,
    MethodSpec,
    Preset,
    is_offline,
    method_roles,
    offline_fields,
    read_by,
)
from mixgail.experiments.searches import SearchEntry, column_entries, merge_ledger
from mixgail.experiments.stage import DEV, Draw, check_stage, claim_stage
from mixgail.experiments.report import Report, write_report
from mixgail.experiments.sweep import RunResult, RunSpec, run_sweep
from mixgail.experiments.twins import fill_twins, split_twins
from mixgail.trainers.config import LEGACY_DEFAULTS, AdversarialConfig

RECORDED_ONLY = ("eval_seeds", "score_reference")
"""config.json keys that a run derives from its config and data, not settings of the preset."""
GENERIC_NEGATIVE_TRAIN_STEPS = 100_000
"""The under-trained PPO run's budget on an env whose profile sets none."""


DataKey = tuple[Any, ...]
"""A dataset of an experiment: ``("expert", pairs)``, ``("negative", pairs)`` (the preset's own
negatives), ``("negative", pairs, tag)`` (a column's own, :class:`~mixgail.experiments.presets.Negatives`)
or ``("pool", expert pairs, negative pairs[, tag])`` (those two sets mixed, :func:`pool_key`)."""


def negative_key(preset: Preset, method: MethodSpec) -> DataKey:
    """The key of ``method``'s negative dataset (the legacy two-part key for the preset's own)."""
    negatives = preset.negatives_of(method)
    if negatives == preset.own_negatives:
        return ("negative", method.negative_pairs)
    return ("negative", method.negative_pairs, negatives.tag)


def pool_key(preset: Preset, method: MethodSpec) -> DataKey:
    """The key of ``method``'s pool: its expert set and its negative set, mixed."""
    return ("pool", method.expert_pairs, *negative_key(preset, method)[1:])


def role_keys(preset: Preset, method: MethodSpec) -> dict[str, DataKey]:
    """{dataset role: key} for the roles ``method``'s algo takes (an ``unlabelled`` role gets the
    pool of its expert and negative sets).

    Raises:
        MixgailError: a column that takes a pool has no negative pairs.
    """
    keys = {"expert": ("expert", method.expert_pairs), "unlabelled": pool_key(preset, method)}
    if method.negative_pairs:
        keys["negative"] = negative_key(preset, method)
    roles = method_roles(method.algo)
    if "unlabelled" in roles and not method.negative_pairs:
        raise MixgailError(f"{method.label}: {method.algo} takes a pool (unlabelled), and the column has no "
                           "negative pairs to mix into it")
    # A negative role without negative pairs is left to the run's config, which refuses it as before.
    return {role: keys[role] for role in roles if role in keys}


def data_path(out: Path, key: DataKey) -> Path:
    """Where the dataset ``key`` lives in the experiment directory ``out``."""
    if key[0] == "pool":
        path = pool_path(out / "data", key[1], key[2])
        return path.with_name(f"{path.name}_{key[3]}") if len(key) > 3 else path
    path = dataset_path(out / "data", key[0], key[1])
    return path.with_name(f"{path.name}_{key[2]}") if len(key) > 2 else path


def preset_expert_source(preset: Preset, data_dir: Path, draw: Draw = DEV, log: Callable[[str], None] = print,
                         progress: bool = False) -> str:
    """What drives ``preset``'s expert data in ``data_dir`` for ``draw`` (trained once, then
    reused: :func:`mixgail.experiments.datasets.expert_source`)."""
    return expert_source(preset.env, data_dir, log=log, env_kwargs=preset.env_kwargs, progress=progress,
                         steps=preset.expert_train_steps, seed=draw.expert_seed,
                         eval_seed=None if draw == DEV else draw.expert_choice_seed, choice=preset.expert_source)


def prepare_data(
    preset: Preset, out: Path, log: Callable[[str], None] = print, progress: bool = False, draw: Draw = DEV
) -> dict[DataKey, Path]:
    """Make (or reuse) every dataset the preset's methods need; {(label, pairs): path}.
    ``progress``: a progress bar (or lines) on stderr for each collection and PPO run; ``draw``:
    the stage and data draw whose seeds make the data (mixgail/experiments/stage.py)."""
    data_dir = out / "data"
    data_dir.mkdir(parents=True, exist_ok=True)
    paths: dict[DataKey, Path] = {}
    eval_seed = None if draw == DEV else draw.eval_seed  # dev draw 0: the calls as they always were
    source = preset_expert_source(preset, data_dir, draw, log, progress)
    for method in preset.methods:
        key = ("expert", method.expert_pairs)
        if key not in paths:
            paths[key] = expert_dataset(preset.env, method.expert_pairs, data_dir, seed=draw.expert_seed,
                                        policy=source, log=log, env_kwargs=preset.env_kwargs, progress=progress,
                                        eval_seed=eval_seed)
        if method.negative_pairs:
            key, negatives = negative_key(preset, method), preset.negatives_of(method)
            if key not in paths:
                steps = env_profile(preset.env).negative_train_steps or GENERIC_NEGATIVE_TRAIN_STEPS
                made = (data_path(out, key) / "main_data.hdf5").exists()
                expert = None if made else load_demonstrations(paths[("expert", method.expert_pairs)])
                paths[key] = negative_dataset(
                    preset.env, method.negative_pairs, data_dir, steps, seed=draw.negative_seed, log=log,
                    env_kwargs=preset.env_kwargs, progress=progress, source_seed=draw.negative_ppo_seed,
                    reference=None if expert is None else expert.score_reference, choice=negatives.choice,
                    window=negatives.window, path=data_path(out, key),
                    record_name=negative_record(negatives.choice, preset.negative_source),
                )
        if "unlabelled" in method_roles(method.algo):
            key = pool_key(preset, method)
            if key not in paths:
                paths[key] = pool_dataset(paths[("expert", method.expert_pairs)], paths[negative_key(preset, method)],
                                          data_path(out, key), seed=draw.negative_seed, log=log)
    for path in sorted(set(paths.values())):
        log("  " + describe(path))
    return paths


def planned_data(preset: Preset, out: Path) -> dict[DataKey, Path]:
    """Where :func:`prepare_data` will put each dataset of ``preset``, without making any: the
    run configs can then be checked against existing runs before any data is made."""
    keys = [key for m in preset.methods for key in (("expert", m.expert_pairs), negative_key(preset, m),
                                                     *role_keys(preset, m).values())]
    return {key: data_path(out, key) for key in keys}


def make_specs(
    preset: Preset, seeds: int, out: Path, data: dict[DataKey, Path], overrides: dict[str, Any] | None = None,
    draw: Draw = DEV,
) -> list[RunSpec]:
    """One RunSpec per (method, seed), configs fully resolved; ``draw``'s training seeds and
    evaluation episodes (dev draw 0: seeds 0.., the env's protocol)."""
    if seeds <= 0:
        raise MixgailError(f"seeds must be > 0, got {seeds}")
    if draw != DEV:
        for key in ("seed", "eval_seed"):
            if key in (overrides or {}) or any(key in m.overrides for m in preset.methods):
                raise MixgailError(f"{key} is set by the stage ({draw.name}); do not set it with --set or --tuned")
    specs = []
    stage_fields = {} if draw == DEV else {"eval_seed": draw.eval_seed}
    for method in preset.methods:
        if is_offline(method.algo):
            specs += [offline_spec(preset, method, seed, out, data, overrides, stage_fields)
                      for seed in draw.train_seeds(seeds)]
            continue
        for seed in draw.train_seeds(seeds):
            defaults = env_profile(preset.env).train_defaults or {}
            # A --set key the method does not read is not its setting (GAIL reads no eta): left out,
            # as config.json always left it, rather than refused as another method's.
            fields: dict[str, Any] = {**defaults, **method.overrides, **read_by(method.algo, overrides or {})}
            fields.update(
                **stage_fields, label=method.label, algo=method.algo, env=preset.env, steps=preset.steps, seed=seed,
                env_kwargs=dict(preset.env_kwargs),
                expert=str(data[("expert", method.expert_pairs)]),
                negative=str(data[negative_key(preset, method)]) if method.negative_pairs else "",
                **({"unlabelled": str(data[pool_key(preset, method)])}
                   if "unlabelled" in method_roles(method.algo) else {}),
            )
            config = AdversarialConfig(**fields)  # validates now, not in a worker
            specs.append(RunSpec(str(out / method.slug / f"seed_{seed}"), config.to_dict()))
    return specs


def offline_spec(preset: Preset, method: MethodSpec, seed: int, out: Path, data: dict[DataKey, Path],
                 overrides: dict[str, Any] | None, stage_fields: dict[str, Any]) -> RunSpec:
    """The RunSpec of offline ``method``'s run with ``seed``: its config's defaults, the preset's
    gradient-step budget (``Preset.grad_steps``; None: the config's own) and a dataset per role;
    of ``overrides`` only the keys its config has (the command line refuses the others,
    :func:`mixgail.experiments.presets.check_offline_settings`). Its kind is its algo."""
    from mixgail.trainers.offline_methods import OFFLINE_METHODS

    config_type, names = OFFLINE_METHODS[method.algo].config, offline_fields(method.algo)
    fields: dict[str, Any] = {k: v for k, v in {**method.overrides, **(overrides or {})}.items() if k in names}
    fields.update(stage_fields, env=preset.env, seed=seed, env_kwargs=dict(preset.env_kwargs),
                  **{role: str(data[key]) for role, key in role_keys(preset, method).items()})
    if preset.grad_steps is not None:
        fields["steps"] = preset.grad_steps
    config = config_type(**fields)  # validates now, not in a worker
    return RunSpec(str(out / method.slug / f"seed_{seed}"), config.to_dict(), kind=method.algo)


def changed_settings(spec: RunSpec) -> list[str]:
    """The settings in which ``spec`` differs from the run already in its directory.

    Compares the spec's config with the run's config.json key by key. A key the stored file
    lacks counts as unchanged when the spec holds the value runs without that field ran with:
    its default, or its old default where that changed since (``LEGACY_DEFAULTS``). Empty when
    the directory holds no config.json yet, or an unreadable one (the run itself then reports it).
    """
    path = Path(spec.run_dir) / "config.json"
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError):
        return []
    if not isinstance(stored, dict):
        return []
    if spec.kind != "adversarial":  # an offline run's config.json: its config's fields, all written
        expected = json.loads(json.dumps(spec.config))
        return [f"{key} ({stored.get(key, 'not set')!r} -> {expected.get(key, 'not used')!r})"
                for key in sorted(set(stored) | set(expected))
                if key not in RECORDED_ONLY and stored.get(key) != expected.get(key)]
    expected = json.loads(json.dumps(AdversarialConfig.from_dict(dict(spec.config)).run_dict()))
    defaults = json.loads(json.dumps({**AdversarialConfig().to_dict(), **LEGACY_DEFAULTS}))
    changed = []
    for key in sorted(set(stored) | set(expected)):
        if key in RECORDED_ONLY:
            continue
        if key not in stored:
            if expected[key] != defaults.get(key):
                changed.append(f"{key} (not set -> {expected[key]!r})")
        elif key not in expected:
            changed.append(f"{key} ({stored[key]!r} -> not used)")
        elif stored[key] != expected[key]:
            changed.append(f"{key} ({stored[key]!r} -> {expected[key]!r})")
    return changed


def check_existing_runs(specs: Sequence[RunSpec], force: bool = False,
                        log: Callable[[str], None] = print) -> None:
    """Refuse to continue or skip runs made with other settings than ``specs``; with ``force``,
    delete those runs so that they start again (nothing else is touched).

    Raises:
        MixgailError: a run directory holds a run with other settings (and not ``force``);
            the message names the run and the differing keys.
    """
    stale = [(spec, keys) for spec in specs if (keys := changed_settings(spec))]
    if not stale:
        return
    if not force:
        spec, keys = stale[0]
        more = f" (and {len(stale) - 1} more runs)" if len(stale) > 1 else ""
        raise MixgailError(
            f"{spec.run_dir}{more} was made with other settings: {', '.join(keys)}; use another --out, "
            f"or --force to delete those runs and start them again"
        )
    for spec, keys in stale:
        log(f"--force: deleting {spec.run_dir} (made with other settings: {', '.join(keys)})")
        shutil.rmtree(spec.run_dir)


def record_searches(preset: Preset, seeds: int, out: Path, overrides: dict[str, Any]) -> None:
    """Write ``out/search.json``: per column, the searches that chose its settings (its tuning
    and the defaults' searches it inherits), and this experiment's runs as candidates where
    ``overrides`` (``--set``, ``--paper``) make it a variant (mixgail/experiments/searches.py)."""
    columns = {m.label: column_entries(m.algo, fixed={*m.overrides, *overrides}, tuned=m.search)
               for m in preset.methods}
    variants = []
    for m in preset.methods if overrides else ():
        # An offline column reads only its config's keys and spends no env step on a candidate.
        read = {k: v for k, v in overrides.items() if not is_offline(m.algo) or k in offline_fields(m.algo)}
        if read:
            settings = ", ".join(f"{k}={v}" for k, v in sorted(read.items()))
            variants.append(SearchEntry("variant", f"{m.label} with {settings}", 1, seeds,
                                        0 if is_offline(m.algo) else preset.steps, (preset.env,), str(out / m.slug),
                                        tuple(sorted(read))))
    merge_ledger(out, columns, variants)



def run_experiment(
    preset: Preset,
    seeds: int,
    out: str | Path,
    backend: str = "local",
    address: str | None = None,
    workers: int | None = None,
    overrides: dict[str, Any] | None = None,
    show_progress: bool = True,
    log: Callable[[str], None] = print,
    force: bool = False,
    draw: Draw = DEV,
    protocol: dict[str, Any] | None = None,
    baseline: str | None = None,
) -> tuple[Report, list[RunResult]]:
    """Run a preset end to end and write its report into ``out``.

    Run again with the same arguments, it skips finished runs and resumes unfinished ones;
    runs already in ``out`` that were made with other settings are refused
    (:func:`check_existing_runs`), or with ``force`` deleted and started again. ``draw``: the
    stage and data draw (mixgail/experiments/stage.py), recorded in ``out/stage.json`` with
    ``protocol`` (a test stage's, :mod:`mixgail.experiments.protocol`); ``out`` holding another
    stage's or draw's runs or data is refused. ``baseline``: the report's baseline column (None:
    the one a previous report of ``out`` used, else the first GAIL column)."""
    out = Path(out)
    if seeds <= 0:
        raise MixgailError(f"seeds must be > 0, got {seeds}")
    # Checked before anything is made: another stage's directory, another expert source, a changed preset.
    check_stage(out, draw, protocol)
    check_expert_source(out / "data", preset.env, resolve_expert_source(preset.env, preset.expert_source))
    for m in preset.methods:
        if m.negative_pairs:
            negatives = preset.negatives_of(m)
            check_negative_source(out / "data", resolve_negative_source(preset.env, negatives.choice),
                                  negative_record(negatives.choice, preset.negative_source))
            check_negative_window(data_path(out, negative_key(preset, m)), negatives.window)
    if preset.steps == TASK_SIZED:  # sized from the expert's run, which the data phase trains anyway
        out.mkdir(parents=True, exist_ok=True)
        claim_stage(out, draw, protocol)
        source = preset_expert_source(preset, out / "data", draw, log, show_progress)
        preset = size_budget(preset, out / "data", source, log)
    check_existing_runs(make_specs(preset, seeds, out, planned_data(preset, out), overrides, draw),
                        force=force, log=log)
    out.mkdir(parents=True, exist_ok=True)
    claim_stage(out, draw, protocol)
    record_searches(preset, seeds, out, overrides or {})
    log(preset.title if draw == DEV or draw.name in preset.title else f"{preset.title} ({draw.name})")
    data = prepare_data(preset, out, log, progress=show_progress, draw=draw)
    specs = make_specs(preset, seeds, out, data, overrides, draw)
    n = len(preset.methods)
    offline = sorted({s.config["steps"] for s in specs if s.kind != "adversarial"})
    each = f"{preset.steps:,} env steps each" + (
        f"; the offline columns {'/'.join(f'{k:,}' for k in offline)} gradient steps and 0 env steps" if offline else "")
    log(f"{len(specs)} runs ({n} method{'s' if n != 1 else ''} x {seeds} seeds, {each}) on the {backend} backend")
    train, copies = split_twins(specs)
    for source, twin in copies:
        log(f"{twin.run_dir}: the same run as {source.run_dir} (same config but the label); copied once it finishes")
    results = run_sweep(train, backend=backend, workers=workers, address=address, show_progress=show_progress, log=log)
    for run_dir in fill_twins(copies):
        results.append(RunResult(run_dir, "failed", message="the run it copies did not finish"))
    failed = [r for r in results if r.status == "failed"]
    for r in failed:
        log(f"FAILED {r.run_dir}: {r.message}")
    report = write_report(out, title=preset.title, baseline=baseline)
    return report, results
