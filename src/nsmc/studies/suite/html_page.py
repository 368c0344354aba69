"""leaderboard.html: the suite's leaderboard as one static, self-contained page.

The page is the leaderboard (``leaderboard.md``, the same text and tables) with every
table sortable (click a column heading; again to reverse) and each arm's figures
embedded as base64 PNG next to its tables. Everything is inline (CSS, a short script,
the images): the page loads nothing at view time and opens from a file or a mail
attachment the same way.
"""

from __future__ import annotations

import base64
import html
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ... import __version__
from .report import leaderboard_markdown

#: the arm figures embedded (the others stay in figures/), in this order
EMBEDDED = ("suite_pareto.png", "suite_heatmap.png", "suite_box.png", "suite_learning.png")

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:0;color:#222;
  line-height:1.4}
main{max-width:1400px;margin:0 auto;padding:1em 2em}
nav{position:sticky;top:0;background:#f4f6f8;border-bottom:1px solid #ccd;
  padding:.4em 2em;font-size:.9em;z-index:2}
nav a{margin-right:1em}
h1{font-size:1.6em}h2{margin-top:1.8em;border-bottom:1px solid #ccd}
h3{margin-top:1.4em;font-size:1.05em}
table{border-collapse:collapse;font-size:.85em;margin:.5em 0}
th,td{border:1px solid #ccd;padding:.2em .5em}
th{background:#eef1f5;cursor:pointer;user-select:none;position:relative}
th:hover{background:#dde3ea}
th.asc::after{content:" \\25B2";font-size:.7em}th.desc::after{content:" \\25BC";
  font-size:.7em}
td.num{text-align:right;font-variant-numeric:tabular-nums}
tr:nth-child(even) td{background:#fafbfc}
tr.nsmc td{background:#fff7d6}
code{background:#f0f0f0;padding:0 .2em;border-radius:3px}
img{max-width:100%;border:1px solid #ddd;margin:.4em 0}
figure{margin:.6em 0}figcaption{font-size:.85em;color:#555}
"""

_JS = """
(function(){
  function key(td){
    var v=td.getAttribute('data-v');
    if(v===null){return {n:false,s:td.textContent.trim().toLowerCase()};}
    return {n:true,x:parseFloat(v)};
  }
  function sortBy(table,col,th){
    var body=table.tBodies[0];
    var rows=Array.prototype.slice.call(body.rows);
    var asc=!th.classList.contains('asc');
    var heads=table.tHead.rows[0].cells;
    for(var i=0;i<heads.length;i++){heads[i].classList.remove('asc','desc');}
    th.classList.add(asc?'asc':'desc');
    rows.sort(function(a,b){
      var ka=key(a.cells[col]),kb=key(b.cells[col]),r;
      if(ka.n&&kb.n){
        var x=ka.x,y=kb.x;
        if(isNaN(x)&&isNaN(y)){r=0;}else if(isNaN(x)){return 1;}else if(isNaN(y)){return -1;}
        else{r=x<y?-1:(x>y?1:0);}
      }else if(ka.n!==kb.n){r=ka.n?-1:1;}
      else{r=ka.s<kb.s?-1:(ka.s>kb.s?1:0);}
      return asc?r:-r;
    });
    for(var j=0;j<rows.length;j++){body.appendChild(rows[j]);}
  }
  var tables=document.querySelectorAll('table.sortable');
  for(var t=0;t<tables.length;t++){
    (function(table){
      var heads=table.tHead.rows[0].cells;
      for(var c=0;c<heads.length;c++){
        (function(col){
          heads[col].addEventListener('click',function(){sortBy(table,col,heads[col]);});
        })(c);
      }
    })(tables[t]);
  }
  document.body.setAttribute('data-ready','1');
})();
"""

_NUMBER = re.compile(r"^[\[(]?\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)")


def sort_value(text: str) -> float | None:
    """The number a table cell sorts by: its first number ("[lo, hi]" by lo, "3/10" by
    3, "4.5 %" by 4.5), inf for "diverged", NaN for "-" (last); None for text."""
    t = text.strip().strip("*").strip()
    if t in ("-", ""):
        return math.nan
    if t.startswith("diverged"):
        return math.inf
    m = _NUMBER.match(t)
    if m is None:
        return None
    try:
        return float(m.group(1))
    except ValueError:  # pragma: no cover - the pattern is a float
        return None


def _inline(text: str) -> str:
    """Markdown inline code and bold to HTML (escaped)."""
    parts = re.split(r"(`[^`]*`)", text)
    out = []
    for p in parts:
        if p.startswith("`") and p.endswith("`") and len(p) >= 2:
            out.append(f"<code>{html.escape(p[1:-1])}</code>")
        else:
            e = html.escape(p)
            out.append(re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", e))
    # bold around code: **`x`** leaves the stars outside the code span
    joined = "".join(out)
    return re.sub(r"\*\*(<code>.*?</code>(?:[^*<]*?))\*\*", r"<strong>\1</strong>", joined)


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _table(lines: list[str], tid: str) -> str:
    head = _cells(lines[0])
    rows = [_cells(x) for x in lines[2:]]
    out = [f'<table class="sortable" id="{tid}"><thead><tr>']
    out += [f"<th>{_inline(h)}</th>" for h in head]
    out.append("</tr></thead><tbody>")
    for r in rows:
        cls = ' class="nsmc"' if any(c.startswith("**`") for c in r[:4]) else ""
        out.append(f"<tr{cls}>")
        for c in r:
            v = sort_value(c)
            if v is None:
                out.append(f"<td>{_inline(c)}</td>")
            else:
                out.append(f'<td class="num" data-v="{v!r}">{_inline(c)}</td>')
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def _figure(path: Path, caption: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f'<figure><img alt="{html.escape(path.name)}" '
            f'src="data:image/png;base64,{data}"><figcaption>{html.escape(caption)}'
            f"</figcaption></figure>")


def markdown_to_html(md: str, figures_for: dict[str, list[str]] | None = None) -> str:
    """The leaderboard's Markdown (headings, paragraphs, lists, pipe tables, inline
    code and bold) as HTML; ``figures_for``: arm -> HTML placed after its heading."""
    figures_for = figures_for or {}
    lines = md.splitlines()
    out: list[str] = []
    i, n_table = 0, 0
    para: list[str] = []

    def flush() -> None:
        if para:
            out.append(f"<p>{_inline(' '.join(para))}</p>")
            para.clear()

    while i < len(lines):
        line = lines[i]
        if line.startswith("#"):
            flush()
            level = len(line) - len(line.lstrip("#"))
            text = line[level:].strip()
            out.append(f'<h{level} id="{_slug(text)}">{_inline(text)}</h{level}>')
            arm = text.split(":")[0] if level == 2 else None
            if arm in figures_for:
                out += figures_for[arm]
            i += 1
        elif line.startswith("|") and i + 1 < len(lines) and lines[i + 1].startswith("|-"):
            flush()
            block = []
            while i < len(lines) and lines[i].startswith("|"):
                block.append(lines[i])
                i += 1
            n_table += 1
            out.append(_table(block, f"t{n_table}"))
        elif line.startswith("- "):
            flush()
            out.append("<ul>")
            while i < len(lines) and lines[i].startswith("- "):
                out.append(f"<li>{_inline(lines[i][2:])}</li>")
                i += 1
            out.append("</ul>")
        elif not line.strip():
            flush()
            i += 1
        else:
            para.append(line.strip())
            i += 1
    flush()
    return "\n".join(out)


def leaderboard_html(plan: Any, runs: Sequence[dict[str, Any]], out: Path,
                     figures: Sequence[tuple[str, str]] = ()) -> str:
    """The whole leaderboard.html (the figures read from ``out``)."""
    md = leaderboard_markdown(plan, runs)  # without the list of figure files
    drawn = dict(figures)
    figures_for: dict[str, list[str]] = {}
    for arm in plan.arms:
        figs = []
        for name in EMBEDDED:
            rel = f"figures/{arm}_{name}"
            if rel in drawn and (out / rel).is_file():
                figs.append(_figure(out / rel, drawn[rel]))
        figures_for[arm] = figs
    body = markdown_to_html(md, figures_for)
    nav = ['<a href="#top">top</a>']
    for arm, info in plan.arms.items():
        anchor = _slug(f"{arm}: {info['title']}")
        nav.append(f'<a href="#{anchor}">{html.escape(arm)}</a>')
    title = f"nsmc suite leaderboard (nsmc {__version__}, {plan.mode.name} mode)"
    return ("<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title>"
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            '<link rel="icon" href="data:,">'
            f"<style>{_CSS}</style></head>\n<body id=\"top\"><nav>{' '.join(nav)}</nav>"
            f"<main>\n{body}\n</main><script>{_JS}</script></body></html>\n")
