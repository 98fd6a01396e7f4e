"""`mixgail collect`, `mixgail datasets info`, `mixgail datasets export-minari`."""

from __future__ import annotations

from pathlib import Path

import typer

from mixgail.cli.app import app

datasets_app = typer.Typer(
    name="datasets", help="Inspect and export demonstration datasets.", no_args_is_help=True
)
app.add_typer(datasets_app, name="datasets")


@app.command()
def collect(
    env: str = typer.Option(..., "--env", help="Env id, e.g. RCCar-v0 or Pendulum-v1."),
    policy: str = typer.Option(
        ..., "--policy", help="'scripted' (the envs' pure-pursuit driver) or a policy checkpoint path."
    ),
    pairs: int = typer.Option(..., "--pairs", help="Exact number of state-action pairs to keep."),
    label: str = typer.Option(..., "--label", help="expert | negative."),
    seed: int = typer.Option(..., "--seed", help="Seed (sub-env i is reset with seed + i)."),
    out: Path = typer.Option(..., "--out", help="Dataset path to write (a Minari dataset directory)."),
    noise: float = typer.Option(
        0.0, "--noise", help="Gaussian action noise std, as a fraction of each action's half range."
    ),
    speed_scale: float = typer.Option(
        1.0, "--speed-scale", help="Scripted driver on Racing-v0 only: multiply its target speed (>1: too fast)."
    ),
    crashed_only: bool = typer.Option(
        False, "--crashed-only", help="Keep only episodes that end in a crash (negative demonstrations)."
    ),
    deterministic: bool = typer.Option(
        False, "--deterministic", help="Checkpoint only: act with the Gaussian mean instead of sampling."
    ),
    num_envs: int = typer.Option(1, "--num-envs", help="Parallel sub-envs (1 gives an unbiased episode sample)."),
    max_env_steps: int | None = typer.Option(
        None, "--max-env-steps", help="Give up after this many env steps (default 20 * pairs + 100 episodes)."
    ),
    force: bool = typer.Option(False, "--force", help="Replace an existing mixgail dataset at --out (nothing else is ever replaced)."),
) -> None:
    """Collect exactly N state-action pairs with per-episode metadata into a dataset."""
    from mixgail.data.collect import collect as collect_pairs
    from mixgail.data.demonstrations import save_demonstrations

    from mixgail.outputs import claim_output

    with claim_output(out, "dataset", force=force):  # fail before spending time on collection
        demos = collect_pairs(
            env, policy, pairs, label, seed, noise=noise, speed_scale=speed_scale,
            deterministic=deterministic, crashed_only=crashed_only, num_envs=num_envs,
            max_env_steps=max_env_steps,
        )  # fmt: skip
        save_demonstrations(demos, out, force=force)
    typer.echo(
        f"wrote {out}: {demos.num_pairs} {demos.label} pairs, {demos.num_episodes} episodes, "
        f"mean return {demos.mean_return:.4g}, crash rate {demos.crash_rate:.0%}"
    )


@datasets_app.command("info")
def info(path: Path = typer.Argument(..., help="Dataset path.")) -> None:
    """Print pair and episode counts, label, env, returns, lengths, crash rate, sources."""
    from rich.console import Console
    from rich.table import Table

    from mixgail.data.demonstrations import load_demonstrations, summarize

    summary = summarize(load_demonstrations(path))
    table = Table(title=str(path), show_header=False)
    table.add_column("field", style="bold")
    table.add_column("value")
    for key, value in summary.items():
        if isinstance(value, float):
            text = f"{value:.1%}" if key == "crash rate" else f"{value:.6g}"
        else:
            text = str(value)
        table.add_row(key, text)
    Console(width=200).print(table)


@datasets_app.command("export-minari")
def export_minari(
    path: Path = typer.Argument(..., help="Dataset path."),
    dataset_id: str = typer.Option(..., "--id", help="Minari id, e.g. mixgail/rccar-expert-v0."),
    force: bool = typer.Option(False, "--force", help="Replace an existing dataset with that id."),
) -> None:
    """Copy a dataset into Minari's local store so that minari.load_dataset(ID) finds it."""
    from mixgail.data.demonstrations import export_minari as export

    destination = export(path, dataset_id, force=force)
    typer.echo(f"exported {path} as Minari dataset {dataset_id} ({destination})")
