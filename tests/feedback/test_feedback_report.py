"""``edlc report`` on the stored fixture run: expected metrics, valid plots, index.html, JSON."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.feedback.metrics import metrics_long, run_metrics
from edlc.record import read_run

FIXTURE_DIR = Path(__file__).resolve().parents[2] / "datasets" / "fixtures" / "report"
FIXTURE = FIXTURE_DIR / "run.mcap"
EXPECTED = FIXTURE_DIR / "expected_metrics.csv"
PLOT_SIZES = {"reward.png": (800, 450), "trust.png": (800, 550), "epsilon.png": (800, 550)}
TABLES = (
    "episodes",
    "swarm_episodes",
    "recovery",
    "trust",
    "damage",
    "edges_wrong",
    "xbt_failures",
)

runner = CliRunner()


def compare_metrics(got: pd.DataFrame, expected: pd.DataFrame) -> None:
    keys = ["run", "scope", "key", "metric"]
    got = got[got["run"] == "run"]  # the fixture's rows (the report also has another run)
    got = got.astype({k: str for k in keys}).set_index(keys)["value"]
    expected = expected.astype({k: str for k in keys}).set_index(keys)["value"]
    assert list(got.index) == list(expected.index)
    close = np.isclose(
        got.to_numpy(float), expected.to_numpy(float), rtol=1e-9, atol=1e-6, equal_nan=True
    )
    wrong = got[~close]
    assert close.all(), f"metrics differ: {wrong.to_dict()} vs {expected[~close].to_dict()}"


def test_fixture_is_small():
    assert FIXTURE.stat().st_size < 300_000
    assert read_run(FIXTURE, topics=["/episodes"]).complete


def test_report_exits_zero_and_prints_tables(report):
    out, result = report
    assert result.exit_code == 0, result.output
    text = result.stdout
    for title in (
        "reward per episode per teacher",
        "recovery after damage",
        "all runs",
        "teacher models vs the real graph",
        "edges the teachers' models get most",
        "XBT nodes that fail most",
    ):
        assert title in text
    assert f"report: {out / 'index.html'}" in text


def test_report_metrics_match_stored_csv(report):
    out, _ = report
    compare_metrics(pd.read_csv(out / "metrics.csv"), pd.read_csv(EXPECTED))


def test_expected_metrics_say_what_the_fixture_shows():
    """Spot checks of the stored figures, so a regenerated CSV cannot silently go wrong."""
    e = pd.read_csv(EXPECTED).set_index(["scope", "key", "metric"])["value"]
    assert e[("run", "-", "damage_after[0]")] == 5 and e[("run", "-", "episodes")] == 10
    assert np.isnan(e[("teacher", "oracle", "recovery_episodes[0]")])  # the stale oracle
    assert e[("teacher", "dp", "recovery_episodes[0]")] >= 1  # the learning teacher recovers
    assert e[("teacher", "oracle", "missing_edges")] > 0  # its map lacks the new edges
    assert e[("teacher", "oracle", "epsilon_last")] == 0


def test_plots_are_valid_pngs_of_the_expected_size(report):
    out, _ = report
    for name, size in PLOT_SIZES.items():
        with Image.open(out / "run" / name) as img:
            img.verify()
        with Image.open(out / "run" / name) as img:
            assert img.format == "PNG" and img.size == size
            colours = img.convert("RGB").getcolors(maxcolors=1 << 20)
            assert colours is None or len(colours) > 10  # not a blank canvas


def test_index_html_references_plots_and_tables(report):
    out, _ = report
    html = (out / "index.html").read_text()
    images = re.findall(r'<img src="([^"]+)"', html)
    assert sorted(images) == sorted(
        [f"{d}/{n}" for d in ("run", "separate") for n in PLOT_SIZES] + ["rewards.png"]
    )
    for src in images:
        assert (out / src).is_file()
    for link in re.findall(r'<a href="([^"#]+)"', html):
        assert (out / link).is_file(), link
    assert "<table>" in html and "recovery after damage" in html and "dp" in html


def test_csv_and_parquet_hold_the_same_frames(report):
    out, _ = report
    for table in TABLES:
        csv = pd.read_csv(out / "run" / f"{table}.csv")
        parquet = pd.read_parquet(out / "run" / f"{table}.parquet")
        assert list(csv.columns) == list(parquet.columns)
        assert len(csv) == len(parquet)
    episodes = pd.read_parquet(out / "run" / "episodes.parquet")
    assert set(episodes["teacher"]) == {"oracle", "dp", "braggart"}
    assert sorted(episodes["episode"].unique()) == list(range(1, 11))
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["run"]) == ["run"] * 3 + ["separate"] * 2
    assert list(summary["teacher"]) == ["oracle", "dp", "braggart", "oracle", "dp"]


def test_summary_json_is_strict_json(report):
    out, _ = report
    data = json.loads(
        (out / "run" / "summary.json").read_text(),
        parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"),
    )
    assert set(data["teachers"]) == {"oracle", "dp", "braggart"}
    assert data["damage_after"] == [5] and data["traced"] is True


def test_json_output_matches_the_api(tmp_path):
    r = runner.invoke(app, ["report", str(FIXTURE), "--out", str(tmp_path), "--json", "--no-plots"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    m = run_metrics(FIXTURE)
    assert len(data) == 1 and data[0]["run"] == "run"
    assert (
        data[0]["summary"]["teachers"]["dp"]["recovery_episodes"]
        == m.summary["teachers"]["dp"]["recovery_episodes"]
    )
    assert len(data[0]["tables"]["episodes"]) == len(m.episodes) == 30
    assert not list(tmp_path.glob("run/*.png"))


def test_run_metrics_api_on_a_run_object_equals_the_path():
    by_path = run_metrics(FIXTURE)
    by_run = run_metrics(read_run(FIXTURE), name="run")
    compare_metrics(metrics_long([by_run]), metrics_long([by_path]))
    for name, frame in by_path.tables().items():
        pd.testing.assert_frame_equal(frame, by_run.tables()[name], check_dtype=False)


def test_run_metrics_internal_consistency():
    m = run_metrics(FIXTURE)
    s = m.summary
    dp = m.reward_series("dp")
    assert s["teachers"]["dp"]["reward_mean"] == pytest.approx(dp.mean())
    assert m.reward_mean("dp", first=6) == pytest.approx(dp.loc[6:].mean())
    assert m.reward_mean("dp", first=2, last=4) == pytest.approx(dp.loc[2:4].mean())
    assert np.isnan(m.reward_mean("dp", first=50))
    with pytest.raises(KeyError):
        m.reward_series("nobody")
    # every plan accepted in an episode went to exactly one teacher
    shares = m.episodes.groupby("episode")["accepted_share"].sum()
    assert np.allclose(shares[shares > 0], 1.0)
    assert m.trust["follow_share"].sum() <= 1.0 + 1e-12
    # the swarm total is at least the sum of the teachers' shares' deliveries
    assert s["swarms"]["0"]["deliveries_total"] == sum(
        t["deliveries_total"] for t in s["teachers"].values()
    )
    rec = m.recovery.set_index(["scope", "teacher"])
    dp_rec = rec.loc[("teacher", "dp")]
    level = dp.loc[1:5].mean()
    assert dp_rec["pre_level"] == pytest.approx(level)
    first = int(dp_rec["recovered_episode"])
    threshold = level - 0.1 * abs(level)
    assert dp.loc[first] >= threshold and (dp.loc[6 : first - 1] < threshold).all()


def test_every_plot_is_also_an_svg_with_integer_episode_ticks(report):
    import xml.etree.ElementTree as ET

    out, _ = report
    for name in PLOT_SIZES:
        svg = out / "run" / name.replace(".png", ".svg")
        root = ET.parse(svg).getroot()  # well-formed XML
        assert root.tag.endswith("svg")
        # the x tick labels (episodes; text kept as text: svg.fonttype none)
        labels = [
            "".join(t.itertext())
            for g in root.iter("{http://www.w3.org/2000/svg}g")
            if g.get("id", "").startswith("xtick_")
            for t in g.iter("{http://www.w3.org/2000/svg}text")
        ]
        assert len(labels) >= 2, name
        assert all(label.strip().lstrip("−-").isdigit() for label in labels), (name, labels)
    assert (out / "rewards.svg").is_file()


def test_damage_is_marked_on_every_episode_plot(tmp_path, monkeypatch):
    from edlc.feedback import plots

    figures = {}
    monkeypatch.setattr(plots, "_save", lambda fig, path: figures.setdefault(path.name, fig))
    m = run_metrics(FIXTURE)
    assert list(m.damage["after_episode"]) == [5]
    plots.write_plots(m, tmp_path)
    plots.combined_reward_plot([m], tmp_path / "rewards.png")
    assert set(figures) == {"reward.png", "trust.png", "epsilon.png", "rewards.png"}
    for name, fig in figures.items():
        for ax in fig.axes:  # every panel: a vertical line between episodes 5 and 6
            xs = [tuple(line.get_xdata()) for line in ax.get_lines()]
            assert (5.5, 5.5) in xs, (name, xs)


def _browser() -> str | None:
    import shutil

    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    return None


@pytest.mark.skipif(_browser() is None, reason="no Chromium (apt-get install chromium)")
def test_the_report_page_works_offline_in_a_headless_browser(report, tmp_path):
    """Chromium loads index.html from disk, no network: every image decodes, every link exists."""
    import subprocess

    out, _ = report
    harness = out / "_check.html"
    harness.write_text(
        "<!DOCTYPE html><html><body><iframe id=f src='index.html'></iframe><pre id=r>wait</pre>"
        "<script>document.getElementById('f').onload = () => {"
        " const d = document.getElementById('f').contentDocument;"
        " const imgs = [...d.images];"
        " const bad = imgs.filter(i => !i.complete || i.naturalWidth === 0).map(i => i.src);"
        " document.getElementById('r').textContent ="
        "   JSON.stringify({images: imgs.length, broken: bad, title: d.title}); };"
        "</script></body></html>"
    )
    try:
        dom = subprocess.run(
            [_browser(), "--headless", "--no-sandbox", "--disable-gpu",
             "--allow-file-access-from-files", f"--user-data-dir={tmp_path}",
             "--virtual-time-budget=10000", "--dump-dom", harness.as_uri()],
            capture_output=True, text=True, timeout=120, check=True,
        ).stdout  # fmt: skip
    finally:
        harness.unlink()
    result = json.loads(re.search(r'<pre id="r">(.*?)</pre>', dom, re.S)[1])
    assert result["title"] == "edlc report"
    assert result["images"] == 7 and result["broken"] == []
    html = (out / "index.html").read_text()
    assert "http://" not in html and "https://" not in html  # nothing to fetch from the network
    for link in re.findall(r'href="([^"#]+)"', html):
        assert (out / link).is_file(), link
