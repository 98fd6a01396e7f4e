"""Training settings given on an experiment's command line: ``--set KEY=VALUE`` (one value for
every run) and ``--grid KEY=V1,V2,...`` (the values a tuning search tries).

Values are read as JSON (``0.02``, ``true``, ``[64, 64]``), else taken as strings (``knn``),
then checked against the config field's type, so a wrong type is a one-line error before
anything is made.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from typing import Any

from mixgail.errors import MixgailError
from mixgail.experiments.presets import Preset, read_by, reads
from mixgail.trainers.config import AdversarialConfig

SET_BY_EXPERIMENT = {"label": "the preset", "algo": "the preset", "env": "--env", "steps": "--steps",
                     "seed": "--seeds", "expert": "the preset's data", "negative": "the preset's data",
                     "env_kwargs": "the preset"}
"""Training settings that an experiment's --set or --grid may not give, and what sets them."""

_TYPES = {f.name: str(f.type) for f in dataclasses.fields(AdversarialConfig)}


def _key(key: str, option: str, preset: Preset) -> str:
    key = key.strip()
    if key not in _TYPES:
        known = ", ".join(sorted(set(_TYPES) - set(SET_BY_EXPERIMENT)))
        raise MixgailError(f"{option} {key}: unknown setting; known: {known}")
    if key in SET_BY_EXPERIMENT:
        raise MixgailError(f"{option} {key}: set by {SET_BY_EXPERIMENT[key]}, not by {option}")
    read = values_read(preset, key)
    if len(read) > 1:
        raise MixgailError(f"{option} {key}: the preset's methods differ in it, so one value for all would "
                           f"erase the comparison")
    if not read:
        raise MixgailError(f"{option} {key}: no method of the preset reads it "
                           f"({', '.join(m.label for m in preset.methods)}), so it would change nothing")
    return key


def _key_and_text(item: str, option: str, usage: str, preset: Preset, empty_value: bool = False) -> tuple[str, str]:
    """``KEY=TEXT`` split and its key checked (:func:`_key`); a one-line error naming ``usage``
    for an item that is not one (``empty_value``: ``KEY=`` is allowed)."""
    key, sep, text = item.partition("=")
    if not sep or not key.strip() or (not empty_value and not text.strip()):
        raise MixgailError(f"{option} takes {usage}, got {item!r}")
    return _key(key, option, preset), text


def values_read(preset: Preset, key: str) -> set[str]:
    """The distinct values of ``key`` among the preset's methods that read it (a method's own
    override, else its default), as JSON. One value (Table II's ratios all decay eta; GAIL does
    not read eta) means a --set of it for every run compares the same methods, with another value.
    """
    values = set()
    for method in preset.methods:
        if not reads(method.algo, key):
            continue
        config = AdversarialConfig(**{**method.overrides, "algo": method.algo})
        values.add(json.dumps(getattr(config, key), sort_keys=True, default=str))
    return values


def _value(text: str) -> object:
    """JSON if it reads as JSON, else the text itself."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def typed_setting(key: str, value: object, option: str = "--set") -> object:
    """``value`` as the config field ``key``'s type, or a one-line error naming ``option``."""
    annotation = _TYPES[key]

    def is_int(v: object) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    if annotation == "float" and (is_int(value) or isinstance(value, float)):
        return float(value)
    if annotation == "int" and is_int(value):
        return value
    if annotation == "bool" and isinstance(value, bool):
        return value
    if annotation.startswith("str") and isinstance(value, str):
        return value
    if annotation.startswith("tuple[int") and isinstance(value, (list, tuple)) and value and all(is_int(v) for v in value):
        return tuple(value)
    raise MixgailError(f"{option} {key}: expected {annotation}, got {value!r}")


def _check(preset: Preset, settings: dict[str, Any]) -> None:
    """Every value checked now, before anything is made, on each method that reads it (a run is
    given only the settings its method reads: mixgail/experiments/runner.py ``make_specs``)."""
    for method in preset.methods:
        AdversarialConfig(**{**method.overrides, "algo": method.algo, **read_by(method.algo, settings)})


def parse_settings(items: list[str], preset: Preset) -> dict[str, object]:
    """``--set KEY=VALUE`` items as config overrides.

    Raises:
        MixgailError: not KEY=VALUE, an unknown key, a key the experiment sets itself or that
            the preset's methods differ in, a value of the wrong type or out of range.
    """
    overrides: dict[str, object] = {}
    for item in items:
        key, text = _key_and_text(item, "--set", "KEY=VALUE", preset, empty_value=True)
        overrides[key] = typed_setting(key, _value(text))
    _check(preset, overrides)
    return overrides


