"""The report's markdown subset as a standalone HTML page, every PNG inlined (base64).

It knows what :mod:`abshape.experiments.report` writes: headings, paragraphs, bullet lists (with
indented continuation lines), pipe tables, images on a line of their own, ``**bold**``,
``*emphasis*`` and ``code``.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

_INLINE = [
    (re.compile(r"\*\*(.+?)\*\*"), r"<strong>\1</strong>"),
    (re.compile(r"`([^`]+)`"), r"<code>\1</code>"),
    (re.compile(r"(?<![\w*])\*([^*\s][^*]*?)\*(?![\w*])"), r"<em>\1</em>"),
]


def _inline(text: str) -> str:
    out = html.escape(text, quote=False)
    for pat, rep in _INLINE:
        out = pat.sub(rep, out)
    return out


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def markdown_to_html(md: str, base: Path, title: str = "abshape report") -> str:
    r"""Convert the report's markdown subset to a standalone HTML page, PNGs inlined (base64).

    Example:
        >>> md = "# T\n\n| a | b |\n|---|---|\n| **1** | `x` |\n"
        >>> page = markdown_to_html(md, Path("."))
        >>> "<h1>T</h1>" in page, "<td><strong>1</strong></td><td><code>x</code></td>" in page
        (True, True)
    """
    body: list[str] = []
    lines = md.splitlines()
    i = 0
    para: list[str] = []

    def flush() -> None:
        if para:
            body.append(f"<p>{_inline(' '.join(para))}</p>")
            para.clear()

    while i < len(lines):
        line = lines[i]
        img = re.fullmatch(r"!\[(.*?)\]\((.+?)\)", line.strip())
        if not line.strip():
            flush()
        elif line.startswith("#"):
            flush()
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{_inline(line[level:].strip())}</h{level}>")
        elif img:
            flush()
            path = base / img.group(2)
            if path.exists() and path.suffix == ".png":
                data = base64.b64encode(path.read_bytes()).decode()
                body.append(f'<p><img alt="{html.escape(img.group(1))}" '
                            f'src="data:image/png;base64,{data}"></p>')
            else:
                body.append(f"<p>[missing image {html.escape(img.group(2))}]</p>")
        elif line.lstrip().startswith("|"):
            flush()
            rows = []
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                rows.append(lines[i])
                i += 1
            head = _cells(rows[0])
            body.append("<table><thead><tr>" + "".join(f"<th>{_inline(c)}</th>" for c in head)
                        + "</tr></thead><tbody>")
            for r in rows[2:]:
                body.append("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in _cells(r))
                            + "</tr>")
            body.append("</tbody></table>")
            continue
        elif line.startswith("- "):
            flush()
            items = []
            while i < len(lines) and lines[i].startswith("- "):
                item = [lines[i][2:].strip()]
                i += 1
                while i < len(lines) and lines[i].startswith("  ") and lines[i].strip():
                    item.append(lines[i].strip())
                    i += 1
                items.append(" ".join(item))
            body.append("<ul>" + "".join(f"<li>{_inline(t)}</li>" for t in items) + "</ul>")
            continue
        else:
            para.append(line.strip())
        i += 1
    flush()
    style = ("body{font-family:sans-serif;max-width:1150px;margin:2em auto;line-height:1.45}"
             "table{border-collapse:collapse;margin:1em 0;font-size:0.9em}"
             "td,th{border:1px solid #bbb;padding:4px 8px;vertical-align:top}"
             "th{background:#eee}img{max-width:100%}code{background:#f4f4f4;padding:0 3px}")
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(title)}"
            f"</title><style>{style}</style></head><body>\n" + "\n".join(body)
            + "\n</body></html>\n")
