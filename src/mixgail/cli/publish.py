"""`mixgail publish`: a results tree cut to what its reports and analyses read."""

from __future__ import annotations

from pathlib import Path

import typer

from mixgail.cli.app import app


@app.command("publish")
def publish_command(
    src: Path = typer.Argument(..., help="A results tree: an experiment or tuning directory, or a folder of them."),
    dest: Path = typer.Argument(..., help="A new (or empty) folder to write the published tree to."),
    force: bool = typer.Option(False, "--force", help="Replace DEST when an earlier mixgail publish made it."),
    datasets: bool = typer.Option(False, "--datasets", help="Also publish the datasets' arrays (main_data.hdf5, "
                                  "gzip-compressed; read as they are), where SRC has them."),
    sources: bool = typer.Option(False, "--sources", help="Also publish what remakes the datasets: the PPO "
                                 "expert's and the negatives' policy checkpoints, the data records and the "
                                 "datasets' SHA-256 (small where the arrays are not; docs/results/README.md)."),
) -> None:
    """Copy SRC's runs (config.json and a slim progress.csv: the columns the report and the published
    analyses read), reports, dataset metadata and negative_source.json to DEST; a run equal to one
    in another folder is stored once and referenced (reused.json). Format: mixgail.experiments.publish."""
    from mixgail.experiments.publish import publish

    result = publish(src, dest, force=force, datasets=datasets, sources=sources)
    for run, original in result.reused:
        typer.echo(f"reused: {run} -> {original}")
    typer.echo(
        f"wrote {result.dest}: {result.runs} runs ({result.runs - len(result.reused)} stored, "
        f"{len(result.reused)} reused) in {result.run_bytes / 2**20:.2f} MiB (their config.json and progress.csv: "
        f"{result.source_bytes / 2**20:.2f} MiB), {result.published_bytes / 2**20:.2f} MiB in all"
    )
