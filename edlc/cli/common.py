"""Shared CLI plumbing: one-line errors, the ``--debug`` switch, consoles.

Every command is wrapped with :func:`cli_errors`: an :class:`~edlc.errors.EdlcError` (or an
``OSError`` such as a missing file) becomes ``error: <message>`` on stderr and exit code 1; with
``--debug`` (or ``EDLC_DEBUG=1``) the traceback is shown instead. Usage errors stay typer's: exit 2.
"""

from __future__ import annotations

import functools
import json
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from edlc.errors import EdlcError

__all__ = [
    "AliasOpt",
    "JsonOpt",
    "RegistryOpt",
    "check_run_file",
    "cli_errors",
    "debug_enabled",
    "echo_json",
    "fail",
    "print_err",
    "set_debug",
]

F = TypeVar("F", bound=Callable[..., Any])

_DEBUG = {"on": False}

RegistryOpt = Annotated[
    Path | None,
    typer.Option(
        "--registry",
        help="Registry directory (default ./.edlc/registry).",
        envvar="EDLC_REGISTRY",
        show_default=False,
    ),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print JSON instead of text.")]
AliasOpt = Annotated[str, typer.Option("--alias", "-a", help="The alias to move.")]


def set_debug(on: bool) -> None:
    """Turn traceback output for errors on or off for this process."""
    _DEBUG["on"] = on


def debug_enabled() -> bool:
    """Whether errors should show a traceback (``--debug`` or ``EDLC_DEBUG=1``)."""
    return _DEBUG["on"] or os.environ.get("EDLC_DEBUG", "") not in ("", "0")


def print_err(message: str) -> None:
    """Print one line to stderr (no rich markup interpretation)."""
    sys.stderr.write(message.rstrip("\n") + "\n")
    sys.stderr.flush()


def fail(message: str, code: int = 1) -> typer.Exit:
    """Print ``error: message`` and return the :class:`typer.Exit` to raise."""
    print_err(f"error: {message}")
    return typer.Exit(code)


def _one_line(exc: BaseException) -> str:
    text = str(exc) or exc.__class__.__name__
    return " ".join(text.split())


def cli_errors(fn: F) -> F:
    """Decorate a command so user errors print one line and exit 1 instead of a traceback."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except (typer.Exit, typer.Abort):
            raise
        except BrokenPipeError:  # e.g. `edlc ... | head`: the reader is gone, stop quietly
            try:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, sys.stdout.fileno())
            except (OSError, ValueError):
                pass
            raise typer.Exit(0) from None
        except EdlcError as exc:
            if debug_enabled():
                raise
            raise fail(_one_line(exc)) from None
        except OSError as exc:
            if debug_enabled():
                raise
            where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
            raise fail(f"{where}{exc.strerror or _one_line(exc)}") from None
        except KeyboardInterrupt:
            print_err("interrupted")
            raise typer.Exit(130) from None

    return wrapper  # type: ignore[return-value]


def finite(data: Any) -> Any:
    """``data`` with every non-finite float (``inf``, ``nan``) replaced by ``None``.

    ``json.dumps`` writes those as ``Infinity``/``NaN``, which is not JSON: every ``--json``
    output goes through this (``null`` means "no finite value", e.g. an error ratio with failures).
    """
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {k: finite(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [finite(v) for v in data]
    return data


def json_text(data: Any, **options: Any) -> str:
    """Strict JSON text of ``data`` (non-finite floats as ``null``; ``json.dumps`` options)."""
    options["allow_nan"] = False
    return json.dumps(finite(data), **options)


def echo_json(data: Any) -> None:
    """Print ``data`` as indented, key-sorted JSON."""
    typer.echo(json_text(data, indent=2, sort_keys=True))


def check_run_file(path: Path) -> None:
    """Fail with one line when ``path`` is not a run file (missing, or a directory).

    Raises:
        RecordError: ``PATH: no such file`` or ``PATH is a directory, not a run file``.
    """
    from edlc.record.errors import RecordError  # edlc.record loads numpy: not at start-up

    if not path.exists():
        raise RecordError(f"{path}: no such file")
    if path.is_dir():
        raise RecordError(f"{path} is a directory, not a run file")
