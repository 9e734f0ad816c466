"""Judge-app latency and throughput: many judges scoring at once over loopback.

    python benchmarks/bench_judge.py [--judges 40] [--duration 30] [--burst-duration 10]
                                     [--pg URL] [--no-sqlite]

Each run starts ``dmirl judge serve`` (1 or 4 worker processes) on a fresh study
on 127.0.0.1 and drives the judges through the HTTP API
(:func:`dmirl.judge.loadtest.run_judges`) for a bounded time:

* **human pace**: ``--judges`` judges, each scoring one walk every 1-3 s (uniform,
  seeded); prints the median and 95th percentile of ``POST /api/score`` and
  ``POST /api/next``, on PostgreSQL (``--pg``, a server URL; a fresh database is
  made in it) with 4 workers and with 1, and on SQLite with 1 and 4;
* **burst**: ``--burst-judges`` judges with no pause; prints the acknowledged
  scores per second.

The peer timed in the same run is the single-process server on the same backend:
the ratio columns are 4 workers against 1. The load average of the machine at the
start and end is printed with the table (the client shares the machine).
"""

from __future__ import annotations

import argparse
import os
import secrets
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

PACE = (1.0, 3.0)  # seconds from one score of a judge to its next


def _run(db, *, workers, n_judges, duration, pace, n_traj, k=2, log=None):
    from dmirl.judge.loadtest import run_judges
    from judge.conftest import Server, make_study

    st = make_study(db, n=n_traj, k=k, length=8, tasks_per_judge=n_traj)
    tokens = [st.add_judge(f"bench-{i}")[1] for i in range(n_judges)]
    st.close()
    server = Server(db, log=log, args=["--workers", str(workers)]).start(timeout=300)
    try:
        res = run_judges(server.base, tokens, scores_per_judge=n_traj,
                         scale_values=np.arange(0, 10.5, 0.5), duplicate_every=0,
                         deadline=duration, rng=0, pace=pace)
    finally:
        server.stop()
    out = {"scores": len(res.acks), "errors": len(res.errors) + res.expired_unplanned,
           "seconds": res.seconds, "scores_per_s": len(res.acks) / res.seconds}
    for kind in ("score", "next"):
        lat = np.array(res.latency[kind]) * 1000
        out[f"{kind}_p50"] = float(np.percentile(lat, 50)) if lat.size else float("nan")
        out[f"{kind}_p95"] = float(np.percentile(lat, 95)) if lat.size else float("nan")
    return out


def _pg_fresh(base):
    import psycopg
    import sqlalchemy as sa

    url = sa.engine.make_url(base)
    name = f"dmirl_bench_{secrets.token_hex(4)}"
    with psycopg.connect(host=url.host, port=url.port, user=url.username,
                         password=url.password, dbname=url.database, autocommit=True) as c:
        c.execute(f"CREATE DATABASE {name}")
    return str(url.set(database=name, drivername="postgresql+psycopg")), name


def _pg_drop(base, name):
    import psycopg
    import sqlalchemy as sa

    url = sa.engine.make_url(base)
    with psycopg.connect(host=url.host, port=url.port, user=url.username,
                         password=url.password, dbname=url.database, autocommit=True) as c:
        c.execute(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--judges", type=int, default=40, help="judges at a human pace")
    ap.add_argument("--duration", type=float, default=30.0,
                    help="seconds of each human-pace run")
    ap.add_argument("--burst-judges", type=int, default=16, help="judges with no pause")
    ap.add_argument("--burst-duration", type=float, default=10.0,
                    help="seconds of each burst run")
    ap.add_argument("--pg", default=os.environ.get("DMIRL_TEST_PG_URL"),
                    help="PostgreSQL server URL (default: $DMIRL_TEST_PG_URL; none: SQLite only)")
    ap.add_argument("--no-sqlite", action="store_true", help="PostgreSQL runs only")
    ap.add_argument("--log", default=None, help="append the servers' output to this file")
    args = ap.parse_args(argv)
    backends = ([("PostgreSQL", "pg")] if args.pg else []) + \
        ([] if args.no_sqlite else [("SQLite", "sqlite")])
    if not backends:
        ap.error("nothing to run: give --pg or drop --no-sqlite")
    # pools no run exhausts: ~1 score per 2 s per judge at a human pace; a burst
    # on this machine stays well under 200 scores/s
    n_human = int(args.judges * args.duration / PACE[0] / 2) + 20
    n_burst = int(200 * args.burst_duration / 2) + 20
    load0 = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, kind in backends:
            for mode, workers in (("human", 4), ("human", 1), ("burst", 4), ("burst", 1)):
                if kind == "pg":
                    db, name = _pg_fresh(args.pg)
                else:
                    db, name = str(Path(tmp) / f"{mode}-{workers}.sqlite"), None
                try:
                    human = mode == "human"
                    r = _run(db, workers=workers,
                             n_judges=args.judges if human else args.burst_judges,
                             duration=args.duration if human else args.burst_duration,
                             pace=PACE if human else None,
                             n_traj=n_human if human else n_burst, log=args.log)
                finally:
                    if name:
                        _pg_drop(args.pg, name)
                rows.append({"backend": label, "mode": mode, "workers": workers, **r})
                print(f"  {label} {mode} {workers} worker(s): {r['scores']} scores, "
                      f"score p95 {r['score_p95']:.1f} ms, next p95 {r['next_p95']:.1f} ms, "
                      f"{r['scores_per_s']:.1f} scores/s", flush=True)
    load1 = os.getloadavg()
    _table(rows, args)
    print(f"load average (1, 5, 15 min): start {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, "
          f"end {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}; {os.cpu_count()} CPUs")
    return rows


def _table(rows, args):
    peer = {(r["backend"], r["mode"]): r for r in rows if r["workers"] == 1}
    print(f"\nhuman pace: {args.judges} judges, one score each {PACE[0]:g}-{PACE[1]:g} s, "
          f"{args.duration:g} s per run")
    print(f"{'backend':<11} {'workers':>7} {'scores':>6} {'errors':>6} {'score p50':>9} "
          f"{'score p95':>9} {'next p50':>8} {'next p95':>8} {'p95 ratio score/next':>21}")
    for r in rows:
        if r["mode"] != "human":
            continue
        p = peer[(r["backend"], "human")]
        ratio = f"{r['score_p95'] / p['score_p95']:.2f}x / {r['next_p95'] / p['next_p95']:.2f}x"
        print(f"{r['backend']:<11} {r['workers']:>7} {r['scores']:>6} {r['errors']:>6} "
              f"{r['score_p50']:>9.1f} {r['score_p95']:>9.1f} {r['next_p50']:>8.1f} "
              f"{r['next_p95']:>8.1f} {ratio:>21}")
    print(f"\nburst: {args.burst_judges} judges with no pause, {args.burst_duration:g} s per run")
    print(f"{'backend':<11} {'workers':>7} {'scores':>6} {'errors':>6} {'scores/s':>8} "
          f"{'score p95':>9} {'next p95':>8} {'throughput ratio':>16}")
    for r in rows:
        if r["mode"] != "burst":
            continue
        p = peer[(r["backend"], "burst")]
        print(f"{r['backend']:<11} {r['workers']:>7} {r['scores']:>6} {r['errors']:>6} "
              f"{r['scores_per_s']:>8.1f} {r['score_p95']:>9.1f} {r['next_p95']:>8.1f} "
              f"{r['scores_per_s'] / p['scores_per_s']:>15.2f}x")


if __name__ == "__main__":
    main()