def parse_grid(items: list[str], preset: Preset) -> dict[str, list[object]]:
    """``--grid KEY=V1,V2,...`` items as {key: [values]} (``policy_hidden=[32,32],[64,64]``
    gives two tuples).

    Raises:
        MixgailError: as :func:`parse_settings`, and a key given twice.
    """
    grid: dict[str, list[object]] = {}
    for item in items:
        key, text = _key_and_text(item, "--grid", "KEY=V1,V2,...", preset)
        if key in grid:
            raise MixgailError(f"--grid {key}: given twice; list every value in one --grid")
        try:
            values = json.loads(f"[{text}]")
        except ValueError:  # words among them (knn,exact): each item on its own
            values = [_value(v.strip()) for v in text.split(",")]
        grid[key] = [typed_setting(key, v, "--grid") for v in values]
    for point in itertools.product(*grid.values()):  # every point the search will run
        _check(preset, dict(zip(grid, point)))
    return grid


def parse_points(items: list[str], preset: Preset) -> list[dict[str, object]]:
    """``--point KEY=V,KEY=V`` items as the shared points of a search listed one by one
    (``mixgail tune``; ``defaults``: the point that sets nothing). A value may hold commas inside
    brackets (``policy_hidden=[32,32],max_kl=0.02``).

    Raises:
        MixgailError: as :func:`parse_settings`, and a key given twice in one point.
    """
    points = []
    for item in items:
        if item.strip() == "defaults":
            points.append({})
            continue
        pairs: list[str] = []
        for piece in item.split(","):  # a piece without "=" continues the previous value ([32,32])
            if "=" in piece or not pairs:
                pairs.append(piece)
            else:
                pairs[-1] += "," + piece
        point: dict[str, object] = {}
        for pair in pairs:
            if "=" not in pair:
                raise MixgailError(f"--point takes KEY=V,KEY=V,... or defaults, got {item!r}")
            key, text = _key_and_text(pair, "--point", "KEY=V,KEY=V,... or defaults", preset)
            if key in point:
                raise MixgailError(f"--point {item}: {key} given twice")
            point[key] = typed_setting(key, _value(text.strip()), "--point")
        _check(preset, point)
        points.append(point)
    return points


def parse_method_grids(items: list[str], preset: Preset) -> dict[str, dict[str, list[object]]]:
    """``--grid-for LABEL:KEY=V1,V2,...`` items as {label: {key: [values]}}: one method's own
    search space (``mixgail tune``), beside the ``--grid`` every method shares. A method may
    search a setting the preset's methods differ in (MixGAIL's CoR offset), but not one it
    does not read or one that makes it the method it is (its own overrides).

    Raises:
        MixgailError: not LABEL:KEY=V1,..., an unknown label, a key the method does not read,
            one of its defining settings, or as :func:`parse_grid`.
    """
    from dataclasses import replace

    by_label = {m.label.lower(): m for m in preset.methods} | {m.slug: m for m in preset.methods}
    items_by_method: dict[str, list[str]] = {}
    for item in items:
        label, sep, rest = item.rpartition(":")
        if not sep or not label.strip() or "=" not in rest:
            raise MixgailError(f"--grid-for takes LABEL:KEY=V1,V2,..., got {item!r}")
        method = by_label.get(label.strip().lower())
        if method is None:
            raise MixgailError(f"--grid-for {label.strip()}: not a method of {preset.name}; its methods: "
                               f"{', '.join(m.label for m in preset.methods)}")
        key = rest.partition("=")[0].strip()
        if not reads(method.algo, key):
            raise MixgailError(f"--grid-for {method.label}:{key}: {method.algo} does not read {key}")
        if key in method.overrides:
            raise MixgailError(f"--grid-for {method.label}:{key}: it is what makes the column {method.label} "
                               f"({key}={method.overrides[key]!r}), so it is not tuned")
        items_by_method.setdefault(method.label, []).append(rest)
    alone = {label: replace(preset, methods=tuple(m for m in preset.methods if m.label == label))
             for label in items_by_method}
    return {label: parse_grid(rest, alone[label]) for label, rest in items_by_method.items()}

