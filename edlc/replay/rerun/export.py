"""Export of a recorded run (or a playback selection of it) to a Rerun recording (.rrd).

Everything is logged column-wise with ``RecordingStream.send_columns`` (one call per entity,
partitioned per tick), on an explicit :class:`rerun.RecordingStream` with ``log_time`` off, on the
timelines ``tick`` (sequence) and ``sim_time`` (duration ``tick * dt``). Entity paths:

- ``world`` (static): annotation context, class id ``1 + teacher index`` -> teacher name and color
  (0: no teacher).
- ``world/graph/edges`` (LineStrips2D, one strip per undirected edge), ``world/graph/nodes``,
  ``world/graph/home``, ``world/graph/victims`` (Points2D, home and victim sites labelled):
  logged at every ``/world/graph`` snapshot, so damage shows over time; ``graph/edges``
  (Scalars): the number of undirected edges of each snapshot.
- ``world/swarm<k>/robots`` (Points2D per tick): positions from ``/swarm/poses``
  (``/swarm/<k>/poses``), else the state's x/y, else the graph position of the robot's node;
  ``class_ids`` = teacher, radius doubled while carrying a victim.
- ``swarm<k>/activity/<name>``, ``swarm<k>/carrying``, ``swarm<k>/reward/tick``,
  ``swarm<k>/reward/cumulative`` (Scalars per tick, from ``/swarm/state``).
- ``episodes/<field>/<teacher>`` (Scalars at each episode's last tick) for ``reward``,
  ``epsilon``, ``model_error`` and ``deliveries``; a teacher name found in several swarms is
  ``swarm<k>-<name>``.
- ``messages/log`` (TextLog, one line per teacher/student message; WARN when entries were
  corrupted or dropped) and ``messages/count/<kind>`` (Scalars per tick).
- ``events`` (TextLog of ``/world/events``) and ``log`` (TextLog of ``/log``).
- ``xbt/visits/<node id>`` and ``xbt/status/<status>`` (Scalars per traced tick).
- ``xbt/tree/swarm<k>`` (static GraphNodes + GraphEdges: the design as a tree; with a trace,
  colours and labels per traced tick): see :mod:`edlc.replay.rerun.tree`.

The activity and episode series also get a static ``SeriesLines`` (line colour and name; an
episode series has the colour of its teacher's robots).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path
from typing import Any

from edlc.record.errors import RecordError
from edlc.record.reader import Run
from edlc.replay.rerun.log import log_run, teacher_names
from edlc.replay.rerun.tree import TREE_ENTITY, robot_problem

__all__ = [
    "ExportReport",
    "RerunError",
    "export_rrd",
    "log_run",
    "screenshot",
    "spawn_viewer",
    "teacher_names",
]


class RerunError(RecordError):
    """The Rerun recording cannot be written or the viewer cannot be started."""


@dataclass
class ExportReport:
    """What was logged: rows (time points) per entity path."""

    path: Path | None
    rows: dict[str, int] = field(default_factory=dict)

    def describe(self) -> str:
        """One line: the output and the number of entities and rows."""
        where = str(self.path) if self.path else "the viewer"
        return f"wrote {sum(self.rows.values())} rows on {len(self.rows)} entities to {where}"


def _blueprint(*, screenshot_layout: bool = False) -> Any:
    """The default layout; for screenshots with the time panel collapsed and playback paused."""
    import rerun.blueprint as rrb
    import rerun.blueprint.archetypes as rba

    if screenshot_layout:
        panel = rrb.TimePanel(timeline="tick", state="collapsed", play_state="paused")
    else:
        panel = rrb.TimePanel(timeline="tick")
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="world", name="world"),
            rrb.GraphView(  # the positions are a computed tidy layout: no forces move the nodes
                origin=TREE_ENTITY,
                name="XBT design (xbt/tree)",
                force_link=rba.ForceLink(enabled=False),
                force_many_body=rba.ForceManyBody(enabled=False),
                force_position=rba.ForcePosition(enabled=False),
                force_collision_radius=rba.ForceCollisionRadius(enabled=False),
                force_center=rba.ForceCenter(enabled=False),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="episodes/reward", name="episode reward per teacher"),
                rrb.TimeSeriesView(origin="episodes/epsilon", name="epsilon per teacher"),
                rrb.TimeSeriesView(origin="swarm0/activity", name="swarm 0 activity"),
                rrb.TextLogView(
                    origin="/",
                    contents=["events", "log", "messages/log"],
                    name="events, log, messages",
                ),
            ),
            column_shares=[4, 5, 3],
        ),
        panel,
        collapse_panels=True,
    )


def _stream(path: str | os.PathLike[str], application_id: str, recording_id: str | None) -> Any:
    """The recording stream of a run file (recording id ``edlc-<stem>`` unless given)."""
    import rerun as rr

    rid = recording_id or f"edlc-{Path(path).stem}"
    # No automatic properties: they carry the wall-clock start time; the name is sent below.
    # No time-based flushes: the SDK's batcher would otherwise cut chunks by wall-clock ticks
    # (200 ms), so the same run gave differently chunked .rrd files under load; the size limits
    # (which depend on the data only) still bound the batches.
    batching = rr.ChunkBatcherConfig(flush_tick=timedelta(days=365))
    rec = rr.RecordingStream(
        application_id, recording_id=rid, send_properties=False, batcher_config=batching
    )
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec


def export_rrd(
    run: Run,
    out: str | os.PathLike[str],
    *,
    application_id: str = "edlc",
    recording_id: str | None = None,
    blueprint: bool = True,
    screenshot_layout: bool = False,
    carry_graph: bool = True,
    robot: int | None = None,
) -> ExportReport:
    """Write a run (or a selection of it) to a Rerun ``.rrd`` file, without a viewer.

    Args:
        run: The run.
        out: The ``.rrd`` file to write (overwritten).
        application_id: Rerun application id.
        recording_id: Rerun recording id; default ``edlc-<file stem>`` (deterministic).
        blueprint: Store a default layout (world view, reward/epsilon plots, text logs).
        screenshot_layout: In that layout, collapse the time panel and do not play.
        carry_graph: See :func:`log_run`.
        robot: See :func:`log_run`.

    Returns:
        Rows per entity.

    Raises:
        RerunError: The file cannot be written, or ``robot`` is not a traced robot of the run.
    """
    _check_robot(run, robot)
    out = Path(out)
    if out.is_dir():
        raise RerunError(f"{out} is a directory, not an .rrd file")
    if not out.parent.exists():
        raise RerunError(f"cannot write {out}: directory {out.parent} does not exist")
    rec = _stream(run.path, application_id, recording_id)
    try:
        default = _blueprint(screenshot_layout=screenshot_layout) if blueprint else None
        try:
            rec.save(out, default_blueprint=default)
        except Exception as exc:
            text = " ".join(str(exc).split()) or type(exc).__name__
            raise RerunError(f"cannot write {out}: {text}") from None
        rec.send_recording_name(Path(run.path).name)
        rows = log_run(run, rec, carry_graph=carry_graph, robot=robot)
        rec.flush(timeout_sec=60.0)
    finally:
        rec.disconnect()
    return ExportReport(out, rows)


def spawn_viewer(
    run: Run,
    *,
    application_id: str = "edlc",
    carry_graph: bool = True,
    robot: int | None = None,
) -> ExportReport:
    """Start the Rerun viewer (``rr.spawn``) and stream a run into it.

    Args:
        run: The run.
        application_id: Rerun application id.
        carry_graph: See :func:`log_run`.
        robot: See :func:`log_run`.

    Returns:
        Rows per entity.

    Raises:
        RerunError: There is no display, the viewer cannot be started, or ``robot`` is not a
            traced robot of the run.
    """
    _check_robot(run, robot)
    prepare_viewer("write a file with --rrd OUT.rrd and open it with `rerun OUT.rrd`")
    rec = _stream(run.path, application_id, None)
    try:
        rec.spawn(default_blueprint=_blueprint())
        rec.send_recording_name(Path(run.path).name)
    except Exception as exc:
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise RerunError(f"cannot start the Rerun viewer: {text.split('. ')[0]}") from None
    rows = log_run(run, rec, carry_graph=carry_graph, robot=robot)
    rec.flush(timeout_sec=60.0)
    return ExportReport(None, rows)


def _check_robot(run: Run, robot: int | None) -> None:
    """Refuse a ``robot`` the run's trace does not have (before anything is written)."""
    if robot is not None:
        problem = robot_problem(run, robot)
        if problem is not None:
            raise RerunError(problem)


