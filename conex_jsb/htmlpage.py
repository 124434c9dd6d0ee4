"""Self-contained HTML pages for the reports (validation, clearance): one style, figures embedded as PNG data
URIs so a page is one file a reviewer can mail or archive, and Markdown rendered by markdown-it (CommonMark with
tables) for the reports whose text is written once as Markdown."""

from __future__ import annotations

import base64
import html

CSS = ("body{font-family:sans-serif;max-width:1300px;margin:1em auto;padding:0 1em;color:#222}"
       "p.verdict{font-size:1.15em;background:#eef3fb;border-left:5px solid #2a5db0;padding:.6em .8em}"
       "table{border-collapse:collapse;margin:.4em 0 1em}td,th{border:1px solid #bbb;padding:2px 6px;"
       "font-size:.9em;text-align:right}td:first-child,th:first-child{text-align:left}th{background:#f0f0f0}"
       "td.text{text-align:left}.grid{display:flex;flex-wrap:wrap;gap:6px}img{max-width:100%}"
       "h2{border-bottom:1px solid #ccc;margin-top:1.6em}.note{color:#555;font-size:.9em}")


def esc(s) -> str:
    return html.escape(str(s))


def png_src(png: bytes) -> str:
    """A PNG as a data URI, for ``<img src=...>``."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def png_img(png: bytes, alt: str) -> str:
    return f"<img alt='{esc(alt)}' src='{png_src(png)}'/>"


def page(title: str, body_html: str) -> str:
    """The whole document: ``body_html`` is HTML already (escaped where it holds text)."""
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{esc(title)}</title><style>{CSS}</style>"
            f"</head><body>{body_html}</body></html>")


def markdown_html(text: str) -> str:
    """Markdown (CommonMark with GitHub tables) as HTML, by markdown-it; raw HTML in the text is escaped."""
    from markdown_it import MarkdownIt     # rich's own Markdown parser: imported only by the reports that render
    return MarkdownIt("commonmark", {"html": False}).enable("table").render(text)
