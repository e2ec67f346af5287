"""``edlc registry``: teacher versions, aliases, lineage, history, initial versions.

The registry lives in ``./.edlc/registry`` unless ``--registry PATH`` or ``EDLC_REGISTRY`` says
otherwise. Everything here is a thin layer over :class:`edlc.lifecycle.registry.Registry`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from edlc.cli.common import JsonOpt, RegistryOpt, cli_errors, echo_json

__all__ = ["register", "registry_app"]

REGISTRY_HELP = (
    "Teacher registry: immutable versions, aliases (deployed, candidate), lineage.\n\n"
    "[bold]Examples[/bold]\n\n"
    "  [cyan]edlc registry init-teacher dp --kind dp --scenario small[/cyan]   v1, deployed\n\n"
    "  [cyan]edlc registry list[/cyan]   teachers, versions and aliases\n\n"
    "  [cyan]edlc registry show dp@2[/cyan]   the manifest of a version\n\n"
    "  [cyan]edlc registry lineage dp@3[/cyan]   root ancestor -> dp@3 with training runs\n\n"
    "  [cyan]edlc simulate -s small -t dp@deployed[/cyan]   run the deployed version"
)

registry_app = typer.Typer(
    help=REGISTRY_HELP,
    no_args_is_help=True,
    rich_markup_mode="rich",
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _open(path: Path | None) -> Any:
    from edlc.lifecycle.registry import Registry

    return Registry(path)


def _compact(mapping: Any) -> str:
    if not mapping:
        return "-"
    return " ".join(f"{k}={json.dumps(v, sort_keys=True)}" for k, v in sorted(mapping.items()))


@registry_app.command("list")
@cli_errors
def list_teachers(registry: RegistryOpt = None, as_json: JsonOpt = False) -> None:
    """List the teachers with their kinds, versions and aliases."""
    from edlc.lifecycle.registry.model import format_versions

    reg = _open(registry)
    rows = []
    for name in reg.names():
        numbers = reg.version_numbers(name)
        rows.append(
            {
                "name": name,
                "kind": reg.get(name, numbers[-1]).kind,
                "versions": numbers,
                "latest": numbers[-1],
                "aliases": reg.aliases(name),
            }
        )
    if as_json:
        echo_json({"registry": str(reg.root), "teachers": rows})
        return
    if not rows:
        typer.echo(
            f"registry {reg.root} has no teachers (start one: edlc registry init-teacher "
            "NAME --kind dp --scenario small)"
        )
        return
    table = [("NAME", "KIND", "VERSIONS", "LATEST", "ALIASES")]
    for r in rows:
        shown = ", ".join(f"{a}->{v}" for a, v in r["aliases"].items()) or "-"
        table.append(
            (r["name"], r["kind"], format_versions(r["versions"]), str(r["latest"]), shown)
        )
    widths = [max(len(row[i]) for row in table) for i in range(4)]
    for row in table:
        typer.echo(
            "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=False)) + "  " + row[4]
        )


def _aliases_at(reg: Any, name: str, version: int) -> list[str]:
    return [a for a, v in reg.aliases(name).items() if v == version]


@registry_app.command("show")
@cli_errors
def show(
    spec: Annotated[
        str,
        typer.Argument(
            metavar="NAME[@REF]",
            help="A version; NAME alone: the deployed version, else the latest.",
        ),
    ],
    registry: RegistryOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Show the manifest of a teacher version (parent, trainer, runs, metrics, digest)."""
    reg = _open(registry)
    info = reg.resolve(spec)
    aliases = _aliases_at(reg, info.name, info.version)
    if as_json:
        echo_json({**info.to_manifest(), "aliases": aliases, "path": str(info.path)})
        return
    meta = info.artifact_meta
    here = f"; {', '.join(aliases)}" if aliases else ""
    lines = [
        f"{info.spec}  (kind {info.kind}{here})",
        f"  parent    {'-' if info.parent is None else f'{info.name}@{info.parent}'}",
        f"  digest    {info.digest}",
        f"  created   {info.created} by {info.created_by} (edlc {info.edlc_version})",
        f"  trainer   {_compact(info.trainer)}",
        f"  metrics   {_compact(info.metrics)}",
        f"  runs      {len(info.runs)}",
    ]
    lines += [_run_line(r, "    ") for r in info.runs]
    if info.same_content_as is not None:
        lines.append(f"  note      same content as {info.name}@{info.same_content_as}")
    size = f"{meta.get('size', 0):,} bytes"
    if "n_nodes" in meta:
        size += f"; model {meta['n_nodes']} nodes, {meta['n_edges']} edges"
    lines.append(f"  artifact  {info.artifact_path} ({size})")
    typer.echo("\n".join(lines))


