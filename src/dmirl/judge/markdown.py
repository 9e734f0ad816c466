"""A small, safe Markdown renderer for a study's instructions.

Everything is escaped first, so raw HTML in the text is shown as text, never run.
Supported: ``#``-``###`` headings, paragraphs (blank-line separated), ``-``/``*``
and ``1.`` lists, ``**strong**``, ``*emphasis*`` / ``_emphasis_``, ```code```,
and ``[text](url)`` links whose URL starts with ``http://`` or ``https://`` (any
other link is shown as its text). Links open in a new tab without a referrer.
"""

from __future__ import annotations

import html
import re

__all__ = ["render_markdown"]

_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
_BULLET = re.compile(r"^\s*[-*+]\s+(.*)$")
_NUMBER = re.compile(r"^\s*\d{1,3}[.)]\s+(.*)$")
_CODE = re.compile(r"`([^`]+)`")
_LINK = re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)")
_STRONG = re.compile(r"\*\*(?=\S)(.+?)(?<=\S)\*\*")
_EM = re.compile(r"(?<![\w*])[*_](?=\S)(.+?)(?<=\S)[*_](?![\w*])")


def _inline(text: str) -> str:
    """One line's inline markup, on its escaped text."""
    s = html.escape(text.replace("\x00", ""), quote=True)
    kept = []

    def keep(done: str) -> str:  # finished markup: nothing later looks inside it
        kept.append(done)
        return f"\x00{len(kept) - 1}\x00"

    s = _CODE.sub(lambda m: keep(f"<code>{m.group(1)}</code>"), s)

    def link(m):  # the URL is kept whole: no emphasis inside it
        label, url = _emphasis(m.group(1)), m.group(2)
        if not re.match(r"^https?://\S+$", html.unescape(url), re.IGNORECASE):
            return label
        return keep(f'<a href="{url}" target="_blank" rel="noopener noreferrer">{label}</a>')

    s = _emphasis(_LINK.sub(link, s))
    return re.sub("\x00(\\d+)\x00", lambda m: kept[int(m.group(1))], s)


def _emphasis(s: str) -> str:
    return _EM.sub(r"<em>\1</em>", _STRONG.sub(r"<strong>\1</strong>", s))


def render_markdown(text: str) -> str:
    """HTML for ``text`` (see the module docstring for what is supported)."""
    out: list[str] = []
    para: list[str] = []
    items: list[str] = []
    kind: str | None = None

    def flush():
        nonlocal para, items, kind
        if para:
            out.append("<p>" + " ".join(_inline(x) for x in para) + "</p>")
            para = []
        if items:
            out.append(f"<{kind}>" + "".join(f"<li>{_inline(x)}</li>" for x in items)
                       + f"</{kind}>")
            items, kind = [], None

    for raw in str(text).replace("\r\n", "\n").split("\n"):
        line = raw.rstrip()
        if not line.strip():
            flush()
            continue
        h = _HEADING.match(line)
        b = _BULLET.match(line)
        n = None if b else _NUMBER.match(line)
        if h:
            flush()
            level = min(len(h.group(1)) + 1, 6)  # the page's own title is the h1
            out.append(f"<h{level}>{_inline(h.group(2))}</h{level}>")
        elif bn := b or n:
            want = "ul" if b else "ol"
            if para or (items and kind != want):
                flush()
            kind = want
            items.append(bn.group(1))
        elif items and raw[:1] in (" ", "\t"):
            items[-1] += " " + line.strip()  # a list item's continuation line
        else:
            if items:
                flush()
            para.append(line.strip())
    flush()
    return "\n".join(out)
