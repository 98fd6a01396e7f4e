"""Rollouts, buffers and demonstration datasets (see docs/datasets.md)."""

from __future__ import annotations


def __getattr__(name: str):
    # The package's facade (docs/datasets.md): lazy, so that importing one submodule does not
    # pull in the others.
    if name in ("to_transitions", "load_demonstrations", "save_demonstrations"):
        from mixgail.data import demonstrations

        return getattr(demonstrations, name)
    raise AttributeError(f"module 'mixgail.data' has no attribute {name!r}")


__all__ = ["load_demonstrations", "save_demonstrations", "to_transitions"]
