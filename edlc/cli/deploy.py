"""``edlc deploy``: point an alias (default ``deployed``) at a teacher version, or roll it back.

A thin layer over :meth:`edlc.lifecycle.registry.Registry.deploy` and
:meth:`~edlc.lifecycle.registry.Registry.rollback`.
"""

from __future__ import annotations

from typing import Annotated

import typer

from edlc.cli.common import AliasOpt, JsonOpt, RegistryOpt, cli_errors, echo_json

__all__ = ["deploy", "register"]


@cli_errors
def deploy(
    spec: Annotated[
        str,
        typer.Argument(
            metavar="NAME[@VERSION]",
            help="Teacher and version: a number, latest (default) or an alias.",
            show_default=False,
        ),
    ],
    alias: AliasOpt = "deployed",
    rollback: Annotated[
        bool, typer.Option("--rollback", help="Move the alias back to its previous target.")
    ] = False,
    registry: RegistryOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Point an alias (default: deployed) at a teacher version, or roll it back.

    Examples:
      edlc deploy dp@3                  # deployed dp@3 (was dp@2)
      edlc deploy dp                    # the latest version
      edlc deploy dp@3 --alias candidate
      edlc deploy dp --rollback         # back to the previous deployed version
    """
    from edlc.lifecycle.registry import Registry
    from edlc.lifecycle.registry.model import parse_spec

    reg = Registry(registry)
    name, ref = parse_spec(spec)
    if rollback:
        if ref is not None:
            raise typer.BadParameter(
                f"--rollback takes a teacher NAME, not {spec!r}", param_hint="NAME[@VERSION]"
            )
        move = reg.rollback(name, alias=alias)
    else:
        move = reg.deploy(name, "latest" if ref is None else ref, alias=alias)
    if as_json:
        echo_json(
            {
                "name": move.name,
                "alias": move.alias,
                "version": move.version,
                "previous": move.previous,
                "action": move.action,
                "changed": move.changed,
            }
        )
    else:
        typer.echo(move.describe())


def register(app: typer.Typer) -> None:
    """Add ``deploy`` to the app."""
    app.command("deploy")(deploy)
