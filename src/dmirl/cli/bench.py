"""``dmirl bench``: every rating method on the same tasks, raters and budgets (a door).

Calls :func:`dmirl.experiments.protocols.rating_bench.run_bench` and writes
``bench.csv`` (one row per fit, the same for the same seeds), ``bench.json``
(the config and timing) and
``bench.md`` (median regret, EPIC and Kendall's tau with bootstrap intervals)
into ``--out``. No algorithm lives here.
"""

from __future__ import annotations

__all__ = ["register"]


def register(subparsers) -> None:
    """Add the ``bench`` command to the ``dmirl`` parser."""
    p = subparsers.add_parser(
        "bench",
        help="benchmark of learning from ratings (DM-IRL, rater-aware DM-IRL, baselines)",
        description="Fit every method on walks rated by simulated raters, on small "
                    "tabular tasks and several budgets, and write bench.csv, bench.json "
                    "and bench.md (regret 1 - f, EPIC distance, Kendall's tau) into --out.",
    )
    p.add_argument("--quick", action="store_true",
                   help="a smoke run: affine raters, budgets 10 and 30, 2 seeds")
    p.add_argument("--seeds", type=int, default=None, help="seeds per task (default 10; "
                   "2 with --quick)")
    p.add_argument("--seed", type=int, default=0, help="base seed")
    p.add_argument("--out", default="results_bench", metavar="DIR",
                   help="output directory (default ./results_bench)")
    p.set_defaults(func=_bench)


def _bench(args) -> int:
    import csv
    import json
    import os
    import time

    from ..experiments.protocols.rating_bench import BenchConfig, run_bench, summary_table
    from . import UsageError

    if args.seeds is not None and args.seeds < 1:
        raise UsageError(f"--seeds: must be a positive integer, got {args.seeds}")
    config = BenchConfig.quick(args.seeds or 2) if args.quick else \
        BenchConfig(seeds=args.seeds or 10)
    t0 = time.perf_counter()
    rows = run_bench(config, seed=args.seed)
    wall = time.perf_counter() - t0
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bench.csv"), "w", newline="", encoding="utf-8") as fh:
        # timings go to bench.json: the CSV depends on the seeds only
        fields = [k for k in rows[0] if k != "seconds"]
        writer = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    seconds: dict[str, float] = {}
    for r in rows:
        seconds[r["method"]] = round(seconds.get(r["method"], 0.0) + r["seconds"], 3)
    meta = {"config": {k: list(v) if isinstance(v, tuple) else v
                       for k, v in vars(config).items()},
            "seed": args.seed, "wall_seconds": round(wall, 2), "n_fits": len(rows),
            "fit_seconds_by_method": seconds}
    with open(os.path.join(args.out, "bench.json"), "w", encoding="utf-8") as fh:
        json.dump(meta, fh, indent=2)
    md = [f"# dmirl bench{' --quick' if args.quick else ''}", "",
          f"{len(rows)} fits in {wall:.1f} s. Median [bootstrap 95% interval] over "
          f"{config.seeds} seeds.", ""]
    for metric, what in (("regret", "Regret 1 - f (lower is better)"),
                         ("epic", "EPIC distance to the true reward (lower is better)"),
                         ("tau", "Kendall's tau on held-out walks (higher is better)")):
        md += [f"## {what}", "", summary_table(rows, metric), ""]
    with open(os.path.join(args.out, "bench.md"), "w", encoding="utf-8") as fh:
        fh.write("\n".join(md))
    print(f"dmirl bench: {len(rows)} fits in {wall:.1f} s; wrote {args.out}/bench.md")
    return 0
