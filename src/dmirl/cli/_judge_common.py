"""What the ``dmirl judge`` commands share: the ``--db`` option, the extra's check,
judge names and links, a new study database, the protocol options."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

_DEFAULT_BASE = "http://127.0.0.1:8000"
#: The environment variable ``--db`` defaults to (keeps a password off the command line).
DB_ENV = "DMIRL_JUDGE_DB"


def _db_option(parser, help="the study (SQLite file or SQLAlchemy URL)") -> None:
    parser.add_argument("--db", default=None,
                        help=f"{help}; default: the {DB_ENV} environment variable")


def _db(args) -> str:
    """``--db``, or the :data:`DB_ENV` environment variable."""
    db = args.db or os.environ.get(DB_ENV)
    if not db:
        raise ValueError(f"--db: give the study database (an SQLite file or an SQLAlchemy "
                         f"URL), or set {DB_ENV}")
    return db


def _need_extra():
    try:
        import fastapi  # noqa: F401
        import jinja2  # noqa: F401
        import sqlalchemy  # noqa: F401
        import uvicorn  # noqa: F401
    except ImportError as exc:
        raise ValueError(f"the judge app needs the judge extra ({exc.name} is missing): "
                         "pip install 'dmirl[judge]'") from None


def _names(text, n, start=1):
    if text:
        names = [x.strip() for x in text.split(",")]
        if any(not x for x in names):
            raise ValueError("--names: empty name in the list")
        return names
    return [f"judge-{start + j}" for j in range(n)]


def _print_links(storage, names, base, admin=True):
    base = base.rstrip("/")
    for name in names:
        jid, token = storage.add_judge(name)
        print(f"  judge {jid} ({name}): {base}/join/{token}")
    if admin:
        print(f"  admin: {base}/join/{storage.add_admin()}")


def _open_new(db):
    from ..judge.storage import Storage, database_url

    url = database_url(db)
    if url.startswith("sqlite"):
        path = Path(url.split("sqlite:///", 1)[1])
        if path.exists():
            raise ValueError(f"--db: {path} already exists (a study is made once; use "
                             "dmirl judge import / invite to add to it)")
    return Storage(db, create=True)


def _protocol(args, scale) -> tuple[dict, str | None]:
    """The study protocol's config keys from init's options, and the open link's token."""
    from ..judge.protocol import check_http_url, parse_qualify
    from ..judge.storage import hash_token, new_token

    for opt, v in (("--anchors", args.anchors), ("--practice", args.practice)):
        if v < 0 or v > 50:
            raise ValueError(f"{opt}: expected 0 to 50 walks, got {v}")
    out: dict[str, Any] = {"anchors": int(args.anchors), "practice": int(args.practice), "gold_block":
           bool(args.gold_block)}
    if args.instructions is not None:
        if not args.instructions.exists():
            raise FileNotFoundError(f"--instructions: {args.instructions}: no such file")
        out["instructions_md"] = args.instructions.read_text(encoding="utf-8")
    if args.qualify:
        if not args.practice:
            raise ValueError("--qualify: needs --practice N (the answers it judges)")
        tol, m = parse_qualify(args.qualify)
        if m > args.practice:
            raise ValueError(f"--qualify: M={m} is more than the {args.practice} practice walks")
        out["qualify_tol"], out["qualify_min"] = tol, m
    if args.gold_tolerance is not None:
        if args.gold_tolerance < 0:
            raise ValueError("--gold-tolerance: must be >= 0")
        out["gold_tolerance"] = float(args.gold_tolerance)
    if args.gold_max_miss is not None:
        if args.gold_max_miss < 0:
            raise ValueError("--gold-max-miss: must be >= 0")
        out["gold_max_miss"] = int(args.gold_max_miss)
    if args.gold_block and args.gold_max_miss is None:
        raise ValueError("--gold-block: needs --gold-max-miss (who is flagged)")
    if args.max_cant_judge is not None:
        if args.max_cant_judge < 0:
            raise ValueError("--max-cant-judge: must be >= 0")
        out["max_cant_judge"] = int(args.max_cant_judge)
    if args.completion_url:
        out["completion_url"] = check_http_url(args.completion_url, "--completion-url")
    for key in ("fail_code", "exit_question", "full_code"):
        if getattr(args, key):
            out[key] = str(getattr(args, key))
    token = None
    if args.open_link:
        if args.max_judges is None and args.tasks_per_judge is None:
            raise ValueError("--open-link: give --max-judges N or --tasks-per-judge N (the "
                             "share of a judge is unknown otherwise)")
        token = new_token()
        out["open_link"] = hash_token(token)
    if args.max_judges is not None:
        if args.max_judges < 1:
            raise ValueError("--max-judges: must be >= 1")
        out["max_judges"] = int(args.max_judges)
    return out, token
