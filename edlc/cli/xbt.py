"""``edlc xbt``: look at and validate Extended Behaviour Tree files.

``show`` renders a tree file (no world needed); ``check`` validates its structure and, with
``--world``, every leaf name against that world's registry; ``leaves`` lists a world's leaf names;
``import`` converts a BehaviorTree.CPP (Groot2) XML tree into an XBT file.
"""

from __future__ import annotations

import enum
from pathlib import Path
from typing import Annotated

import typer

from edlc.cli.common import cli_errors, print_err

__all__ = ["register", "xbt_app"]

XBT_HELP = (
    "Show and check Extended Behaviour Tree (XBT) files (JSON or TOML).\n\n"
    "[bold]Examples[/bold]\n\n"
    "  [cyan]edlc xbt show rescue[/cyan]   the tree, one node per line\n\n"
    "  [cyan]edlc xbt show rescue -f dot | dot -Tsvg > rescue.svg[/cyan]\n\n"
    "  [cyan]edlc xbt check my-tree.toml --world graph[/cyan]   structure + leaf names\n\n"
    "  [cyan]edlc xbt leaves --world graph[/cyan]   the leaf names a world provides\n\n"
    "  [cyan]edlc xbt import tree.xml -o tree.toml[/cyan]   a BT.CPP / Groot2 XML tree"
)

xbt_app = typer.Typer(
    help=XBT_HELP,
    no_args_is_help=True,
    rich_markup_mode="rich",
    context_settings={"help_option_names": ["-h", "--help"]},
)


class ShowFormat(enum.StrEnum):
    """Output formats of ``edlc xbt show``."""

    ascii = "ascii"
    dot = "dot"
    mermaid = "mermaid"
    scel = "scel"
    json = "json"
    toml = "toml"


FileArg = Annotated[
    Path,
    typer.Argument(
        help="Tree file (.json or .toml), or a bundled design: rescue, rescue-q.",
        show_default=False,
        dir_okay=False,
    ),
]
WorldOpt = Annotated[
    str | None,
    typer.Option(
        "--world",
        "-w",
        help="World whose leaf registry the names are checked against (known: graph).",
        show_default=False,
    ),
]


@xbt_app.command("show")
@cli_errors
def show(
    file: FileArg,
    fmt: Annotated[
        ShowFormat,
        typer.Option(
            "--format",
            "-f",
            help="ascii: text tree with ids; dot: Graphviz; mermaid: flowchart; "
            "scel: SCEL process definitions; json/toml: canonical file text.",
        ),
    ] = ShowFormat.ascii,
    plain: Annotated[
        bool, typer.Option("--plain", help="7-bit ASCII only (ascii and scel formats).")
    ] = False,
    ids: Annotated[
        bool, typer.Option("--ids/--no-ids", help="Show the node-id column (ascii format).")
    ] = True,
    output: Annotated[
        Path | None,
        typer.Option(
            "--output", "-o", help="Write to this file instead of stdout.", dir_okay=False
        ),
    ] = None,
) -> None:
    """Render a tree file as text, DOT, Mermaid, a SCEL term, or canonical JSON/TOML.

    [bold]Examples[/bold]

      [cyan]edlc xbt show rescue[/cyan]

      [cyan]edlc xbt show rescue --format scel[/cyan]

      [cyan]edlc xbt show rescue -f toml -o rescue.toml[/cyan]   convert
    """
    from edlc.xbt.io import load
    from edlc.xbt.render import render

    tree = load(_design(file))
    text = render(tree, fmt.value, unicode=not plain, ids=ids)
    if output is None:
        typer.echo(text, nl=False)
    else:
        output.write_text(text, encoding="utf-8")


