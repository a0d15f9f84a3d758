"""The report's content as plain data, written out by :mod:`reports.html` and :mod:`reports.markdown`.

A :class:`Report` is a list of :class:`Section` objects, each a list of blocks:
:class:`Paragraph`, :class:`Bullets`, :class:`Heading`, :class:`Table`, :class:`Figure`.
Table cells keep the exact value they show and, when the value is one run's tracked
value, the run id and the ``mlflow.search_runs`` column it came from, so the HTML can
carry them as ``data-*`` attributes and a test can check every number against MLflow.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from reports.stats import Estimate, format_estimate, format_number


@dataclass
class Cell:
    """One table cell.

    Attributes
    ----------
    text : str
        What is shown.
    value : float, str or None
        The exact value (``repr`` of a float in the HTML), for checking.
    run_id : str or None
        The run the value belongs to, for a value read from one run.
    key : str or None
        Its column: ``metrics.<name>``, ``params.<name>``, ``tags.<name>``.
    css : str
        Extra CSS classes (e.g. ``verdict supported``).
    """

    text: str
    value: object = None
    run_id: str | None = None
    key: str | None = None
    css: str = ""


def num(value, digits: int = 4, **kw) -> Cell:
    """A numeric cell (``-`` for a missing value)."""
    try:
        v = None if value is None else float(value)
    except (TypeError, ValueError):
        return Cell(str(value), value, **kw)
    return Cell(format_number(v, digits), v, **kw)


def est(e: Estimate, digits: int = 4) -> Cell:
    """A mean-over-seeds cell with its interval; the value is the mean."""
    return Cell(format_estimate(e, digits), e.mean if e.n else None)


def text(value, **kw) -> Cell:
    return Cell("" if value is None else str(value), value, **kw)


@dataclass
class Table:
    id: str
    caption: str
    header: list
    rows: list
    note: str = ""


@dataclass
class Figure:
    """An image: PNG or GIF bytes."""

    id: str
    caption: str
    data: bytes
    mime: str = "image/png"
    alt: str = ""

    @property
    def filename(self) -> str:
        return f"{self.id}.{self.mime.split('/')[-1]}"


@dataclass
class Paragraph:
    text: str
    css: str = ""


@dataclass
class Bullets:
    items: list


@dataclass
class Heading:
    text: str
    id: str = ""


@dataclass
class Section:
    id: str
    title: str
    blocks: list = field(default_factory=list)

    def add(self, *blocks) -> "Section":
        self.blocks.extend(b for b in blocks if b is not None)
        return self


@dataclass
class Report:
    title: str
    subtitle: str
    generated: str
    sections: list = field(default_factory=list)

    def figures(self) -> list:
        return [b for s in self.sections for b in s.blocks if isinstance(b, Figure)]
