"""The report as a document: blocks (headings, paragraphs, lists, tables, figures) written as Markdown and HTML.

:class:`Document` collects the blocks; :func:`write_document` writes
``report.md``, ``report.html`` (the PNGs embedded, so it is self-contained)
and every table's CSV.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

import numpy as np
import pandas as pd

from ..files import write_csv, write_text
from ..study import output_path

__all__ = ["Document", "write_document"]


def _cell(x, dash: bool = False) -> str:
    if x is None:
        return ""
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (float, np.floating)):
        return ("—" if dash else "nan") if not np.isfinite(x) else f"{x:.4g}"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return str(x).replace("|", "\\|").replace("\n", " ")


class Document:
    """Blocks rendered both to Markdown and to HTML."""

    def __init__(self) -> None:
        self.blocks: list[tuple] = []

    def extend(self, other: "Document") -> None:
        """Append the blocks of ``other``."""
        self.blocks += other.blocks

    def tables(self) -> list[tuple[pd.DataFrame, str]]:
        """(table, csv path relative to the report) of every table block."""
        return [(b[1], b[2]) for b in self.blocks if b[0] == "table"]

    def h(self, level: int, text: str):
        self.blocks.append(("h", level, text))

    def p(self, text: str):
        self.blocks.append(("p", text))

    def code(self, text: str):
        self.blocks.append(("code", text))

    def items(self, items):
        self.blocks.append(("ul", list(items)))

    def table(self, df: pd.DataFrame, csv: str, dash: tuple[str, ...] = ()):
        """``dash``: columns whose missing values mean "none" (shown as an em dash, empty in the CSV)."""
        self.blocks.append(("table", df, csv, tuple(dash)))

    def fig(self, png: str, caption: str):
        self.blocks.append(("fig", png, caption))

    def markdown(self) -> str:
        out = []
        for b in self.blocks:
            if b[0] == "h":
                out.append("#" * b[1] + " " + b[2])
            elif b[0] == "p":
                out.append(b[1])
            elif b[0] == "code":
                out.append("```\n" + b[1] + "\n```")
            elif b[0] == "ul":
                out.append("\n".join(f"- {x}" for x in b[1]))
            elif b[0] == "table":
                df, csv = b[1], b[2]
                lines = ["| " + " | ".join(map(str, df.columns)) + " |", "|" + "---|" * len(df.columns)]
                dash = [c in b[3] for c in df.columns]
                lines += ["| " + " | ".join(_cell(v, d) for v, d in zip(row, dash)) + " |" for row in df.itertuples(index=False)]
                out.append("\n".join(lines) + f"\n\n<sub>data: [{csv}]({csv})</sub>")
            elif b[0] == "fig":
                out.append(f"![{b[2]}]({b[1]})\n\n*{b[2]}*")
        return "\n\n".join(out) + "\n"

    def html(self, root: Path, title: str) -> str:
        e = html.escape
        out = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{e(title)}</title><style>"
               "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
               "table{border-collapse:collapse;font-size:13px;margin:0.5em 0}td,th{border:1px solid #bbb;padding:2px 6px}"
               "th{background:#eee}img{max-width:100%}pre{background:#f4f4f4;padding:0.5em}figcaption{font-style:italic}"
               "</style></head><body>"]
        for b in self.blocks:
            if b[0] == "h":
                out.append(f"<h{b[1]}>{e(b[2])}</h{b[1]}>")
            elif b[0] == "p":
                out.append(f"<p>{_inline(b[1])}</p>")
            elif b[0] == "code":
                out.append(f"<pre>{e(b[1])}</pre>")
            elif b[0] == "ul":
                out.append("<ul>" + "".join(f"<li>{_inline(x)}</li>" for x in b[1]) + "</ul>")
            elif b[0] == "table":
                df, csv = b[1], b[2]
                dash = [c in b[3] for c in df.columns]
                rows = "".join("<tr>" + "".join(f"<td>{e(_cell(v, d)).replace(chr(92) + '|', '|')}</td>" for v, d in zip(r, dash))
                               + "</tr>" for r in df.itertuples(index=False))
                out.append("<table><tr>" + "".join(f"<th>{e(str(c))}</th>" for c in df.columns) + f"</tr>{rows}</table>"
                           f"<small>data: <a href='{e(csv)}'>{e(csv)}</a></small>")
            elif b[0] == "fig":
                data = base64.b64encode((root / b[1]).read_bytes()).decode("ascii")
                out.append(f"<figure><img alt='{e(b[2])}' src='data:image/png;base64,{data}'>"
                           f"<figcaption>{e(b[2])}</figcaption></figure>")
        out.append("</body></html>")
        return "\n".join(out) + "\n"


def _inline(text: str) -> str:
    """Markdown `code` and **bold** to HTML (the only inline markup the report uses)."""
    t = html.escape(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)


def write_document(doc: Document, out: Path, title: str) -> Path:
    """Write every table of ``doc`` as its CSV, then ``out/report.md`` and ``out/report.html``; the Markdown's path.

    The figures the document shows must already be in ``out``: the HTML embeds them.
    """
    for df, csv in doc.tables():
        write_csv(df, output_path(out, *csv.split("/")))
    write_text(doc.markdown(), output_path(out, "report.md"))
    write_text(doc.html(out, title), output_path(out, "report.html"))
    return out / "report.md"