def prepare_viewer(hint: str) -> None:
    """Check that a viewer can be spawned here, and put the bundled one first on ``PATH``.

    Raises:
        RerunError: No display (Linux without ``DISPLAY``/``WAYLAND_DISPLAY``); ``hint`` says
            what to do instead.
    """
    import sys

    headless = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if os.name == "posix" and headless and sys.platform.startswith("linux"):
        raise RerunError(f"cannot start the Rerun viewer: no display (DISPLAY is not set); {hint}")
    # rr.spawn looks the viewer up on PATH: put the one bundled with rerun-sdk first.
    viewer_dir = str(_viewer_binary().parent)
    if viewer_dir not in os.environ.get("PATH", "").split(os.pathsep):
        os.environ["PATH"] = viewer_dir + os.pathsep + os.environ.get("PATH", "")


def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _viewer_binary() -> Path:
    import rerun_cli

    exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    if not exe.exists():
        raise RerunError(f"the Rerun viewer binary is missing ({exe}); reinstall rerun-sdk")
    return exe


def screenshot(
    run: Run,
    out: str | os.PathLike[str],
    *,
    tick: int | None = None,
    carry_graph: bool = True,
    robot: int | None = None,
    width: int = 1600,
    height: int = 900,
    timeout: float = 60.0,
) -> Path:
    """Render the Rerun view of a run to a PNG with the bundled viewer, headless (no display).

    The run is exported to a temporary ``.rrd`` (the default layout, time panel collapsed) and
    loaded into ``rerun --headless`` (an offscreen viewer; software rendering with Mesa's
    llvmpipe works), which is driven through ``rerun.experimental.ViewerClient`` on a free
    local port: time cursor to ``tick`` (paused), then ``save_screenshot``. The PNG is resized
    to ``width`` x ``height`` if the viewer rendered at a higher pixel scale, and stored with a
    256-colour palette.

    Args:
        run: The run (or a selection of it).
        out: The PNG to write.
        tick: The tick to show; default the last tick of the run.
        carry_graph: See :func:`log_run`.
        robot: See :func:`log_run`.
        width: Window width in logical points (and of the PNG).
        height: Window height.
        timeout: Seconds to wait for the viewer to start and to load.

    Returns:
        The PNG path.

    Raises:
        RerunError: The viewer failed (e.g. no usable graphics adapter) or timed out, or
            ``robot`` is not a traced robot of the run.
    """
    import subprocess
    import tempfile
    import time

    from PIL import Image
    from rerun.experimental import ViewerClient

    _check_robot(run, robot)
    out = Path(out)
    if tick is None:
        tick = run.last_tick or 0
    port = _free_port()
    with tempfile.TemporaryDirectory(prefix="edlc-shot-") as tmp:
        rrd, png, err = Path(tmp) / "view.rrd", Path(tmp) / "view.png", Path(tmp) / "viewer.log"
        export_rrd(run, rrd, screenshot_layout=True, carry_graph=carry_graph, robot=robot)
        cmd = [
            str(_viewer_binary()),
            "--headless",
            "--hide-welcome-screen",
            "--port",
            str(port),
            "--window-size",
            f"{width}x{height}",
        ]
        with open(err, "w") as log:
            proc = subprocess.Popen(
                cmd, stdout=subprocess.DEVNULL, stderr=log, env={**os.environ, "RUST_LOG": "error"}
            )
        started = time.monotonic()
        try:
            client, deadline = None, time.monotonic() + timeout
            while client is None:
                if proc.poll() is not None:
                    lines = [ln for ln in err.read_text().splitlines() if ln.strip()]
                    why = lines[-1].strip() if lines else f"exit code {proc.returncode}"
                    raise RerunError(f"the headless Rerun viewer failed: {why}")
                try:
                    client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
                    client.get_state()
                except Exception:
                    client = None
                    if time.monotonic() > deadline:
                        raise RerunError(
                            f"the headless Rerun viewer did not start in {timeout:g} s"
                        ) from None
                    time.sleep(0.2)
            client.open(str(rrd))
            client.set_time("tick", sequence=int(tick), play_state="paused")
            # Let the views load the data at that time, and the viewer's start-up
            # notifications (shown for about 5 s) fade, before painting.
            time.sleep(max(1.0, started + 6.0 - time.monotonic()))
            client.save_screenshot(str(png))
        except RerunError:
            raise
        except Exception as exc:
            text = " ".join(str(exc).split()) or type(exc).__name__
            raise RerunError(f"the headless Rerun viewer failed: {text}") from None
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        with Image.open(png) as img:
            picture = img.convert("RGB")
        if picture.size != (width, height):
            picture = picture.resize((width, height), Image.Resampling.LANCZOS)
        picture.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(out, optimize=True)
    return out
