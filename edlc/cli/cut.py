"""``edlc cut``: some episodes of a run as a run file of their own (:mod:`edlc.experiment.cut`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from edlc.cli.common import check_run_file, cli_errors, print_err

__all__ = ["cut", "register"]


@cli_errors
def cut(
    run: Annotated[Path, typer.Argument(help="The recorded run to cut.")],
    episodes: Annotated[
        str,
        typer.Option(
            "--episodes", metavar="A:B", help="The episodes to keep (inclusive, from 1; A:, :B, A)."
        ),
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="The cut's MCAP file.")],
) -> None:
    """Cut episodes A..B of a run into a self-contained run file that verifies on its own.

    The cut keeps:
      the attachments (scenario, design, teachers) and the run record;
      every channel, also those with no message in the range;
      the graph and teacher models in force at A;
      a snapshot at the start of A, re-recorded from the nearest one before it.
    Its run record names the parent (file, sha256) and the range.
    It is checked against the parent before it is written:
    edlc diff CUT RUN --episodes A:B is identical,
    edlc replay CUT --verify re-creates it from its own start.

    Examples:
        edlc cut runs/cat.mcap --episodes 25:27 -o runs/cat-25-27.mcap
        edlc replay runs/cat-25-27.mcap --verify
        edlc diff runs/cat-25-27.mcap runs/cat.mcap --episodes 25:27
    """
    from edlc.experiment.cut import cut as cut_run
    from edlc.replay.playback import parse_episodes

    selected = parse_episodes(episodes)
    check_run_file(run)
    result = cut_run(run, selected, out, progress=print_err)
    typer.echo(result.describe())


def register(app: typer.Typer) -> None:
    """Add the ``cut`` command to the app."""
    app.command("cut")(cut)