@xbt_app.command("check")
@cli_errors
def check(file: FileArg, world: WorldOpt = None) -> None:
    """Validate a tree file: structure always, leaf names with [bold]--world[/bold].

    Prints [green]ok: FILE: N nodes, M leaves[/green], or one [red]error:[/red] line per problem
    naming the node id (exit 1).

    [bold]Examples[/bold]

      [cyan]edlc xbt check rescue --world graph[/cyan]

      [cyan]edlc xbt check my-tree.toml[/cyan]   structure only
    """
    from edlc.sim.worlds import world_registry
    from edlc.xbt.check import check as check_tree
    from edlc.xbt.check import tree_stats
    from edlc.xbt.io import load

    tree = load(_design(file))
    registry = world_registry(world) if world is not None else None
    problems = check_tree(tree, registry)
    if problems:
        for problem in problems:
            print_err(f"error: {file}: {problem}")
        raise typer.Exit(1)
    nodes, leaves = tree_stats(tree)
    typer.echo(f"ok: {file}: {nodes} nodes, {leaves} leaves")
    if registry is None:
        print_err("note: leaf names not checked (pass --world graph to check them)")


@xbt_app.command("leaves")
@cli_errors
def leaves(world: WorldOpt = None) -> None:
    """List the leaf names a world registers: kind, name and a one-line description.

    [bold]Example[/bold]

      [cyan]edlc xbt leaves --world graph[/cyan]
    """
    from edlc.sim.worlds import world_registry

    registry = world_registry(world or "graph")
    specs = registry.specs()
    width = max((len(spec.name) for spec in specs), default=0)
    for spec in specs:
        typer.echo(f"{spec.kind:<9} {spec.name:<{width}}  {spec.doc}".rstrip())


@xbt_app.command("import")
@cli_errors
def import_xml(
    file: Annotated[
        Path,
        typer.Argument(help="BT.CPP (v4) XML file, as Groot2 saves it.", dir_okay=False),
    ],
    output: Annotated[
        Path | None,
        typer.Option(
            "--output",
            "-o",
            help="Write the XBT tree here (.json or .toml); default: JSON on stdout.",
            dir_okay=False,
        ),
    ] = None,
    tick_ms: Annotated[
        float | None,
        typer.Option(
            "--tick-ms",
            help="Length of one tick in milliseconds: converts Timeout msec into ticks.",
            show_default=False,
        ),
    ] = None,
    main: Annotated[
        str | None,
        typer.Option(
            "--main",
            help="ID of the BehaviorTree to convert (default: main_tree_to_execute, else the "
            "only one).",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Convert a BehaviorTree.CPP XML tree into an XBT tree file.

    Maps Sequence, SequenceWithMemory, ReactiveSequence, Fallback, ReactiveFallback, Parallel,
    Inverter, ForceSuccess, ForceFailure, Repeat, RetryUntilSuccessful, Timeout, SubTree (same
    file) and leaves (Action, Condition, custom tags); anything else is one [red]error:[/red] line
    naming the element and its line (exit 1). Mappings that are close rather than exact print a
    [yellow]note:[/yellow] line each (docs/xbt-semantics.md lists the differences).

    [bold]Examples[/bold]

      [cyan]edlc xbt import datasets/xbt/rescue-btcpp.xml -o rescue-bt.json[/cyan]

      [cyan]edlc simulate --design rescue-bt.json --ticks 200[/cyan]
    """
    from edlc.xbt.io import dump, format_of
    from edlc.xbt.io.btcpp import load_btcpp

    fmt = format_of(output) if output is not None else "json"
    imported = load_btcpp(file, tick_ms=tick_ms, main=main)
    for note in imported.notes:
        print_err(f"note: {file}: {note}")
    text = dump(imported.tree, fmt)
    if output is None:
        typer.echo(text, nl=False)
        return
    output.write_text(text, encoding="utf-8")
    typer.echo(f"ok: {file} -> {output}")


def register(app: typer.Typer) -> None:
    """Add the ``xbt`` command group to the ``edlc`` application."""
    app.add_typer(xbt_app, name="xbt", help=XBT_HELP)


def _design(file: Path) -> Path:
    """A tree file, or the bundled design of that name (``rescue``, ``rescue-q``)."""
    from edlc.experiment.config import BUNDLED_DESIGNS

    if not file.exists() and str(file) in BUNDLED_DESIGNS:
        return BUNDLED_DESIGNS[str(file)]
    return file
