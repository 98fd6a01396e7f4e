"""Checkpoint files: atomic writes and safe (``weights_only``) loading.

A checkpoint is a ``torch.save`` of a plain dict holding only tensors, numbers, strings,
booleans, None, lists/tuples and dicts, so that ``torch.load(weights_only=True)`` can read it
without unpickling arbitrary objects. Every checkpoint carries a format marker
(:data:`FORMAT_KEY`) and a ``kind`` string (``"policy"``, ``"expert_state"``, ...), which is
how a file of the wrong kind is told apart from a corrupt one.
"""

from __future__ import annotations

import os
import pickle
import re
from pathlib import Path
from typing import Any

import torch

from mixgail.errors import MixgailError

FORMAT_KEY = "mixgail_checkpoint"
"""Key present in every mixgail checkpoint; its value is the format version."""
FORMAT_VERSION = 1


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: a temp file in the same directory, fsync, rename.

    A reader never sees a half-written file, and a crash leaves the old file (if any) intact.
    """
    from mixgail.outputs import temp_sibling

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(path)  # recognisable: the next run removes it if a kill -9 leaves it
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        if exc.filename is None:  # a failed write or close names no file: name the target
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Atomic text write (UTF-8); see :func:`atomic_write_bytes`."""
    atomic_write_bytes(path, text.encode("utf-8"))


def save_checkpoint(path: str | os.PathLike, state: dict[str, Any]) -> None:
    """Save ``state`` atomically to ``path`` (a ``kind`` entry is recommended).

    ``state`` must contain only weights-only-loadable values (tensors, numbers, strings,
    lists, dicts); numpy arrays must be converted to tensors first.
    """
    import io

    payload = dict(state)
    payload[FORMAT_KEY] = FORMAT_VERSION
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return (text.splitlines()[0] if text else type(exc).__name__)[:120]


def load_checkpoint(path: str | os.PathLike, kind: str | None = None) -> dict[str, Any]:
    """Load a checkpoint written by :func:`save_checkpoint`.

    Args:
        path: the file.
        kind: if given, the checkpoint's ``kind`` entry must equal it.

    Raises:
        MixgailError: the file is missing, not a torch file, truncated, contains objects that
            are not weights-only loadable (reported as refused, naming the object, never as
            corrupt), is not a mixgail checkpoint, or has the wrong kind.
            The message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise MixgailError(f"checkpoint not found: {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        found = re.search(r"(?i)unsupported (?:global: )?GLOBAL ([\w.]+)", str(exc))
        if found:  # a well-formed pickle that asks for code to run: say so, never "corrupt"
            raise MixgailError(
                f"refused checkpoint {path}: it holds objects other than tensors and plain values "
                f"(it asks for {found.group(1)}), which could run code when loaded; only load files "
                "from a trusted source"
            ) from None
        raise MixgailError(f"cannot read checkpoint {path}: corrupt or truncated file ({_first_line(exc)})") from None
    except Exception as exc:  # torch raises RuntimeError / UnpicklingError / EOFError / ...
        raise MixgailError(f"cannot read checkpoint {path}: corrupt or truncated file ({_first_line(exc)})") from None
    if not isinstance(state, dict) or FORMAT_KEY not in state:
        raise MixgailError(f"{path} is not a mixgail checkpoint")
    if kind is not None and state.get("kind") != kind:
        raise MixgailError(
            f"{path} is a {state.get('kind')!r} checkpoint, expected a {kind!r} checkpoint"
        )
    return state
