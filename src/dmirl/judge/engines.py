"""How the judge app reaches its database: a write engine, a read engine, and the read
connection one request keeps (SQLAlchemy Core).

A request of the app makes several small reads and at most one write
(docs/design.md, "The judge app"). Each checkout of a pooled connection costs
round trips to the server (the pre-ping; on PostgreSQL also ``BEGIN`` and
``ROLLBACK`` around a read), so:

* on PostgreSQL the read engine shares the write engine's pool in autocommit
  mode: a read is its statement alone, no transaction around it; and a pooled
  connection is pinged before use only when it sat idle for :data:`PING_AFTER`
  seconds (a connection in steady use is known to be alive; after a server
  restart the pool is invalidated on the first error, as SQLAlchemy does);
* on SQLite it is a second pool whose ``BEGIN`` takes no write lock, while the
  write engine's ``BEGIN IMMEDIATE`` makes concurrent writers queue on the lock;
* :meth:`ReadPin.pinned` keeps one read connection for the duration of a block
  (one request's work, in one thread); every :meth:`ReadPin.read` inside it
  reuses that connection and ends its own read transaction when it is done, so
  each read still sees every commit made before it, as with a fresh connection.
  On PostgreSQL a :meth:`ReadPin.write` inside the block runs its transaction on
  the same connection too (switched out of autocommit for it), so a request holds
  one pooled connection, not two, and concurrent requests do not overflow the pool.
"""

from __future__ import annotations

import contextlib
import threading
import time

import sqlalchemy as sa
from sqlalchemy import event

__all__ = ["database_url", "make_engines", "mask_url", "ReadPin", "PING_AFTER"]

#: Seconds of idleness after which a pooled PostgreSQL connection is pinged before use.
PING_AFTER = 10.0


def database_url(db) -> str:
    """An SQLAlchemy URL from ``--db``: a URL as given, or a path to an SQLite file."""
    s = str(db)
    if "://" in s:
        return s
    return f"sqlite:///{s}"


def mask_url(db) -> str:
    """``db`` fit to print: a URL's password replaced by ``***``, a path as given."""
    s = str(db)
    if "://" not in s:
        return s
    try:
        return sa.engine.make_url(s).render_as_string(hide_password=True)
    except Exception:  # not a URL SQLAlchemy can read: show only its scheme
        return s.split("://", 1)[0] + "://***"


def make_engines(url: str, pool_size: int = 10):
    """``(engine, reader)`` for an SQLAlchemy URL: the engine takes the writes (each one
    transaction), the reader the reads (see the module docstring)."""
    if url.startswith("sqlite"):
        engine = sa.create_engine(url, pool_size=pool_size, max_overflow=20, pool_timeout=60)
        reader = sa.create_engine(url, pool_size=pool_size, max_overflow=20, pool_timeout=60)
        _sqlite_pragmas(engine, immediate=True)
        _sqlite_pragmas(reader, immediate=False)
        return engine, reader
    engine = sa.create_engine(url, pool_size=pool_size, max_overflow=20)
    _ping_when_idle(engine)
    return engine, engine.execution_options(isolation_level="AUTOCOMMIT")


def _ping_when_idle(engine):
    """SQLAlchemy's pessimistic disconnect handling (the ping on checkout), skipped for
    a connection returned to the pool less than :data:`PING_AFTER` seconds ago."""

    @event.listens_for(engine, "checkin")
    def _checkin(_dbapi_conn, record):
        record.info["dmirl_idle_since"] = time.monotonic()

    @event.listens_for(engine, "checkout")
    def _checkout(dbapi_conn, record, _proxy):
        since = record.info.get("dmirl_idle_since")
        if since is not None and time.monotonic() - since < PING_AFTER:
            return
        try:
            alive = engine.dialect.do_ping(dbapi_conn)
        except Exception:
            alive = False
        if not alive:
            raise sa.exc.DisconnectionError()  # the pool replaces it and checks out again


class ReadPin:
    """Read connections of ``reader``, one per thread inside :meth:`pinned`; write
    transactions of ``engine`` (:meth:`write`)."""

    def __init__(self, engine, reader):
        self.engine, self.reader = engine, reader
        # the pinned connection takes the writes where reads and writes share a pool
        self._shared = reader is not engine and reader.pool is engine.pool
        self._local = threading.local()

    @contextlib.contextmanager
    def write(self):
        """A connection in a write transaction, committed on exit (rolled back on an
        error): the pinned one where it can be, else one of the write engine."""
        conn = getattr(self._local, "conn", None)
        if conn is None or not self._shared:
            with self.engine.begin() as conn:
                yield conn
            return
        conn.execution_options(isolation_level=self.engine.dialect.default_isolation_level)
        try:
            with conn.begin():
                yield conn
        finally:
            conn.execution_options(isolation_level="AUTOCOMMIT")

    @contextlib.contextmanager
    def read(self):
        """A connection for reads: the pinned one (its read transaction ended on exit), or
        a fresh one from the pool."""
        conn = getattr(self._local, "conn", None)
        if conn is None:
            with self.reader.connect() as conn:
                yield conn
            return
        try:
            yield conn
        except BaseException:
            conn.rollback()
            raise
        conn.commit()  # ends the read transaction: the next read sees newer commits

    @contextlib.contextmanager
    def pinned(self):
        """Keep one read connection for the reads of this block (in this thread)."""
        if getattr(self._local, "conn", None) is not None:
            yield  # nested: the outer block's connection
            return
        with self.reader.connect() as conn:
            self._local.conn = conn
            try:
                yield
            finally:
                self._local.conn = None


def _sqlite_pragmas(engine, immediate: bool):
    @event.listens_for(engine, "connect")
    def _connect(dbapi_conn, _record):
        # the driver's own transaction handling off: SQLAlchemy's begin event below
        # emits BEGIN (IMMEDIATE for writers, so concurrent writers queue on the lock)
        dbapi_conn.isolation_level = None
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA synchronous=FULL")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute("PRAGMA busy_timeout=60000")
        cur.close()

    @event.listens_for(engine, "begin")
    def _begin(conn):
        conn.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")
