"""A renderer-neutral report: a list of blocks.

:mod:`reports.html` and :mod:`reports.markdown` both render them, so the two outputs
always carry the same content.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import pandas as pd


def slug(text: str) -> str:
    """Anchor id for a heading, as GitHub computes it (lowercase, punctuation dropped)."""
    s = re.sub(r"[^\w\- ]", "", text.strip().lower())
    return s.replace(" ", "-")


@dataclass
class Heading:
    """A section heading (level 2 headings make the table of contents)."""

    text: str
    level: int = 2

    @property
    def anchor(self) -> str:
        """The heading's HTML anchor (a slug of its text)."""
        return slug(self.text)


@dataclass
class Paragraph:
    """Plain text (no markup)."""

    text: str


@dataclass
class Bullets:
    """A bulleted list of plain-text items."""

    items: list[str]


@dataclass
class Figure:
    """A PNG under ``figures/`` with the CSV(s) under ``tables/`` holding its numbers."""

    png: str
    alt: str
    caption: str
    csv: list[str] = field(default_factory=list)


@dataclass
class Table:
    """A table of display strings; ``csv`` links the full numeric table, if any."""

    df: pd.DataFrame
    caption: str = ""
    csv: str | None = None
    verdict_column: str | tuple[str, ...] | None = None
    max_rows: int | None = None

    @property
    def verdict_columns(self) -> tuple[str, ...]:
        """The columns whose cells are verdicts (coloured / marked)."""
        if self.verdict_column is None:
            return ()
        return (self.verdict_column,) if isinstance(self.verdict_column, str) else self.verdict_column


@dataclass
class Document:
    """The whole report."""

    title: str
    subtitle: str
    blocks: list = field(default_factory=list)

    def add(self, *blocks) -> None:
        """Append blocks in order."""
        self.blocks.extend(blocks)

    @property
    def toc(self) -> list[Heading]:
        """Level-2 headings, in order."""
        return [b for b in self.blocks if isinstance(b, Heading) and b.level == 2]

    def links(self) -> list[str]:
        """Every relative file the report links to (figures and tables)."""
        out = []
        for b in self.blocks:
            if isinstance(b, Figure):
                out += [b.png, *b.csv]
            elif isinstance(b, Table) and b.csv:
                out.append(b.csv)
        return out
