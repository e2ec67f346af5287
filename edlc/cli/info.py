"""``edlc info``: summarise a recorded run (also a truncated one)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from edlc.cli.common import cli_errors, json_text, print_err

__all__ = ["info", "register"]


@cli_errors
def info(
    run: Annotated[Path, typer.Argument(exists=True, dir_okay=False, help="The run file (.mcap).")],
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the summary as one JSON object.")
    ] = False,
) -> None:
    """Summarise a recorded run: ticks, episodes, topics, config, teachers, episode rewards.

    A truncated file (e.g. a killed run) is summarised as far as it can be read, with a warning.

    Examples:
        edlc info runs/paper-static.mcap
        edlc info runs/paper-static.mcap --json | jq .episode_rewards
    """
    from edlc.record.info import format_summary, run_summary

    summary = run_summary(run)
    if not summary["complete"]:
        print_err(
            f"warning: {run} is incomplete (not closed properly); showing what could be "
            f"read. Repair it with: edlc recover {run} -o FIXED.mcap"
        )
    for text in summary["warnings"]:
        if "damaged" in text or "skipped" in text or "left out" in text:
            print_err(f"warning: {text}")
    typer.echo(json_text(summary, sort_keys=True) if as_json else format_summary(summary))


def register(app: typer.Typer) -> None:
    """Add the ``info`` command to the app."""
    app.command("info")(info)
