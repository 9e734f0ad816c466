"""The study's secrets: invitation, session and admin tokens are random URL-safe strings,
and only their SHA-256 digests are stored."""

from __future__ import annotations

import hashlib
import secrets

__all__ = ["hash_token", "new_token"]


def hash_token(token: str) -> str:
    """SHA-256 hex digest of a token (only digests are stored)."""
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def new_token(nbytes: int = 24) -> str:
    """A fresh random token of ``nbytes`` bytes, URL-safe base64."""
    return secrets.token_urlsafe(nbytes)
