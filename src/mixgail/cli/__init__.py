"""Command-line entry point ``mixgail``.

User mistakes (:class:`~mixgail.errors.MixgailError`, missing files) are printed as one line
on stderr with exit status 1; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import importlib
import sys

from mixgail.cli.app import app

# One module per command group; each registers its commands on `app` when imported.
_COMMAND_MODULES = ("envs", "rl", "data", "train", "experiments", "torcs", "export")


def _load_commands() -> None:
    for name in _COMMAND_MODULES:
        try:
            importlib.import_module(f"mixgail.cli.{name}")
        except ModuleNotFoundError as exc:  # a group not written yet
            if exc.name != f"mixgail.cli.{name}":
                raise


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status (also used as the console script)."""
    from mixgail.errors import MixgailError

    _load_commands()
    try:
        # Standalone mode: Typer prints usage errors itself and raises SystemExit.
        app(args=argv, prog_name="mixgail")
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except MixgailError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError) as exc:
        print(f"error: {exc.strerror or exc}: {exc.filename}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
