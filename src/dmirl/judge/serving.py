"""How ``dmirl judge serve`` runs the app: its options, checked once, and the app
factory every worker process calls.

With ``--workers N`` uvicorn starts N processes that each import
:func:`app_from_env` and build their own app from the options the parent put in
the environment (:data:`OPTIONS_ENV`, JSON). Nothing the processes share lives in
memory: study state, calibration mode and the latest refit are in the database
(``dmirl_state``: :mod:`dmirl.judge._lifecycle`, :class:`dmirl.judge.results.Refitter`),
so any worker answers like any other (docs/design.md, "The judge app").
"""

from __future__ import annotations

import importlib
import ipaddress
import json
import os
from dataclasses import asdict, dataclass

from .links import check_base_url, check_root_path

__all__ = ["OPTIONS_ENV", "ServeOptions", "app_from_env", "is_loopback", "load_strategy"]

#: The environment variable carrying :class:`ServeOptions` to the worker processes.
OPTIONS_ENV = "DMIRL_JUDGE_SERVE_OPTIONS"


def is_loopback(host: str) -> bool:
    """Whether ``host`` is reachable only from this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def load_strategy(spec: str):
    """The assignment strategy of ``--strategy``: None for ``random``, else the object
    (an instance of a class) at ``module:attribute`` with ``select(pool, scored, model,
    b, rng)``."""
    if spec == "random":
        return None
    mod, _, attr = spec.partition(":")
    if not attr:
        raise ValueError(f"--strategy: expected random or module:attribute, got {spec!r}")
    try:
        obj = getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"--strategy: cannot load {spec!r}: {exc}") from None
    if isinstance(obj, type):
        obj = obj()
    if not callable(getattr(obj, "select", None)):
        raise ValueError(f"--strategy: {spec!r} has no select(pool, scored, model, b, rng)")
    return obj


@dataclass(frozen=True)
class ServeOptions:
    """What ``serve`` passes to every worker's :func:`~dmirl.judge.app.create_app`.

    ``base_url`` is the study's public URL: given, or ``http://host:port`` plus
    the root path when not (the only case where links follow serve's port).
    """

    db: str
    host: str = "127.0.0.1"
    port: int = 8000
    strategy: str = "random"
    seed: int | None = None
    secure_cookies: bool = False
    insecure_http: bool = False
    base_url: str | None = None
    root_path: str = ""
    access_log: str | None = "-"
    session_ttl: float = 86400.0
    workers: int = 1
    loop: str | None = None

    def checked(self) -> ServeOptions:
        """The options with the root path and base URL normalised; ValueError naming the
        option for a bad one, and for a non-loopback host without ``--secure-cookies``
        or ``--insecure-http``."""
        root = check_root_path(self.root_path)
        base = (check_base_url(self.base_url) if self.base_url
                else f"http://{_host_in_url(self.host)}:{self.port}{root}")
        if self.workers < 1:
            raise ValueError(f"--workers: expected at least 1, got {self.workers}")
        if self.session_ttl <= 0:
            raise ValueError(f"--session-ttl: expected seconds > 0, got {self.session_ttl:g}")
        if not is_loopback(self.host) and not (self.secure_cookies or self.insecure_http):
            raise ValueError(
                f"--host {self.host}: other machines can reach the app, so its session "
                "cookies must be Secure: serve it behind HTTPS with --secure-cookies (see "
                "docs/judge.md, Deployment), or say --insecure-http to serve plain HTTP "
                "on a network you trust")
        load_strategy(self.strategy)
        loop = None
        if self.loop:
            from .loop import parse_loop

            loop = parse_loop(self.loop).to_text()
        return ServeOptions(**{**asdict(self), "root_path": root, "base_url": base,
                               "loop": loop})

    def to_env(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_env(cls, text: str) -> ServeOptions:
        return cls(**json.loads(text))


def _host_in_url(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def build_app(opts: ServeOptions):
    """The app of one worker process."""
    from .app import create_app
    from .storage import Storage

    return create_app(Storage(opts.db), strategy=load_strategy(opts.strategy), rng=opts.seed,
                      secure_cookies=opts.secure_cookies, base_url=opts.base_url,
                      root_path=opts.root_path, access_log=opts.access_log,
                      session_ttl=opts.session_ttl, loop=opts.loop)


def app_from_env():
    """The app factory uvicorn's worker processes call (``--workers``)."""
    text = os.environ.get(OPTIONS_ENV)
    if not text:
        raise RuntimeError(f"{OPTIONS_ENV} is not set: start the app with dmirl judge serve")
    return build_app(ServeOptions.from_env(text))
