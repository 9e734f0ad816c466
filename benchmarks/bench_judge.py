"""Judge-app throughput: many judges scoring at once over loopback.

    python benchmarks/bench_judge.py [--judges 20] [--scores 50] [--db URL]

Starts ``dmirl judge serve`` on a fresh study (SQLite in a temp directory by
default; ``--db postgresql+psycopg://...`` for PostgreSQL), runs the judges
concurrently (:func:`dmirl.judge.loadtest.run_judges`: next task, score, some
duplicate submissions) and prints the throughput in acknowledged scores per
second, requests per second, and the median and 95th-percentile response
times. The peer timed in the same run is the same load with one judge (no
contention), so the ratio says what concurrency costs on this machine.
"""

from __future__ import annotations

import argparse
import secrets
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def _run(db, n_judges, per_judge, k=2):
    from dmirl.judge.loadtest import run_judges
    from judge.conftest import Server, make_study

    n = max(1, n_judges * per_judge // k)
    st = make_study(db, n=n, k=k, length=8, tasks_per_judge=per_judge)
    tokens = [st.add_judge(f"bench-{i}")[1] for i in range(n_judges)]
    st.close()
    server = Server(db).start()
    try:
        res = run_judges(server.base, tokens, scores_per_judge=per_judge,
                         scale_values=np.arange(0, 10.5, 0.5), duplicate_every=7,
                         deadline=600, rng=0)
    finally:
        server.stop()
    lat = np.array(res.latencies) * 1000
    return {"judges": n_judges, "scores": len(res.acks), "errors": len(res.errors),
            "seconds": res.seconds, "scores_per_s": len(res.acks) / res.seconds,
            "requests_per_s": res.requests / res.seconds,
            "p50_ms": float(np.percentile(lat, 50)), "p95_ms": float(np.percentile(lat, 95))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--judges", type=int, default=20)
    ap.add_argument("--scores", type=int, default=50)
    ap.add_argument("--db", default=None, help="SQLAlchemy server URL (default: SQLite in a "
                                               "temp dir); a fresh database is made in it")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for n_judges in (1, args.judges):
            if args.db:
                db = _pg_fresh(args.db)
            else:
                db = str(Path(tmp) / f"bench-{n_judges}.sqlite")
            rows.append(_run(db, n_judges, args.scores if n_judges > 1 else
                             min(args.scores * 4, 200)))
    print(f"{'judges':>6} {'scores':>6} {'errors':>6} {'s':>7} {'scores/s':>9} {'req/s':>7} "
          f"{'p50 ms':>7} {'p95 ms':>7}")
    for r in rows:
        print(f"{r['judges']:>6} {r['scores']:>6} {r['errors']:>6} {r['seconds']:>7.1f} "
              f"{r['scores_per_s']:>9.1f} {r['requests_per_s']:>7.1f} {r['p50_ms']:>7.1f} "
              f"{r['p95_ms']:>7.1f}")
    print(f"concurrent / single-judge throughput: "
          f"{rows[1]['scores_per_s'] / rows[0]['scores_per_s']:.2f}x; "
          f"p95 ratio {rows[1]['p95_ms'] / rows[0]['p95_ms']:.2f}x")


def _pg_fresh(base):
    import psycopg
    import sqlalchemy as sa

    url = sa.engine.make_url(base)
    name = f"dmirl_bench_{secrets.token_hex(4)}"
    with psycopg.connect(host=url.host, port=url.port, user=url.username,
                         dbname=url.database, autocommit=True) as conn:
        conn.execute(f"CREATE DATABASE {name}")
    return str(url.set(database=name, drivername="postgresql+psycopg"))


if __name__ == "__main__":
    main()
