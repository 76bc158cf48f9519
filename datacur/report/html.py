"""HTML building blocks of the report (stdlib only): one page, inline CSS, images as data URIs, and
one short inline script that makes tables sortable (the page reads the same without it).

Every function returns an HTML string with all text escaped; callers compose them.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from string import Template

CSS = """
:root { --ink: #27313d; --muted: #5f6b78; --line: #dfe3e8; --band: #f5f7f9; --blue: #3467a6;
        --green: #3d9a5b; --red: #c4473d; --amber: #d6a534; }
* { box-sizing: border-box; }
body { margin: 0; color: var(--ink); background: #eef1f4;
       font: 14px/1.5 "DejaVu Sans", "Segoe UI", Helvetica, Arial, sans-serif; }
header { background: #1f2b38; color: #fff; padding: 22px 0 18px; }
header h1 { margin: 0 0 4px; font-size: 24px; font-weight: 600; }
header p { margin: 0; color: #c9d3dd; font-size: 13px; overflow-wrap: anywhere; }
.wrap { max-width: 1180px; margin: 0 auto; padding: 0 24px; }
nav { background: #fff; border-bottom: 1px solid var(--line); padding: 8px 0; }
nav a { color: var(--blue); text-decoration: none; margin-right: 18px; font-size: 13px; white-space: nowrap; }
main { padding: 18px 0 40px; }
section { background: #fff; border: 1px solid var(--line); border-radius: 6px; padding: 6px 22px 18px;
          margin-bottom: 18px; }
h2 { font-size: 19px; margin: 14px 0 6px; border-bottom: 2px solid var(--blue); padding-bottom: 4px; }
h3 { font-size: 15px; margin: 18px 0 6px; }
p.lead, p.note { color: var(--muted); margin: 4px 0 10px; }
p.note { font-size: 13px; }
p.warn { background: var(--band); border-left: 4px solid var(--amber); padding: 6px 12px; margin: 8px 0 10px; }
.cards { display: grid; grid-template-columns: repeat(auto-fill, minmax(165px, 1fr)); gap: 10px; margin: 12px 0; }
.card { background: var(--band); border-radius: 5px; padding: 8px 12px; border-left: 4px solid var(--blue); }
.card.good { border-left-color: var(--green); } .card.bad { border-left-color: var(--red); }
.card.warn { border-left-color: var(--amber); }
.card .value { font-size: 21px; font-weight: 600; font-variant-numeric: tabular-nums; }
.card .label { font-size: 12px; color: var(--muted); }
.grid { display: grid; grid-template-columns: 1fr 1fr; gap: 18px; align-items: start; }
figure { margin: 10px 0; }
figure img { display: block; width: 100%; height: auto; }
figcaption { font-size: 12.5px; color: var(--muted); margin-top: 2px; }
table { border-collapse: collapse; width: auto; max-width: 100%; margin: 8px 0 12px; font-size: 13px; }
table.wide { width: 100%; }
th, td { padding: 4px 14px 4px 8px; border-bottom: 1px solid var(--line); text-align: left; vertical-align: top; }
th { background: var(--band); font-weight: 600; white-space: nowrap; }
tbody tr:nth-child(even) td { background: #fafbfc; }
td.num, th.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
code { font: 12px "DejaVu Sans Mono", monospace; white-space: nowrap; }
code.path { white-space: normal; overflow-wrap: anywhere; }
table.facts th { background: none; color: var(--muted); font-weight: normal; }
.scroll { max-height: 420px; overflow: auto; border: 1px solid var(--line); }
.scroll table { margin: 0; }
table.sortable th button { font: inherit; color: inherit; background: none; border: 0; padding: 0;
                           cursor: pointer; text-align: inherit; white-space: nowrap; }
table.sortable th button::after { content: " \\2195"; color: var(--muted); font-size: 11px; }
table.sortable th[aria-sort=ascending] button::after { content: " \\25B2"; color: var(--blue); }
table.sortable th[aria-sort=descending] button::after { content: " \\25BC"; color: var(--blue); }
tfoot td { border-top: 2px solid var(--line); font-weight: 600; }
td.spark { padding-top: 2px; padding-bottom: 0; }
td.spark svg { display: block; }
table.matrix th, table.matrix td { padding: 3px 6px; font-size: 12px; }
table.matrix thead th { white-space: normal; max-width: 80px; vertical-align: bottom; }
table.matrix td { text-align: right; font-variant-numeric: tabular-nums; min-width: 48px; }
.legend { font-size: 12.5px; color: var(--muted); }
.swatch { display: inline-block; width: 22px; height: 4px; vertical-align: middle; margin: 0 4px 0 10px; }
footer { color: var(--muted); font-size: 12px; text-align: center; padding: 0 0 24px; }
@media (max-width: 900px) { .grid { grid-template-columns: 1fr; } }
@media print { body { background: #fff; } nav { display: none; }
               .scroll { max-height: none; overflow: visible; border: none; }
               figure, tr { break-inside: avoid; } section { border: none; } }
"""

PAGE = Template("""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="datacur">
<title>$title</title>
<style>$css</style>
</head>
<body>
<header><div class="wrap"><h1>$title</h1><p>$subtitle</p></div></header>
<nav><div class="wrap">$nav</div></nav>
<main><div class="wrap">
$sections
</div></main>
<footer>$footer</footer>
<script>$script</script>
</body>
</html>
""")


#: Click a header of a `table.sortable` to sort its body by that column (again: the other way).
#: A cell sorts by its `data-sort` attribute, else by its text read as a number when it starts with
#: one ("1,234", "12.5%", "3.1×"), else as text; empty and "–" cells go last either way. Without
#: script the headers stay plain text and the rows keep the order they were written in.
SORT_SCRIPT = r"""
document.querySelectorAll("table.sortable").forEach((table) => {
  const header = table.tHead.rows[0], body = table.tBodies[0];
  const key = (row, column) => {
    const cell = row.cells[column], text = (cell.dataset.sort ?? cell.textContent).trim();
    const number = parseFloat(text.replace(/[,%\u00d7\s]/g, "").replace("\u2212", "-"));
    return text === "" || text === "\u2013" ? null : Number.isNaN(number) ? text.toLowerCase() : number;
  };
  [...header.cells].forEach((th, column) => {
    const button = document.createElement("button");
    button.type = "button";
    button.append(...th.childNodes);
    th.append(button);
    button.addEventListener("click", () => {
      const order = th.getAttribute("aria-sort") === "ascending" ? -1 : 1;
      for (const cell of header.cells) cell.removeAttribute("aria-sort");
      th.setAttribute("aria-sort", order > 0 ? "ascending" : "descending");
      const rows = [...body.rows].map((row, index) => [key(row, column), index, row]);
      rows.sort(([a, i], [b, j]) => {
        if (a === null || b === null) return a === b ? i - j : a === null ? 1 : -1;
        if (typeof a !== typeof b) return (typeof a === "number" ? -1 : 1) * order;
        return (a < b ? -1 : a > b ? 1 : i - j) * order;
      });
      body.append(...rows.map(([, , row]) => row));
    });
  });
});
"""


@dataclass(frozen=True)
class Section:
    """One section of the page: an anchor id, a heading and its HTML body."""

    id: str
    title: str
    body: str


def esc(text: object) -> str:
    return html.escape(str(text), quote=True)


def page(title: str, subtitle: str, sections: Sequence[Section], footer: str) -> str:
    """The whole document: header, a table of contents, the sections, a footer."""
    nav = "".join(f'<a href="#{esc(s.id)}">{esc(s.title)}</a>' for s in sections)
    body = "\n".join(
        f'<section id="{esc(s.id)}">\n<h2>{esc(s.title)}</h2>\n{s.body}\n</section>' for s in sections
    )
    return PAGE.substitute(
        title=esc(title),
        subtitle=esc(subtitle),
        css=CSS,
        nav=nav,
        sections=body,
        footer=esc(footer),
        script=SORT_SCRIPT,
    )


def figure(svg: bytes, caption: str, alt: str | None = None) -> str:
    """An SVG image as a base64 data URI, with a caption."""
    data = base64.b64encode(svg).decode("ascii")
    return (
        f'<figure><img alt="{esc(alt or caption)}" src="data:image/svg+xml;base64,{data}">'
        f"<figcaption>{esc(caption)}</figcaption></figure>"
    )


def grid(*cells: str) -> str:
    """Cells side by side (two columns; one column on narrow screens)."""
    return '<div class="grid">' + "".join(f"<div>{c}</div>" for c in cells) + "</div>"


def cards(items: Iterable[tuple[str, str] | tuple[str, str, str]]) -> str:
    """Headline numbers: (value, label[, tone]) with tone one of good / bad / warn."""
    parts = []
    for item in items:
        value, label, tone = (*item, "")[:3]
        parts.append(
            f'<div class="card {esc(tone)}"><div class="value">{esc(value)}</div><div class="label">{esc(label)}</div></div>'
        )
    return '<div class="cards">' + "".join(parts) + "</div>"


def table(
    headers: Sequence[str],
    rows: Iterable[Sequence[object]],
    numeric: Sequence[bool] | None = None,
    scroll: bool = False,
    wide: bool = False,
    sortable: bool = True,
    footer: Sequence[object] | None = None,
) -> str:
    """A table; cells are escaped unless wrapped in `Raw`; `numeric` columns are right-aligned.

    `sortable` tables get clickable headers from SORT_SCRIPT; a `footer` row (e.g. the totals)
    stays below the body when it is sorted.
    """
    numeric = list(numeric or [False] * len(headers))
    head = "".join(
        f'<th class="num">{esc(h)}</th>' if n else f"<th>{esc(h)}</th>"
        for h, n in zip(headers, numeric, strict=True)
    )
    body = [_row(row, numeric) for row in rows]
    classes = " ".join(name for name, on in (("wide", wide or scroll), ("sortable", sortable)) if on)
    css = f' class="{classes}"' if classes else ""
    foot = f"<tfoot>{_row(footer, numeric)}</tfoot>" if footer is not None else ""
    markup = f"<table{css}><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody>{foot}</table>"
    return f'<div class="scroll">{markup}</div>' if scroll else markup


def _row(row: Sequence[object], numeric: Sequence[bool]) -> str:
    cells = "".join(_td(c, n) for c, n in zip(row, numeric, strict=True))
    return f"<tr>{cells}</tr>"


def _td(value: object, numeric: bool) -> str:
    classes = " ".join(c for c, on in (("num", numeric), ("spark", isinstance(value, Sparkline))) if on)
    css = f' class="{classes}"' if classes else ""
    sort = f' data-sort="{esc(value.key)}"' if isinstance(value, Sortable) else ""
    return f"<td{css}{sort}>{_cell(value)}</td>"


def facts(items: Iterable[tuple[str, object]]) -> str:
    """A two-column table of named values (name in the first column, no header row)."""
    rows = "".join(f"<tr><th>{esc(name)}</th><td>{_cell(value)}</td></tr>" for name, value in items)
    return f'<table class="facts"><tbody>{rows}</tbody></table>'


class Raw(str):
    """Trusted HTML that `table` inserts as is."""


class Sparkline(Raw):
    """An inline SVG chart in a table cell."""


class Sortable(str):
    """Cell text that sorts by `key` (e.g. a range "0 – 20" by its low end)."""

    key: str

    def __new__(cls, text: str, key: object) -> Sortable:
        made = super().__new__(cls, text)
        made.key = str(key)
        return made


def sparkline(
    heights: Sequence[float], label: str, width: int = 120, height: int = 22, color: str = "#3467a6"
) -> Sparkline:
    """A small bar chart (one bar per value, scaled to the largest) as inline SVG with a title."""
    top = max([float(h) for h in heights] + [0.0])
    step = width / max(len(heights), 1)
    bars = "".join(
        f'<rect x="{i * step:.1f}" y="{height - max(h / top * height, 0.8 if h > 0 else 0):.1f}" '
        f'width="{max(step - 1, 0.8):.1f}" height="{max(h / top * height, 0.8 if h > 0 else 0):.1f}"/>'
        for i, h in enumerate(heights)
        if h > 0 and top > 0
    )
    return Sparkline(
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'viewBox="0 0 {width} {height}" role="img" aria-label="{esc(label)}"><title>{esc(label)}</title>'
        f'<rect x="0" y="{height - 0.5}" width="{width}" height="0.5" fill="#dfe3e8"/>'
        f'<g fill="{esc(color)}">{bars}</g></svg>'
    )


def _cell(value: object) -> str:
    return value if isinstance(value, Raw) else esc("" if value is None else value)


def code(text: object, path: bool = False) -> Raw:
    """Monospace text; `path` lets long paths wrap anywhere, other code never wraps."""
    css = ' class="path"' if path else ""
    return Raw(f"<code{css}>{esc(text)}</code>")


def lines(items: Iterable[Raw | str]) -> Raw:
    """Cell content: one item per line."""
    return Raw("<br>".join(_cell(item) for item in items))


def paragraph(text: str, kind: str = "lead") -> str:
    return f'<p class="{esc(kind)}">{esc(text)}</p>'


def heading(text: str) -> str:
    return f"<h3>{esc(text)}</h3>"


# --- number formatting --------------------------------------------------------------------------


def count(value: int | float | None) -> str:
    return "–" if value is None else f"{value:,.0f}"


def share(value: float | None, digits: int = 1) -> str:
    return "–" if value is None else f"{value:.{digits}%}"


def size(value: int | None) -> str:
    if value is None:
        return "unknown"
    scaled: float = value
    for unit in ("B", "KB", "MB", "GB", "TB"):
        if scaled < 1000 or unit == "TB":
            return f"{scaled:,.0f} {unit}" if unit == "B" else f"{scaled:,.1f} {unit}"
        scaled /= 1000
    return ""
