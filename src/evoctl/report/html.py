"""The self-contained ``report.html`` of a run: figures, tables, and what ran.

The page needs no network: the style sheet is inline and every figure is embedded as a base64
PNG data URI, wrapped in a link to the PNG file written next to the page (the same image at
full size). Nothing is fetched, there is no script.

References
----------
Tan, Cheong and Peng, section 4 (Figures 6-9, Table 1).
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from typing import NamedTuple

__all__ = ["FigureEntry", "Table", "render_report"]


class Table(NamedTuple):
    """A table of the report."""

    title: str
    """Heading."""
    header: tuple[str, ...]
    """Column names (with units)."""
    rows: tuple[tuple[str, ...], ...]
    """Cells, already formatted."""
    note: str = ""
    """A sentence under the table."""


class FigureEntry(NamedTuple):
    """A figure of the report."""

    file_name: str
    """Name of the PNG file next to ``report.html``."""
    caption: str
    """Caption."""
    png: bytes
    """The PNG image."""


_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Helvetica, Arial, sans-serif;
       margin: 2em auto; max-width: 1200px; color: #222; line-height: 1.4; padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; } td:first-child, th:first-child { text-align: left; }
figure { margin: 1em 0 2em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
.warn { background: #fff3cd; border: 1px solid #e0b000; padding: 0.6em 1em; }
summary { cursor: pointer; } summary h2 { display: inline; }
.note { font-size: 0.85em; color: #555; } code { background: #f4f4f4; padding: 0 0.2em; }
"""


def _e(text: object) -> str:
    return html.escape(str(text), quote=True)


LONG_TABLE_ROWS = 20
"""Tables with more rows than this are shown collapsed (``<details>`` without ``open``)."""


def _table(t: Table) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in t.header)
    body = "\n".join("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in row) + "</tr>" for row in t.rows)
    if not t.rows:
        body = f'<tr><td colspan="{len(t.header)}">(none)</td></tr>'
    note = f'<p class="note">{_e(t.note)}</p>' if t.note else ""
    is_open = "" if len(t.rows) > LONG_TABLE_ROWS else " open"
    rows = f" ({len(t.rows)} rows)" if len(t.rows) > LONG_TABLE_ROWS else ""
    return (
        f"<details{is_open}><summary><h2>{_e(t.title)}{rows}</h2></summary>\n"
        f"<table>\n<tr>{head}</tr>\n{body}\n</table>\n{note}</details>"
    )


def _figure(f: FigureEntry) -> str:
    data = base64.b64encode(f.png).decode("ascii")
    name = _e(f.file_name)
    return (
        f'<figure id="{name}"><a href="{name}">'
        f'<img src="data:image/png;base64,{data}" alt="{_e(f.caption)}"></a>'
        f"<figcaption><b>{name}</b>: {_e(f.caption)}</figcaption></figure>"
    )


def render_report(
    *,
    title: str,
    facts: Sequence[tuple[str, str]],
    warnings: Sequence[str],
    figures: Sequence[FigureEntry],
    tables: Sequence[Table],
) -> str:
    """Return the HTML text of the report page.

    Parameters
    ----------
    title : str
        Page title.
    facts : sequence of (name, value)
        What ran (scenario, seed, version, mode, ...), shown last, after the tables.
    warnings : sequence of str
        Shown in a box at the top (e.g. the run was cut short).
    figures : sequence of FigureEntry
        Embedded as data URIs, linked to their files.
    tables : sequence of Table
        After the figures, each in a ``<details>`` element, collapsed when it has more than
        :data:`LONG_TABLE_ROWS` rows.

    Returns
    -------
    str
        A complete HTML5 document without external resources.
    """
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{_e(title)}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>{_e(title)}</h1>",
    ]
    if warnings:
        items = "".join(f"<li>{_e(w)}</li>" for w in warnings)
        parts.append(f'<div class="warn"><b>Warnings</b><ul>{items}</ul></div>')
    parts.append("<h2>Contents</h2><ul>")
    parts.extend(f'<li><a href="#{_e(f.file_name)}">{_e(f.file_name)}</a></li>' for f in figures)
    parts.append('<li><a href="#tables">tables</a></li></ul>')
    parts.append("<h2>Figures</h2>")
    parts.extend(_figure(f) for f in figures)
    parts.append('<h2 id="tables">Tables</h2>')
    parts.extend(_table(t) for t in tables)
    rows = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in facts)
    parts.append(f"<details open><summary><h2>Run</h2></summary><table>{rows}</table></details>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
