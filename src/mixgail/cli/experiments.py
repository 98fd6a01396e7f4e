"""`mixgail demo`, `mixgail experiment`, `mixgail report`."""

from __future__ import annotations

from pathlib import Path

import typer

from mixgail.cli.app import app


@app.command()
def demo(
    quick: bool = typer.Option(False, "--quick", help="A smaller run (about 3 minutes)."),
    out: Path = typer.Option(Path("runs/demo"), "--out", help="Output directory."),
) -> None:
    """The main job: scripted expert -> expert and negative datasets -> GAIL vs MixGAIL on RCCar-v0."""
    typer.echo(
        "mixgail demo will: drive RCCar-v0 with the scripted expert, collect expert and negative "
        "datasets, train GAIL and MixGAIL with BC pretraining over several seeds, and write a "
        f"Table III comparison, learning curves and drive animations to {out}. "
        "(The training pipeline is not wired into the demo yet.)"
    )
