"""Render a :class:`reports.document.Document` as one self-contained ``index.html``.

No scripts, no external resources: CSS is inline and images are referenced relatively
(``figures/NAME.png``), so the page opens from disk without a server or network.
"""
from __future__ import annotations

from html import escape

import pandas as pd

from reports.document import Bullets, Document, Figure, Heading, Paragraph, Table

VERDICT_CLASSES = {
    "holds": "v-holds", "holds in direction only": "v-direction", "inconclusive": "v-inconc",
    "does not hold": "v-fails", "not measurable": "v-na",
}
CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#1d1d1f;
background:#fafafa;line-height:1.45}
main{max-width:1180px;margin:0 auto;padding:24px 32px 64px;background:#fff}
h1{margin:0 0 4px;font-size:28px}h2{margin-top:40px;border-bottom:2px solid #ddd;padding-bottom:4px}
h3{margin-top:28px}.subtitle{color:#555;margin:0 0 16px}
nav{background:#f3f3f6;border:1px solid #e0e0e6;border-radius:6px;padding:8px 16px;margin:12px 0}
nav ul{margin:4px 0;padding-left:20px;columns:2}nav a{text-decoration:none;color:#0b57d0}
figure{margin:16px 0 24px}figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:14px;color:#333;margin-top:6px}
table{border-collapse:collapse;font-size:13px;margin:8px 0 4px;display:block;overflow-x:auto}
th,td{border:1px solid #ddd;padding:4px 8px;text-align:left;vertical-align:top}
th{background:#f0f0f4}tr:nth-child(even) td{background:#fbfbfd}
.caption{font-size:13px;color:#444;margin:2px 0 16px}
td.v-holds{background:#d6f5d6 !important;font-weight:600}
td.v-direction{background:#eef7c8 !important;font-weight:600}
td.v-inconc{background:#eeeeee !important;font-weight:600}
td.v-fails{background:#f9d0d0 !important;font-weight:600}
td.v-na{background:#f5f5f5 !important;color:#777;font-weight:600}
"""


def _table(t: Table) -> str:
    df = t.df if t.max_rows is None else t.df.head(t.max_rows)
    head = "".join(f"<th>{escape(str(c))}</th>" for c in df.columns)
    body = []
    for _, row in df.iterrows():
        cells = []
        for c in df.columns:
            v = "" if pd.isna(row[c]) else str(row[c])
            cls = VERDICT_CLASSES.get(v, "") if c in t.verdict_columns else ""
            attr = f' class="{cls}"' if cls else ""
            cells.append(f"<td{attr}>{escape(v).replace(chr(10), '<br>')}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    parts = [f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"]
    notes = []
    if t.max_rows is not None and len(t.df) > t.max_rows:
        notes.append(f"First {t.max_rows} of {len(t.df)} rows.")
    if t.caption:
        notes.append(escape(t.caption))
    if t.csv:
        notes.append(f'Full table: <a href="{escape(t.csv)}">{escape(t.csv)}</a>')
    if notes:
        parts.append(f'<p class="caption">{" ".join(notes)}</p>')
    return "\n".join(parts)


def _figure(f: Figure) -> str:
    links = ", ".join(f'<a href="{escape(c)}">{escape(c)}</a>' for c in f.csv)
    data = f" Numbers: {links}." if links else ""
    return (f'<figure><a href="{escape(f.png)}"><img src="{escape(f.png)}" '
            f'alt="{escape(f.alt)}"></a><figcaption>{escape(f.caption)}{data}</figcaption>'
            "</figure>")


def render_html(doc: Document) -> str:
    """The report as an HTML5 page (string).

    Parameters
    ----------
    doc : Document
        The report content.

    Returns
    -------
    str
    """
    toc = "".join(f'<li><a href="#{h.anchor}">{escape(h.text)}</a></li>' for h in doc.toc)
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           f"<title>{escape(doc.title)}</title><style>{CSS}</style></head><body><main>",
           f"<h1>{escape(doc.title)}</h1>", f'<p class="subtitle">{escape(doc.subtitle)}</p>',
           f"<nav><strong>Contents</strong><ul>{toc}</ul></nav>"]
    for b in doc.blocks:
        if isinstance(b, Heading):
            out.append(f'<h{b.level} id="{b.anchor}">{escape(b.text)}</h{b.level}>')
        elif isinstance(b, Paragraph):
            out.append(f"<p>{escape(b.text)}</p>")
        elif isinstance(b, Bullets):
            out.append("<ul>" + "".join(f"<li>{escape(i)}</li>" for i in b.items) + "</ul>")
        elif isinstance(b, Figure):
            out.append(_figure(b))
        elif isinstance(b, Table):
            out.append(_table(b))
        else:
            raise TypeError(f"unknown block {type(b).__name__}")
    out.append("</main></body></html>")
    return "\n".join(out) + "\n"
