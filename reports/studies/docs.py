"""docs/ tables regenerated from tracked runs: marked blocks replaced, nothing else touched.

A table in a docs page is a block between two HTML comments (invisible in rendered Markdown)::

    <!-- study:planted_feet/summary -->
    ... (replaced) ...
    <!-- /study:planted_feet/summary -->

:func:`replace_blocks` replaces the text between the markers of every block it can render and
leaves every other byte of the page as it was (the markers too); a block whose study has no
tracked runs, or whose table the study does not have, is left as it was and reported.  The
rendered block is the table, its note, and the exact commands that made its runs (as
``benchmarks/update_readme.py`` fills README blocks from benchmark CSVs).
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Callable

#: A block: ``<!-- study:STUDY/TABLE -->`` ... ``<!-- /study:STUDY/TABLE -->`` (the same STUDY/TABLE).
#: ``TABLE@TAG`` names a second block of the same table (e.g. measured in another store, rebuilt with
#: ``--block STUDY/TABLE@TAG``); the tag only tells the blocks apart, the table rendered is TABLE's.
BLOCK = re.compile(r"(<!-- study:(?P<study>[\w-]+)/(?P<table>[\w-]+(?:@[\w-]+)?) -->\n)(?P<body>.*?)"
                   r"(\n?<!-- /study:(?P=study)/(?P=table) -->)", re.S)


def block_table(table: str) -> str:
    """The study table a block's ``TABLE`` or ``TABLE@TAG`` shows (the tag removed)."""
    return table.split("@", 1)[0]


def blocks_in(text: str) -> list[tuple[str, str]]:
    """The ``(study, table)`` of every block of ``text``, in order."""
    return [(m.group("study"), m.group("table")) for m in BLOCK.finditer(text)]


def replace_blocks(text: str, render: Callable[[str, str], str | None]) -> tuple[str, list, list]:
    """``text`` with each block's body replaced by ``render(study, table)``.

    Parameters
    ----------
    text : str
    render : callable
        ``render(study, table) -> str or None``: the new body, or None to leave the block as it is.

    Returns
    -------
    new_text : str
    replaced : list of (study, table)
    kept : list of (study, table)
        Blocks left as they were (``render`` gave None).
    """
    replaced, kept = [], []

    def one(m: re.Match) -> str:
        key = (m.group("study"), m.group("table"))
        body = render(*key)
        if body is None:
            kept.append(key)
            return m.group(0)
        replaced.append(key)
        return m.group(1) + body.rstrip("\n") + "\n" + m.group(5).lstrip("\n")

    return BLOCK.sub(one, text), replaced, kept


def only_blocks(render: Callable[[str, str], str | None], selected) -> Callable[[str, str], str | None]:
    """``render`` limited to the blocks named in ``selected`` (``"STUDY/TABLE"`` or ``"STUDY/TABLE@TAG"``
    strings, matched exactly: an untagged name selects the untagged block only); every other block is kept as it is (a page's blocks may come from different stores, each regenerated with its own).

    Raises
    ------
    ValueError
        A name is not of the form ``STUDY/TABLE``.
    """
    keys = set()
    for name in selected:
        study, _, table = str(name).partition("/")
        if not study or not table or "/" in table or table.startswith("@") or table.endswith("@"):
            raise ValueError(f"a block is named STUDY/TABLE or STUDY/TABLE@TAG (e.g. long_walks/summary); "
                             f"got {name!r}")
        keys.add((study, table))

    def render_selected(study: str, table: str):
        return render(study, table) if (study, table) in keys else None

    return render_selected


def regenerate(pages: list[Path], render: Callable[[str, str], str | None], check: bool = False) -> dict:
    """Replace the blocks of every page in ``pages`` (written back unless ``check``).

    Returns
    -------
    dict
        ``{page: (replaced, kept, changed)}`` per page with blocks; ``changed`` is True when the
        page's text differs from before.
    """
    out = {}
    for page in pages:
        text = page.read_text()
        if not blocks_in(text):
            continue
        new, replaced, kept = replace_blocks(text, render)
        if new != text and not check:
            page.write_text(new)
        out[page] = (replaced, kept, new != text)
    return out
