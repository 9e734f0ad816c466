"""Absolute links of the judge app: ``--base-url`` is their only source."""

from __future__ import annotations

__all__ = ["absolute"]


def absolute(base_url: str, path: str) -> str:
    """``base_url`` joined with an app path (``/join/...``): one slash between them."""
    return str(base_url).rstrip("/") + "/" + str(path).lstrip("/")
