"""`mixgail torcs install` and `mixgail torcs doctor`: set up the real TORCS backend."""

from __future__ import annotations

from pathlib import Path

import typer

from mixgail.cli.app import app

torcs_app = typer.Typer(
    help="The real TORCS simulator (mixgail/Torcs-v0): build the bridge robot, check the setup.",
    no_args_is_help=True,
)
app.add_typer(torcs_app, name="torcs")


@torcs_app.command("install")
def install_cmd(
    source: Path = typer.Option(None, "--source", help="A torcs 1.3.7 source tree or orig tarball (default: apt-get source --download-only torcs)."),
    force: bool = typer.Option(False, "--force", help="Fetch the headers and rebuild the robot even if cached."),
) -> None:
    """Build the bridge robot from Debian's TORCS headers into the user cache (no system writes)."""
    from mixgail.envs.torcs.install import cache_dir, install

    paths = install(source=source, force=force, log=typer.echo)
    typer.echo(f"TORCS ready: {paths.bin} (data {paths.data}); robot {paths.robot}")
    typer.echo(f"cache: {cache_dir()}; check with `mixgail torcs doctor`")


@torcs_app.command("doctor")
def doctor_cmd(
    launch: bool = typer.Option(True, "--launch/--no-launch", help="Also start TORCS once and drive a few steps."),
) -> None:
    """Say what is installed and what is missing, with the exact commands that fix it."""
    from mixgail.envs.torcs.doctor import doctor
    from mixgail.envs.torcs.install import installed_tracks

    checks = doctor(launch=launch)
    for c in checks:
        typer.echo(f"{'ok ' if c.ok else 'MISSING'} {c.name:14s} {c.detail}")
    missing = [c for c in checks if not c.ok]
    if missing:
        typer.echo("\nto fix, run:")
        for c in missing:
            typer.echo(f"  {c.fix}")
        raise typer.Exit(1)
    tracks = installed_tracks()
    typer.echo(f"\n{len(tracks)} tracks installed: {', '.join(sorted(tracks))}")
