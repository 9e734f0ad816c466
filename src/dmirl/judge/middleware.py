"""ASGI middleware of the judge app: a root path, and one access-log line per request.

The line is ``<UTC time> <method> <path> <status> <ms>ms``. The path is logged
without its query string (which may carry PROLIFIC_PID and such) and with every
token redacted: ``/join/<token>`` becomes ``/join/***``, so the log can be shared
without sharing anyone's link.
"""

from __future__ import annotations

import logging
import re
import sys
import time

__all__ = ["AccessLog", "RootPath", "access_logger", "redact_path"]

_TOKEN_PATH = re.compile(r"^(/(?:join|open|s)/)[^/]+")


def redact_path(path: str) -> str:
    """``path`` with the token of an invitation or study link replaced by ``***``."""
    return _TOKEN_PATH.sub(r"\1***", path)


def access_logger(target) -> logging.Logger:
    """The access logger writing to ``target``: ``"-"`` for stderr or a file path
    (appended to; several worker processes may share it, one line per write)."""
    logger = logging.getLogger(f"dmirl.judge.access.{target}")
    if not logger.handlers:
        handler = (logging.StreamHandler(sys.stderr) if target == "-"
                   else logging.FileHandler(target, encoding="utf-8"))
        handler.setFormatter(logging.Formatter("%(message)s"))
        logger.addHandler(handler)
        logger.setLevel(logging.INFO)
        logger.propagate = False
    return logger


class AccessLog:
    """Log method, redacted path, status and milliseconds of every HTTP request."""

    def __init__(self, app, logger: logging.Logger):
        self.app, self.logger = app, logger

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        t0 = time.perf_counter()
        status = [500]

        async def send_and_note(message):
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_and_note)
        finally:
            ms = (time.perf_counter() - t0) * 1000.0
            stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
            path = scope.get("root_path", "") + redact_path(_route_path(scope))
            self.logger.info("%s %s %s %d %.1fms", stamp, scope.get("method", "?"), path,
                             status[0], ms)


class RootPath:
    """Serve the app under ``root_path`` (``/study``): the scope's ``root_path`` is set,
    so routes match with or without the prefix in the path (a proxy may strip it or
    not) and the pages build their URLs from it."""

    def __init__(self, app, root_path: str):
        self.app, self.root_path = app, root_path

    async def __call__(self, scope, receive, send):
        if scope["type"] in ("http", "websocket"):
            scope = dict(scope)
            scope["root_path"] = self.root_path
            if not scope["path"].startswith(self.root_path + "/"):
                scope["path"] = self.root_path + scope["path"]
        await self.app(scope, receive, send)


def _route_path(scope) -> str:
    path, root = scope.get("path", ""), scope.get("root_path", "")
    return path[len(root):] if root and path.startswith(root) else path
