"""A generated block inside a hand-written docs page, replaced in place by a study's command.

The page holds ``<!-- BEGIN GENERATED <name> -->`` ... ``<!-- END GENERATED <name> -->``; the
study's ``--insert-into`` replaces what lies between the two markers and leaves the prose around
them alone.
"""
from __future__ import annotations

from pathlib import Path


def insert_generated(path, name: str, text: str) -> None:
    """Replace the block ``name`` of the Markdown file ``path`` with ``text``.

    Raises
    ------
    ValueError
        If the file lacks either marker, or has them out of order.
    """
    path = Path(path)
    page = path.read_text()
    begin, end = f"<!-- BEGIN GENERATED {name} -->", f"<!-- END GENERATED {name} -->"
    i, j = page.find(begin), page.find(end)
    if i < 0 or j < 0 or j < i:
        raise ValueError(f"{path} has no generated block {name!r}: expected the lines {begin!r} and {end!r}, "
                         f"in that order")
    path.write_text(page[:i + len(begin)] + "\n" + text.rstrip("\n") + "\n" + page[j:])
