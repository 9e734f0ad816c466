"""The absolute links the judge app makes (invitations, the admin link, the open study
link): all of them start with the study's public base URL, never with a request's
``Host`` header, which any client can set (docs/design.md, "The judge app").
"""

from __future__ import annotations

from urllib.parse import urlsplit

__all__ = ["absolute", "check_base_url", "check_root_path"]


def check_base_url(base_url: str) -> str:
    """``base_url`` without its trailing slash, or ValueError naming ``--base-url``.

    It must be ``http://`` or ``https://`` with a host, and carry no query or fragment
    (a path such as ``https://example.org/study`` is kept: the app's root path).
    """
    text = str(base_url).strip()
    parts = urlsplit(text)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise ValueError(f"--base-url: expected http://host[:port][/prefix] or https://..., "
                         f"got {base_url!r}")
    if parts.query or parts.fragment:
        raise ValueError(f"--base-url: {base_url!r} must not have a query or a fragment")
    return text.rstrip("/")


def check_root_path(root_path: str | None) -> str:
    """``--root-path`` as ``""`` or ``/prefix`` (one leading slash, none trailing)."""
    if not root_path:
        return ""
    text = "/" + str(root_path).strip().strip("/")
    if text == "/":
        return ""
    if any(c in text for c in "?#\\ ") or "//" in text:
        raise ValueError(f"--root-path: expected a path such as /study, got {root_path!r}")
    return text


def absolute(base_url: str, path: str) -> str:
    """The absolute link of the app's ``path`` (``/join/TOKEN``) under ``base_url``.

    >>> absolute("https://example.org/study/", "/join/abc")
    'https://example.org/study/join/abc'
    """
    return check_base_url(base_url) + "/" + str(path).lstrip("/")
