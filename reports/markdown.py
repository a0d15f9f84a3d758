"""Write a :class:`~reports.document.Report` as Markdown, figures as files beside it.

``report.md`` references ``figures/<id>.png`` (and ``.gif``) written next to it, rather than
inlining megabytes of base64: Markdown viewers (GitHub, MLflow's artifact view, editors)
render relative image links, while many refuse ``data:`` URIs.  The self-contained
document is the HTML.  Tables are GitHub pipe tables; the only line that changes between
builds of the same runs is the ``_Generated ..._`` line.

Markdown passes raw HTML through, so text read from the runs (a take's name, a failure
detail, a parameter) could otherwise add a tag, a script handler or a remote image to
every viewer of the report.  Every text goes through :func:`inline` (:func:`cell` in a
table): credentials masked (:func:`reports.redaction.redacted`), line breaks folded into
spaces (a line of its own could start a block), and the two constructs that turn text into
markup neutralised with character references, which renderers show as the character
itself: ``<`` before a letter, ``/``, ``!`` or ``?`` (how every raw HTML tag, comment,
declaration and autolink starts, CommonMark 0.31 sections 6.5-6.6) becomes ``&lt;``, and
``](`` (an inline link or image) becomes ``&#93;(``.  Everything else is left as it is, so
plain text reads the same in the source.
"""
from __future__ import annotations

import html
import re
from pathlib import Path

from reports.document import Bullets, Figure, Heading, Paragraph, Report, Table
from reports.redaction import redacted

FIGURE_DIR = "figures"

_TAG_START = re.compile(r"<(?=[A-Za-z/!?])")
_LINE_BREAK = re.compile(r"\r\n|\r|\n")


def inline(text) -> str:
    """``text`` as one line of Markdown that shows it literally: credentials masked, no markup."""
    one_line = _LINE_BREAK.sub(" ", redacted(text))
    return _TAG_START.sub("&lt;", one_line).replace("](", "&#93;(")


def cell(text) -> str:
    """``text`` in a pipe-table cell: :func:`inline`, with ``\\`` and ``|`` escaped."""
    return inline(redacted(text).replace("\\", "\\\\").replace("|", "\\|"))


def _image_text(text) -> str:
    """Alternative text of an image, whose brackets would end it early."""
    return inline(text).replace("[", "&#91;").replace("]", "&#93;")


def table_md(t: Table) -> str:
    lines = [f"**{cell(t.caption)}**", "", "| " + " | ".join(cell(h) for h in t.header) + " |",
             "|" + "|".join("---" for _ in t.header) + "|"]
    lines += ["| " + " | ".join(cell(c.text) for c in row) + " |" for row in t.rows]
    if t.note:
        lines += ["", f"_{cell(t.note)}_"]
    return "\n".join(lines)


def block_md(block) -> str:
    if isinstance(block, Paragraph):
        return f"> {inline(block.text)}" if block.css == "note" else inline(block.text)
    if isinstance(block, Bullets):
        return "\n".join(f"- {inline(i)}" for i in block.items)
    if isinstance(block, Heading):
        return f"### {inline(block.text)}"
    if isinstance(block, Table):
        return table_md(block)
    if isinstance(block, Figure):
        return (f"![{_image_text(block.alt or block.caption)}]({FIGURE_DIR}/{block.filename})\n\n"
                f"_{inline(block.caption)}_")
    raise TypeError(f"cannot write a {type(block).__name__} block")


def render(report: Report) -> str:
    """The Markdown text (figures referenced under ``figures/``)."""
    parts = [f"# {inline(report.title)}", "", inline(report.subtitle), "", f"_{inline(report.generated)}_", "",
             "Contents: " + " · ".join(f"[{inline(s.title)}](#{html.escape(s.id, quote=True)})"
                                       for s in report.sections), ""]
    for s in report.sections:
        parts += [f'<a id="{html.escape(s.id, quote=True)}"></a>', "", f"## {inline(s.title)}", ""]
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