def _run_line(run: Any, indent: str) -> str:
    a, b = run.tick_range
    return f"{indent}{run.path}  sha256 {run.sha256}  ticks {a}-{b}"


@registry_app.command("lineage")
@cli_errors
def lineage(
    spec: Annotated[
        str, typer.Argument(metavar="NAME@VERSION", help="The version whose ancestry to show.")
    ],
    registry: RegistryOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Show the chain of versions from the root ancestor to a version, with their training runs."""
    reg = _open(registry)
    target = reg.resolve(spec)
    chain = reg.lineage(target.name, target.version)
    if as_json:
        echo_json(
            {
                "name": target.name,
                "version": target.version,
                "chain": [v.to_manifest() for v in chain],
            }
        )
        return
    for info in chain:
        parent = "root" if info.parent is None else f"parent {info.name}@{info.parent}"
        method = info.trainer.get("method", "-")
        typer.echo(
            f"{info.spec}  {parent}  digest {info.digest[:12]}  trainer {method}  "
            f"runs {len(info.runs)}"
        )
        for run in info.runs:
            typer.echo(_run_line(run, "    run "))


@registry_app.command("history")
@cli_errors
def history(
    name: Annotated[str, typer.Argument(help="Teacher name.")],
    alias: Annotated[
        str | None, typer.Option("--alias", "-a", help="Only this alias.", show_default=False)
    ] = None,
    registry: RegistryOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Show the alias moves of a teacher (deploys, rollbacks), oldest first."""
    reg = _open(registry)
    moves = reg.history(name, alias)
    if as_json:
        echo_json(moves)
        return
    if not moves:
        typer.echo(f"{name}: no alias moves")
    for m in moves:
        was = "none" if m.get("from") is None else m["from"]
        typer.echo(
            f"{m.get('time', '?')}  {m.get('action', '?'):<8}  {m.get('alias')}  "
            f"{was} -> {m.get('to')}  by {m.get('by', '?')}"
        )


@registry_app.command("init-teacher")
@cli_errors
def init_teacher(
    name: Annotated[str, typer.Argument(help="New teacher name.")],
    kind: Annotated[
        str,
        typer.Option("--kind", "-k", help="Teacher kind: dp, oracle, dp-black, dp-red, braggart."),
    ],
    scenario: Annotated[
        str,
        typer.Option(
            "--scenario", "-s", help="Preset (e.g. small, paper-static) or a scenario TOML file."
        ),
    ],
    seed: Annotated[
        int | None, typer.Option(help="Seed (overrides the scenario's).", show_default=False)
    ] = None,
    deploy_it: Annotated[
        bool, typer.Option("--deploy/--no-deploy", help="Deploy the new version.")
    ] = True,
    registry: RegistryOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Build a teacher's initial model for a scenario (as a run would) and register it as v1.

    Examples:
      edlc registry init-teacher dp --kind dp --scenario small
      edlc simulate -s small -t dp@deployed
    """
    from edlc.lifecycle.bootstrap import init_teacher as do_init
    from edlc.sim.scenario import load_scenario

    sc = load_scenario(scenario, {} if seed is None else {"seed": seed})
    reg = _open(registry)
    info, move = do_init(reg, name, kind, sc, deploy=deploy_it)
    if as_json:
        echo_json({**info.to_manifest(), "deployed": move is not None})
        return
    typer.echo(
        f"registered {info.spec} ({kind} teacher for scenario {sc.name}, seed {sc.seed}; "
        f"digest {info.digest[:12]})"
    )
    if move is not None:
        typer.echo(move.describe())


def register(app: typer.Typer) -> None:
    """Add the ``registry`` group to the app."""
    app.add_typer(registry_app, name="registry")
