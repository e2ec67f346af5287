"""The report's ``index.html``: the tables and plots of every run on one static page.

No scripts, no external resources: the page and the files next to it can be copied anywhere.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from html import escape

from edlc.feedback.metrics import RunMetrics
from edlc.feedback.tables import Table

__all__ = ["RunSection", "render_index"]

_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 75em; color: #222; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; padding-top: 1em; }
h3 { font-size: 1.05em; margin-bottom: .3em; }
table { border-collapse: collapse; margin: .3em 0 1em; font-size: .85em; }
th, td { border: 1px solid #ddd; padding: .2em .55em; }
th { background: #f3f3f3; } td.r { text-align: right; font-variant-numeric: tabular-nums; }
img { max-width: 100%; border: 1px solid #eee; margin: .3em 0; }
.meta { color: #555; font-size: .9em; } .warn { color: #a40; }
"""


@dataclass
class RunSection:
    """What the page shows for one run: its metrics, tables, and files relative to the page."""

    metrics: RunMetrics
    tables: list[Table]
    images: dict[str, str] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)


def _table_html(table: Table) -> str:
    cols = list(table.frame.columns)
    head = "".join(f"<th>{escape(str(c))}</th>" for c in cols)
    body = []
    for row in table.frame.itertuples(index=False):
        cells = "".join(
            f'<td class="r">{escape(str(v))}</td>'
            if c in table.right
            else f"<td>{escape(str(v))}</td>"
            for c, v in zip(cols, row, strict=True)
        )
        body.append(f"<tr>{cells}</tr>")
    return (
        f"<h3>{escape(table.title)}</h3>\n<table><thead><tr>{head}</tr></thead>"
        f"<tbody>{''.join(body)}</tbody></table>"
    )


def _section(s: RunSection, anchor: str) -> str:
    m, summ = s.metrics, s.metrics.summary
    damage = (
        ", ".join(
            f"{d.kind} after episode {d.after_episode}" for d in m.damage.itertuples(index=False)
        )
        or "none"
    )
    meta = (
        f"file <code>{escape(str(m.path or '-'))}</code> &middot; scenario "
        f"<b>{escape(str(summ.get('scenario') or '-'))}</b> &middot; {summ['episodes']} "
        f"episodes &middot; teachers {escape(', '.join(m.teachers))}"
        f"{' (one mixed swarm)' if summ.get('mix') else ''} &middot; damage: "
        f"{escape(damage)} &middot; XBT trace: {'yes' if m.traced else 'no'}"
    )
    parts = [f'<h2 id="{escape(anchor)}">{escape(m.name)}</h2>', f'<p class="meta">{meta}</p>']
    parts += [f'<p class="warn">warning: {escape(w)}</p>' for w in m.warnings]
    parts += [_table_html(t) for t in s.tables]
    for title, src in s.images.items():
        svg = src.rsplit(".", 1)[0] + ".svg"
        parts.append(
            f'<h3>{escape(title)}</h3>\n<img src="{escape(src)}" alt="{escape(title)}">\n'
            f'<p class="meta"><a href="{escape(svg)}">SVG</a></p>'
        )
    if s.files:
        links = " &middot; ".join(
            f'<a href="{escape(f)}">{escape(f.rsplit("/", 1)[-1])}</a>' for f in s.files
        )
        parts.append(f'<p class="meta">data: {links}</p>')
    return "\n".join(parts)


def render_index(
    sections: Sequence[RunSection],
    combined: Table | None = None,
    combined_image: str | None = None,
    combined_files: Sequence[str] = (),
) -> str:
    """The page: a combined table (several runs), then one section per run.

    Args:
        sections: One per run, in order.
        combined: The table of all runs (shown when given).
        combined_image: The combined reward plot, relative to the page.
        combined_files: Data files of the combined table, relative to the page.

    Returns:
        The HTML text.
    """
    anchors = [f"run-{i}" for i in range(len(sections))]
    toc = " &middot; ".join(
        f'<a href="#{a}">{escape(s.metrics.name)}</a>'
        for a, s in zip(anchors, sections, strict=True)
    )
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        "<title>edlc report</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>edlc report</h1>",
        f'<p class="meta">{len(sections)} run(s): {toc}</p>',
    ]
    if combined is not None and len(combined.frame):
        parts.append(_table_html(combined))
        if combined_image:
            svg = combined_image.rsplit(".", 1)[0] + ".svg"
            parts.append(
                f'<img src="{escape(combined_image)}" alt="reward, all runs">\n'
                f'<p class="meta"><a href="{escape(svg)}">SVG</a></p>'
            )
    if combined_files:
        links = " &middot; ".join(f'<a href="{escape(f)}">{escape(f)}</a>' for f in combined_files)
        parts.append(f'<p class="meta">data: {links}</p>')
    parts += [_section(s, a) for s, a in zip(sections, anchors, strict=True)]
    parts.append("</body></html>\n")
    return "\n".join(parts)
