"""The Typer application that every command module registers on.

Command modules (``mixgail.cli.<group>``) import :data:`app` and add their commands; they stay
thin: parse, build a config, call one library function.
"""

from __future__ import annotations

import typer

app = typer.Typer(
    name="mixgail",
    help="Imitation learning from expert and negative demonstrations (MixGAIL, GAIL, BC).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """Imitation learning from expert and negative demonstrations (MixGAIL, GAIL, BC)."""
