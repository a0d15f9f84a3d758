"""Write a :class:`~reports.document.Report` as Markdown, figures as files beside it.

``report.md`` references ``figures/<id>.png`` (and ``.gif``) written next to it, rather than
inlining megabytes of base64: Markdown viewers (GitHub, MLflow's artifact view, editors)
render relative image links, while many refuse ``data:`` URIs.  The self-contained
document is the HTML.  Tables are GitHub pipe tables; the only line that changes between
builds of the same runs is the ``_Generated ..._`` line.
"""
from __future__ import annotations

from pathlib import Path

from reports.document import Bullets, Figure, Heading, Paragraph, Report, Table

FIGURE_DIR = "figures"


def _cell(text) -> str:
    return str(text).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def table_md(t: Table) -> str:
    lines = [f"**{_cell(t.caption)}**", "", "| " + " | ".join(_cell(h) for h in t.header) + " |",
             "|" + "|".join("---" for _ in t.header) + "|"]
    lines += ["| " + " | ".join(_cell(c.text) for c in row) + " |" for row in t.rows]
    if t.note:
        lines += ["", f"_{_cell(t.note)}_"]
    return "\n".join(lines)


def block_md(block) -> str:
    if isinstance(block, Paragraph):
        return f"> {block.text}" if block.css == "note" else block.text
    if isinstance(block, Bullets):
        return "\n".join(f"- {i}" for i in block.items)
    if isinstance(block, Heading):
        return f"### {block.text}"
    if isinstance(block, Table):
        return table_md(block)
    if isinstance(block, Figure):
        return f"![{block.alt or block.caption}]({FIGURE_DIR}/{block.filename})\n\n_{block.caption}_"
    raise TypeError(f"cannot write a {type(block).__name__} block")


def render(report: Report) -> str:
    """The Markdown text (figures referenced under ``figures/``)."""
    parts = [f"# {report.title}", "", report.subtitle, "", f"_{report.generated}_", "", "Contents: "
             + " · ".join(f"[{s.title}](#{s.id})" for s in report.sections), ""]
    for s in report.sections:
        parts += [f'<a id="{s.id}"></a>', "", f"## {s.title}", ""]
        for b in s.blocks:
            parts += [block_md(b), ""]
    return "\n".join(parts)


def write(report: Report, path) -> Path:
    """Write ``path`` (the Markdown) and its figures under ``<path's folder>/figures/``."""
    path = Path(path)
    folder = path.parent / FIGURE_DIR
    folder.mkdir(parents=True, exist_ok=True)
    for f in report.figures():
        (folder / f.filename).write_bytes(f.data)
    path.write_text(render(report), encoding="utf-8")
    return path
