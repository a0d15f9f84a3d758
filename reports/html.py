"""Write a :class:`~reports.document.Report` as one self-contained HTML file.

Images are embedded as base64 ``data:`` URIs; there is no script and no external resource
(a Content-Security-Policy forbids any), so the file opens anywhere, offline.  Table cells
carry their exact value (``data-value``; ``repr`` of a float) and, for a value of one run,
``data-run-id`` and ``data-key`` (the ``mlflow.search_runs`` column), so the numbers can be
checked against the tracking store.  The output is a pure function of the report; the
only line that changes between builds of the same runs is the ``<p class="timestamp">``.
Every text, attribute value and cell goes through :func:`escaped`: credentials masked,
markup escaped, so nothing read from a run can add a tag.
"""
from __future__ import annotations

import base64
import html
from pathlib import Path

from reports.document import Bullets, Cell, Figure, Heading, Paragraph, Report, Table
from reports.redaction import redacted

CSS = """
:root { --fg: #1d2430; --muted: #5b6573; --line: #d9dee5; --bg: #ffffff; --band: #f5f7fa;
        --ok: #1b7f3b; --bad: #b3261e; --maybe: #8a6d00; }
* { box-sizing: border-box; }
body { margin: 0; color: var(--fg); background: var(--bg);
       font: 14px/1.45 -apple-system, "Segoe UI", "DejaVu Sans", Helvetica, Arial, sans-serif; }
header { padding: 22px 32px 12px; border-bottom: 1px solid var(--line); background: var(--band); }
header h1 { margin: 0 0 4px; font-size: 22px; }
header p { margin: 2px 0; color: var(--muted); }
nav { padding: 8px 32px; border-bottom: 1px solid var(--line); font-size: 13px; }
nav a { margin-right: 14px; color: #1f4e9c; text-decoration: none; white-space: nowrap; }
main { padding: 8px 32px 40px; max-width: 1400px; }
section { margin-top: 26px; }
h2 { font-size: 18px; border-bottom: 2px solid var(--line); padding-bottom: 4px; }
h3 { font-size: 15px; margin: 20px 0 6px; }
p.note { color: var(--maybe); background: #fff8e1; padding: 6px 10px; border-left: 3px solid #e0b400; }
p.omitted { color: var(--muted); font-style: italic; }
figure { margin: 14px 0; }
figure img { max-width: 100%; height: auto; border: 1px solid var(--line); background: #fff; }
figcaption { color: var(--muted); font-size: 12.5px; margin-top: 4px; }
.table-wrap { overflow-x: auto; margin: 10px 0 4px; }
table { border-collapse: collapse; font-size: 12.5px; }
caption { text-align: left; font-weight: 600; padding: 4px 0; }
th, td { border: 1px solid var(--line); padding: 3px 7px; text-align: left; vertical-align: top; }
th { background: var(--band); }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
p.table-note { color: var(--muted); font-size: 12px; margin: 2px 0 10px; }
td.verdict { font-weight: 700; text-transform: uppercase; font-size: 11.5px; white-space: nowrap; }
td.supported { color: var(--ok); background: #e8f5ec; }
td.refuted { color: var(--bad); background: #fdecea; }
td.inconclusive { color: var(--maybe); background: #fff8e1; }
td.resolved { font-weight: 700; }
#runs-table td:nth-child(-n+5) { white-space: nowrap; }
#claims-table td:nth-child(2) { min-width: 220px; font-weight: 600; }
#claims-table td:nth-child(5), #claims-table td:nth-child(6) { min-width: 240px; color: var(--muted); }
"""

CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"


def escaped(text) -> str:
    """``text`` (None as empty) as HTML text or attribute value: credentials masked
    (:func:`reports.redaction.redacted`), then ``& < > " '`` escaped.  Every text of the page goes
    through here."""
    return html.escape(redacted("" if text is None else text), quote=True)


