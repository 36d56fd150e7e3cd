"""Render a :class:`reports.document.Document` as GitHub-flavoured Markdown (``report.md``).

Images and tables are linked relatively, so the file renders on GitHub next to its folders.
"""
from __future__ import annotations

import pandas as pd

from reports.document import Bullets, Document, Figure, Heading, Paragraph, Table

VERDICT_MARKS = {"holds": "**holds**", "holds in direction only": "**holds in direction only**",
                 "inconclusive": "**inconclusive**", "does not hold": "**does not hold**",
                 "not measurable": "**not measurable**"}


def _cell(v) -> str:
    s = "" if pd.isna(v) else str(v)
    return s.replace("\\", "\\\\").replace("|", "\\|").replace("\n", "<br>")


def _text(s: str) -> str:
    """Escape characters that GitHub would read as markup in plain text."""
    for ch in ("\\", "*", "_", "`", "[", "]", "<", ">", "#"):
        s = s.replace(ch, "\\" + ch)
    return s


def _table(t: Table) -> list[str]:
    df = t.df if t.max_rows is None else t.df.head(t.max_rows)
    lines = ["| " + " | ".join(_cell(c) for c in df.columns) + " |",
             "|" + "|".join("---" for _ in df.columns) + "|"]
    for _, row in df.iterrows():
        cells = []
        for c in df.columns:
            v = _cell(row[c])
            cells.append(VERDICT_MARKS.get(v, v) if c in t.verdict_columns else v)
        lines.append("| " + " | ".join(cells) + " |")
    notes = []
    if t.max_rows is not None and len(t.df) > t.max_rows:
        notes.append(f"First {t.max_rows} of {len(t.df)} rows.")
    if t.caption:
        notes.append(_text(t.caption))
    if t.csv:
        notes.append(f"Full table: [{t.csv}]({t.csv})")
    return lines + ([""] + [" ".join(notes)] if notes else [])


def render_markdown(doc: Document) -> str:
    """The report as Markdown (string).

    Parameters
    ----------
    doc : Document
        The report content.

    Returns
    -------
    str
    """
    out = [f"# {_text(doc.title)}", "", _text(doc.subtitle), "", "**Contents**", ""]
    out += [f"- [{h.text}](#{h.anchor})" for h in doc.toc] + [""]
    for b in doc.blocks:
        if isinstance(b, Heading):
            out += ["#" * b.level + " " + b.text, ""]
        elif isinstance(b, Paragraph):
            out += [_text(b.text), ""]
        elif isinstance(b, Bullets):
            out += [f"- {_text(i)}" for i in b.items] + [""]
        elif isinstance(b, Figure):
            data = ", ".join(f"[{c}]({c})" for c in b.csv)
            out += [f"![{_cell(b.alt)}]({b.png})", "",
                    f"*{_text(b.caption)}*" + (f" Numbers: {data}." if data else ""), ""]
        elif isinstance(b, Table):
            out += _table(b) + [""]
        else:
            raise TypeError(f"unknown block {type(b).__name__}")
    return "\n".join(out).rstrip() + "\n"
