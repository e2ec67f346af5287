"""``edlc fixtures``: check or regenerate the stored regression fixtures (datasets/fixtures/)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from edlc.cli.common import cli_errors, fail

__all__ = ["register"]

fixtures_app = typer.Typer(
    help="Check or regenerate the stored regression fixture runs.", no_args_is_help=True
)

DEFAULT_FOLDER = Path("datasets/fixtures")
"""The repository's fixture folder, relative to the current directory."""

_Folder = Annotated[
    Path,
    typer.Option(help="Fixture folder (with fixtures.toml); default: datasets/fixtures here."),
]


@fixtures_app.command("check")
@cli_errors
def check(
    names: Annotated[list[str] | None, typer.Argument(help="Fixtures (default: all).")] = None,
    folder: _Folder = DEFAULT_FOLDER,
) -> None:
    """Re-simulate every fixture and compare it with its stored recording."""
    from edlc.testing.fixtures import check_fixture, select_specs

    problems = []
    for spec in select_specs(folder, names):
        problem = check_fixture(spec, folder)
        typer.echo(problem or f"{spec.name}: identical")
        if problem:
            problems.append(problem)
    if problems:
        raise fail(f"{len(problems)} fixture(s) differ; `edlc fixtures update` if that is intended")


@fixtures_app.command("update")
@cli_errors
def update(
    names: Annotated[list[str] | None, typer.Argument(help="Fixtures (default: all).")] = None,
    folder: _Folder = DEFAULT_FOLDER,
) -> None:
    """Regenerate fixtures on purpose and print what changed."""
    from edlc.testing.fixtures import update_fixtures

    for line in update_fixtures(folder, names or None):
        typer.echo(line)


def register(app: typer.Typer) -> None:
    """Add the ``fixtures`` group to the app."""
    app.add_typer(fixtures_app, name="fixtures")
