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

__all__ = ["Document", "write_document", "MISSING", "CSS"]


#: How a missing number is shown (never ``nan``): an em dash (empty in the CSV).
MISSING = "—"

#: The page's style: readable at 800 px without sideways scrolling (wide tables scroll in their own box,
#: the first column stays in view), numbers right-aligned, long text columns wrapped at a readable width.
CSS = (
    "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.4;"
    "overflow-wrap:anywhere}"
    ".tw{overflow-x:auto;max-width:100%;margin:0.5em 0}"
    "table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #bbb;padding:2px 6px;vertical-align:top}"
    "th{background:#eee;position:sticky;top:0}"
    "td:first-child,th:first-child{position:sticky;left:0;background:#f8f8f8;z-index:1}"
    "td.n{text-align:right;white-space:nowrap;font-variant-numeric:tabular-nums}"
    ".tw table{overflow-wrap:normal}th{white-space:nowrap}td.t{min-width:14em;max-width:32em}"
    "img{max-width:100%;height:auto}pre{background:#f4f4f4;padding:0.5em;white-space:pre-wrap;"
    "overflow-wrap:anywhere}figure{margin:1em 0}figcaption{font-style:italic}"
    "nav.toc{background:#f6f6f6;padding:0.3em 1em;border:1px solid #ddd}nav.toc ul{margin:0.2em 0}"
)


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


def _cell(x, dash: bool = True) -> str:
    if x is None:
        return ""
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (float, np.floating)):
        return MISSING if not np.isfinite(x) else f"{x:.4g}"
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
        """``dash``: kept for callers; every missing number is shown as :data:`MISSING` (empty in the CSV)."""
        self.blocks.append(("table", df, csv, tuple(dash)))

    def fig(self, png: str, caption: str):
        self.blocks.append(("fig", png, caption))

    def markdown(self) -> str:
        """The Markdown text: a table of contents (as the HTML's) before the first level-2 heading, which,
        as every heading below the title, has an explicit anchor (``<a id=...>``, the HTML's ids: the same
        links in both)."""
        out = []
        heads = iter(self.headings())
        toc = [(lv, t, a) for lv, t, a in self.headings() if lv in (2, 3)]
        for b in self.blocks:
            if b[0] == "h":
                lv, text, anchor = next(heads)
                if lv > 1 and toc:
                    out.append("**Contents**\n\n" + "\n".join(f"{'  ' * (lv3 - 2)}- [{_md_link_text(t)}](#{a})"
                                                              for lv3, t, a in toc))
                    toc = []
                if lv > 1:  # the title stays the first line
                    out.append(f"<a id=\"{anchor}\"></a>")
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
                lines[1] = "|" + "".join("---:|" if pd.api.types.is_numeric_dtype(df[c]) and df[c].dtype != bool
                                         else "---|" for c in df.columns)
                lines += ["| " + " | ".join(_cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
                out.append("\n".join(lines) + f"\n\n<sub>data: [{csv}]({csv})</sub>")
            elif b[0] == "fig":
                out.append(f"![{b[2]}]({b[1]})\n\n*{b[2]}*")
        return "\n\n".join(out) + "\n"

    def headings(self) -> list[tuple[int, str, str]]:
        """(level, text, anchor) of every heading, anchors unique within the document."""
        out, seen = [], {}
        for b in self.blocks:
            if b[0] == "h":
                base = re.sub(r"[^a-z0-9]+", "-", b[2].lower()).strip("-") or "section"
                n = seen.get(base, 0)
                seen[base] = n + 1
                out.append((b[1], b[2], base if n == 0 else f"{base}-{n + 1}"))
        return out

    def html(self, root: Path, title: str) -> str:
        """The page: a table of contents of the level-2 and -3 headings after the title, every block below."""
        e = html.escape
        heads = iter(self.headings())
        toc = [(lv, t, a) for lv, t, a in self.headings() if lv in (2, 3)]
        out = [f"<!DOCTYPE html><html><head><meta charset='utf-8'>"
               f"<meta name='viewport' content='width=device-width, initial-scale=1'><title>{e(title)}</title>"
               f"<style>{CSS}</style></head><body>"]
        toc_done = False
        for b in self.blocks:
            if b[0] == "h":
                lv, text, anchor = next(heads)
                if lv > 1 and not toc_done and toc:
                    out.append(_toc(toc))
                    toc_done = True
                out.append(f"<h{lv} id='{anchor}'>{e(text)}</h{lv}>")
            elif b[0] == "p":
                out.append(f"<p>{_inline(b[1])}</p>")
            elif b[0] == "code":
                out.append(f"<pre>{e(b[1])}</pre>")
            elif b[0] == "ul":
                out.append("<ul>" + "".join(f"<li>{_inline(x)}</li>" for x in b[1]) + "</ul>")
            elif b[0] == "table":
                out.append(_html_table(b[1], b[2]))
            elif b[0] == "fig":
                data = base64.b64encode((root / b[1]).read_bytes()).decode("ascii")
                pdf = Path(b[1]).with_suffix(".pdf").as_posix()
                vec = f" <small>(<a href='{e(pdf)}'>PDF</a>)</small>" if (root / pdf).exists() else ""
                out.append(f"<figure><img alt='{e(b[2])}' src='data:image/png;base64,{data}'>"
                           f"<figcaption>{e(b[2])}{vec}</figcaption></figure>")
        out.append("</body></html>")
        return "\n".join(out) + "\n"


def _md_link_text(text: str) -> str:
    """``text`` as the text of a Markdown link (its brackets escaped)."""
    return re.sub(r"([\[\]\\])", r"\\\1", text)


def _toc(toc: list[tuple[int, str, str]]) -> str:
    """The table of contents: level-2 headings, their level-3 headings nested."""
    e = html.escape
    parts, open3 = ["<nav class='toc'><b>Contents</b><ul>"], False
    for i, (lv, text, anchor) in enumerate(toc):
        if lv == 3 and not open3:
            parts.append("<ul>")
            open3 = True
        elif lv == 2 and open3:
            parts.append("</ul>")
            open3 = False
        if lv == 2 and i:
            parts.append("</li>")
        parts.append(f"<li><a href='#{anchor}'>{e(text)}</a>")
        if lv == 3:
            parts.append("</li>")
    parts.append(("</ul>" if open3 else "") + "</li></ul></nav>")
    return "".join(parts)


def _html_table(df: pd.DataFrame, csv: str) -> str:
    """A table in its own scroll box: numbers right-aligned (class ``n``), long text wrapped (class ``t``)."""
    e = html.escape
    text_cols = {c for c in df.columns if df[c].dtype == object and df[c].astype(str).str.len().max() > 30}
    rows = []
    for r in df.itertuples(index=False):
        cells = []
        for c, v in zip(df.columns, r):
            cls = "n" if _is_number(v) else "t" if c in text_cols else ""
            cells.append(f"<td{f' class={cls}' if cls else ''}>{e(_cell(v)).replace(chr(92) + '|', '|')}</td>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return ("<div class='tw'><table><tr>" + "".join(f"<th>{e(str(c))}</th>" for c in df.columns) + "</tr>"
            + "".join(rows) + f"</table></div><small>data: <a href='{e(csv)}'>{e(csv)}</a></small>")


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
