"""``edlc recover``: rewrite a crashed or truncated run into a complete file."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from edlc.cli.common import cli_errors

__all__ = ["recover", "register"]


@cli_errors
def recover(
    broken: Annotated[
        Path, typer.Argument(exists=True, dir_okay=False, help="The damaged run file.")
    ],
    output: Annotated[
        Path,
        typer.Option("--output", "-o", dir_okay=False, help="Where to write the repaired file."),
    ],
    force: Annotated[bool, typer.Option("--force", help="Overwrite OUTPUT if it exists.")] = False,
) -> None:
    """Rewrite every readable message of a crashed or truncated run into a complete file.

    Examples:
        edlc recover runs/killed.mcap -o runs/killed-fixed.mcap
    """
    from edlc.record.recover import recover as do_recover

    report = do_recover(broken, output, overwrite=force)
    typer.echo(report.describe())


def register(app: typer.Typer) -> None:
    """Add the ``recover`` command to the app."""
    app.command("recover")(recover)