def data_value(value) -> str | None:
    """The ``data-value`` text of a cell value (None: no attribute)."""
    if value is None:
        return None
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return repr(value)          # round-trips exactly: float(data-value) == the tracked value
    return str(value)


def _is_num(cell: Cell) -> bool:
    return isinstance(cell.value, (int, float)) and not isinstance(cell.value, bool)


def cell_html(cell: Cell) -> str:
    attrs = []
    classes = (["num"] if _is_num(cell) else []) + (cell.css.split() if cell.css else [])
    if classes:
        attrs.append(f'class="{escaped(" ".join(classes))}"')
    dv = data_value(cell.value)
    if dv is not None:
        attrs.append(f'data-value="{escaped(dv)}"')
    if cell.run_id:
        attrs.append(f'data-run-id="{escaped(cell.run_id)}"')
    if cell.key:
        attrs.append(f'data-key="{escaped(cell.key)}"')
    return f"<td{' ' + ' '.join(attrs) if attrs else ''}>{escaped(cell.text)}</td>"


def table_html(t: Table) -> str:
    head = "".join(f"<th>{escaped(h)}</th>" for h in t.header)
    body = "\n".join("<tr>" + "".join(cell_html(c) for c in row) + "</tr>" for row in t.rows)
    out = (f'<div class="table-wrap"><table id="{escaped(t.id)}">\n<caption>{escaped(t.caption)}</caption>\n'
           f"<thead><tr>{head}</tr></thead>\n<tbody>\n{body}\n</tbody></table></div>")
    if t.note:
        out += f'\n<p class="table-note">{escaped(t.note)}</p>'
    return out


def figure_html(f: Figure) -> str:
    payload = base64.b64encode(f.data).decode("ascii")
    return (f'<figure id="{escaped(f.id)}"><img src="data:{escaped(f.mime)};base64,{payload}" '
            f'alt="{escaped(f.alt or f.caption)}">'
            f"<figcaption>{escaped(f.caption)}</figcaption></figure>")


def block_html(block) -> str:
    if isinstance(block, Paragraph):
        if block.css:
            return f'<p class="{escaped(block.css)}">{escaped(block.text)}</p>'
        return f"<p>{escaped(block.text)}</p>"
    if isinstance(block, Bullets):
        return "<ul>\n" + "\n".join(f"<li>{escaped(i)}</li>" for i in block.items) + "\n</ul>"
    if isinstance(block, Heading):
        if block.id:
            return f'<h3 id="{escaped(block.id)}">{escaped(block.text)}</h3>'
        return f"<h3>{escaped(block.text)}</h3>"
    if isinstance(block, Table):
        return table_html(block)
    if isinstance(block, Figure):
        return figure_html(block)
    raise TypeError(f"cannot write a {type(block).__name__} block")


def render(report: Report) -> str:
    """The whole HTML document as a string."""
    nav = " ".join(f'<a href="#{escaped(s.id)}">{escaped(s.title)}</a>' for s in report.sections)
    parts = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
             f'<meta http-equiv="Content-Security-Policy" content="{CSP}">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             f"<title>{escaped(report.title)}</title>", f"<style>{CSS}</style>", "</head>", "<body>",
             f"<header><h1>{escaped(report.title)}</h1>", f"<p>{escaped(report.subtitle)}</p>",
             f'<p class="timestamp">{escaped(report.generated)}</p>', "</header>", f"<nav>{nav}</nav>", "<main>"]
    for s in report.sections:
        parts.append(f'<section id="{escaped(s.id)}">')
        parts.append(f"<h2>{escaped(s.title)}</h2>")
        parts.extend(block_html(b) for b in s.blocks)
        parts.append("</section>")
    parts += ["</main>", "</body>", "</html>", ""]
    return "\n".join(parts)


def write(report: Report, path) -> Path:
    """Write the report to ``path`` (UTF-8) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render(report), encoding="utf-8")
    return path
