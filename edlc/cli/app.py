"""The ``edlc`` application: global options and the registration of every command group.

Each command module (one per command or group) exposes ``register(app)``; a module that fails to
import stops the app with its error. Heavy libraries (numpy, pandas, mcap, numba, rich's tables,
rerun, dask, pymunk) and edlc's own engine (``edlc.record``, ``edlc.experiment``, ``edlc.sim``)
are imported inside the commands that need them, so that ``edlc --help`` loads only typer
(``tests/test_cli_startup.py`` checks it; ``benchmarks/startup.py`` times it).
"""

from __future__ import annotations

from typing import Annotated

import typer

from edlc import __version__
from edlc.cli import (
    cut,
    cycle,
    deploy,
    diff,
    export,
    fixtures,
    info,
    recover,
    registry,
    replay,
    report,
    retrain,
    scenario,
    simulate,
    sweep,
    track,
    xbt,
)
from edlc.cli.common import set_debug

__all__ = ["app", "main"]

app = typer.Typer(
    name="edlc",
    help=(
        "Run, record, replay and improve experiments with adaptive robot swarms.\n\n"
        "Robots run Extended Behaviour Trees, learn from teachers, and every tick is recorded "
        "to MCAP."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
    context_settings={"help_option_names": ["-h", "--help"]},
)

# One module per command or command group, each with ``register(app)``; the order is --help's.
COMMANDS = (
    simulate,
    scenario,
    replay,
    cut,
    diff,
    info,
    export,
    recover,
    report,
    retrain,
    deploy,
    registry,
    cycle,
    sweep,
    track,
    xbt,
    fixtures,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"edlc {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Show the version and exit."
        ),
    ] = False,
    debug: Annotated[
        bool, typer.Option("--debug", help="Show tracebacks instead of one-line errors.")
    ] = False,
) -> None:
    set_debug(debug)


for _module in COMMANDS:
    _module.register(app)


def main() -> None:
    """Console-script entry point."""
    app()
