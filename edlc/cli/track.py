"""``edlc track``: log recorded runs to MLflow after the fact (:mod:`edlc.lifecycle.tracking`).

Also the ``--track`` switch of ``simulate``, ``sweep`` and ``cycle`` (:data:`TrackOpt`,
:func:`track_at_end`): tracking at the end of a run never fails the run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from edlc.cli.common import cli_errors, echo_json, print_err

__all__ = ["TrackOpt", "register", "track", "track_at_end"]

TrackOpt = Annotated[
    bool,
    typer.Option(
        "--track",
        help="At the end, log the runs to MLflow as `edlc track` does (MLFLOW_TRACKING_URI, "
        "MLFLOW_EXPERIMENT_NAME; needs edlc[mlflow]). A server that is down is a warning.",
    ),
]


def track_at_end(paths: list[Path]) -> None:
    """Track ``paths`` at the end of a command: problems are warnings on stderr, never errors."""
    from edlc.lifecycle.tracking import track_quietly

    result = track_quietly(paths, print_err)
    if result is not None and result.ok:
        print_err(result.describe())


@cli_errors
def track(
    targets: Annotated[
        list[Path],
        typer.Argument(
            help="Run files, sweep folders (their *.mcap) or cycle ledgers (ledger.json).",
            show_default=False,
        ),
    ],
    tracking_uri: Annotated[
        str | None,
        typer.Option(
            "--tracking-uri",
            help="MLflow tracking URI (default: MLFLOW_TRACKING_URI, else MLflow's default).",
            show_default=False,
        ),
    ] = None,
    experiment: Annotated[
        str | None,
        typer.Option(
            "--experiment",
            help="MLflow experiment (default: MLFLOW_EXPERIMENT_NAME, else 'edlc'); created "
            "when missing.",
            show_default=False,
        ),
    ] = None,
    upload: Annotated[
        bool,
        typer.Option(
            "--upload/--no-upload",
            help="Upload the MCAP as an artifact (--no-upload: only its file URI, as a tag).",
        ),
    ] = True,
    plots: Annotated[
        bool, typer.Option("--plots/--no-plots", help="Put the plots in the report artifact.")
    ] = True,
    as_json: Annotated[bool, typer.Option("--json", help="Print what was done as JSON.")] = False,
) -> None:
    """Log recorded runs to MLflow: params, per-episode metrics, report metrics, artifacts.

    Per run:
      params: the resolved scenario keys, the teacher specs and versions;
      metrics: every teacher's and swarm's figures per episode (step = episode),
      the run metrics of edlc report, in log_batch calls;
      tags: sha256, design digest, format, edlc version, git commit in a checkout;
      artifacts: the MCAP (--no-upload: its URI) and the report page.
    A run is its sha256: tracking twice logs nothing new.
    A tracking server that cannot be reached is a warning (exit 0): rerun later.

    Examples:
        edlc track runs/cat.mcap --tracking-uri sqlite:///mlflow.db
        edlc track runs/sweep/ --experiment paper-sweep --no-upload
        edlc track runs/cycle/ledger.json
        mlflow ui --backend-store-uri sqlite:///mlflow.db
    """
    from edlc.lifecycle.tracking import track as track_runs

    result = track_runs(
        targets,
        tracking_uri=tracking_uri,
        experiment=experiment,
        upload=upload,
        plots=plots,
        progress=None if as_json else print_err,
    )
    for text in result.warnings:
        print_err(f"warning: {text}")
    if result.warnings:
        print_err("warning: nothing is lost: rerun this command when the server is back")
    if as_json:
        echo_json(
            {
                "tracking_uri": result.tracking_uri,
                "experiment": result.experiment,
                "ok": result.ok,
                "warnings": result.warnings,
                "runs": [
                    {
                        "path": str(r.path),
                        "sha256": r.sha256,
                        "run_id": r.run_id,
                        "status": r.status,
                    }
                    for r in result.runs
                ],
            }
        )
    else:
        typer.echo(result.describe())


def register(app: typer.Typer) -> None:
    """Add the ``track`` command to the app."""
    app.command("track")(track)
