"""``dmirl bench``: every rating method on the same tasks, raters and budgets (a door).

Calls :func:`dmirl.experiments.protocols.rating_bench.run_bench` (through the
runner of ``dmirl reproduce``: ``--jobs``, ``--backend dask``, ``--scheduler``)
and :func:`~dmirl.experiments.protocols.rating_bench.report.write_bench_outputs`:
``bench.csv`` (one row per fit, the same for the same seeds),
``bench_thresholds.csv``, ``bench_paired.csv``, ``bench.json`` (the config,
timing and targets), ``bench.md`` and the figures, into ``--out``
(docs/benchmark.md). No algorithm lives here.
"""

from __future__ import annotations

import shlex
import sys

__all__ = ["register"]


def register(subparsers) -> None:
    """Add the ``bench`` command to the ``dmirl`` parser."""
    p = subparsers.add_parser(
        "bench",
        help="benchmark of learning from ratings (DM-IRL, rater-aware DM-IRL, baselines)",
        description="Fit every method on walks rated by simulated raters, on seven tabular "
                    "tasks (IDRL's chain and junction, an objectworld, FrozenLake, the "
                    "yell-road terrain with its small and expanded pools, yell-meadow) and "
                    "budgets 5 to 100, and write bench.csv, bench.json, bench.md and figures "
                    "(regret 1 - f, EPIC distance, Kendall's tau, queries to reach regret "
                    "0.1 and 0.05, paired differences) into --out.",
    )
    p.add_argument("--quick", action="store_true",
                   help="a smoke run: affine raters, budgets 10 and 30, 2 seeds")
    p.add_argument("--seeds", type=int, default=None, help="seeds per task (default 10; "
                   "2 with --quick)")
    p.add_argument("--seed", type=int, default=0, help="base seed")
    p.add_argument("--first-seed", type=int, default=0, metavar="N",
                   help="run seeds N .. N + seeds - 1 (to run a benchmark in chunks)")
    p.add_argument("--from-results", default=None, metavar="DIRS",
                   help="run nothing: merge the bench.csv of these comma-separated output "
                        "directories (chunks of one run) and write every summary into --out")
    p.add_argument("--tasks", default=None, metavar="LIST",
                   help="comma-separated subset of the tasks (default: all seven)")
    p.add_argument("--raters", default=None, metavar="LIST",
                   help="comma-separated subset of the rater panels (default: affine, "
                        "affine-k3, ecdf, mistakes; also: myopic)")
    p.add_argument("--jobs", type=int, default=1,
                   help="parallel workers (-1 = all cores); results do not depend on it")
    p.add_argument("--backend", choices=("loky", "dask"), default="loky",
                   help="loky processes on this machine, or a Dask cluster")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="address of an existing Dask scheduler (with --backend dask)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--progress", dest="progress", action="store_const", const=True,
                   default=None, help="always show the progress bar")
    p.add_argument("--no-progress", dest="progress", action="store_const", const=False,
                   help="never show the progress bar (default: only on a terminal)")
    p.add_argument("--out", default="results_bench", metavar="DIR",
                   help="output directory (default ./results_bench)")
    p.set_defaults(func=_bench)


def _bench(args) -> int:
    import dataclasses
    import time

    from ..experiments.protocols.rating_bench import RATERS, TASKS, BenchConfig, run_bench
    from ..experiments.protocols.rating_bench.report import write_bench_outputs
    from ..experiments.runner import check_jobs
    from . import UsageError

    if args.from_results is not None:
        return _merge(args)
    if args.seeds is not None and args.seeds < 1:
        raise UsageError(f"--seeds: must be a positive integer, got {args.seeds}")
    if args.scheduler is not None and args.backend != "dask":
        raise UsageError("--scheduler: only meaningful with --backend dask")
    try:
        check_jobs(args.jobs)
    except ValueError as exc:
        raise UsageError(f"--jobs: {exc}") from None
    config = BenchConfig.quick(args.seeds or 2) if args.quick else \
        BenchConfig(seeds=args.seeds or 10)
    if args.tasks is not None:
        tasks = tuple(t.strip() for t in args.tasks.split(",") if t.strip())
        bad = [t for t in tasks if t not in TASKS]
        if bad or not tasks:
            raise UsageError(f"--tasks: unknown {', '.join(bad) or '(none given)'}; choose "
                             f"from {', '.join(TASKS)}")
        config = dataclasses.replace(config, tasks=tasks)
    if args.raters is not None:
        raters = tuple(t.strip() for t in args.raters.split(",") if t.strip())
        bad = [t for t in raters if t not in RATERS]
        if bad or not raters:
            raise UsageError(f"--raters: unknown {', '.join(bad) or '(none given)'}; choose "
                             f"from {', '.join(RATERS)}")
        config = dataclasses.replace(config, raters=raters)
    if args.first_seed < 0:
        raise UsageError(f"--first-seed: must be >= 0, got {args.first_seed}")
    config = dataclasses.replace(config, first_seed=args.first_seed)
    t0 = time.perf_counter()
    rows = run_bench(config, seed=args.seed, jobs=args.jobs, backend=args.backend,
                     scheduler=args.scheduler, progress=args.progress)
    wall = time.perf_counter() - t0
    command = None
    if sys.argv and "bench" in sys.argv[1:]:
        command = "dmirl " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    meta = {"seed": args.seed, "wall_seconds": round(wall, 2), "jobs": args.jobs,
            "backend": args.backend, "command": command}
    tg = write_bench_outputs(rows, args.out, config=config, meta=meta, quick=args.quick,
                             figures=not args.no_figures)
    print(f"dmirl bench: {len(rows)} fits in {wall:.1f} s; wrote {args.out}/bench.md")
    _print_targets(tg)
    return 0


def _merge(args) -> int:
    """``--from-results``: the chunks' rows (distinct (panel, seed)) summarised as one run."""
    import dataclasses
    import json
    import os

    from ..experiments.protocols.rating_bench import BenchConfig
    from ..experiments.protocols.rating_bench.report import read_bench_rows, write_bench_outputs
    from . import UsageError

    rows: list[dict] = []
    wall, cfg, panels = 0.0, None, []
    seen: set[tuple] = set()
    for d in (x.strip() for x in args.from_results.split(",") if x.strip()):
        try:
            part = read_bench_rows(os.path.join(d, "bench.csv"))
            with open(os.path.join(d, "bench.json"), encoding="utf-8") as fh:
                meta = json.load(fh)
        except (OSError, ValueError) as exc:
            raise UsageError(f"--from-results: {exc}") from None
        seeds = {(r["raters"], r["seed"]) for r in part}
        if seeds & seen:
            raise UsageError(f"--from-results: {d} repeats (raters, seed) "
                             f"{sorted(seeds & seen)}")
        seen |= seeds
        rows += part
        wall += float(meta["wall_seconds"])
        c = {k: tuple(v) if isinstance(v, list) else v for k, v in meta["config"].items()}
        cfg = cfg or BenchConfig(**c)  # type: ignore[arg-type]  # the run's own config, read back
        panels += [p for p in c["raters"] if p not in panels]
    if cfg is None:
        raise UsageError("--from-results: no directories given")
    n_seeds = len({s for _, s in seen})
    cfg = dataclasses.replace(cfg, raters=tuple(panels), seeds=n_seeds,
                              first_seed=min(s for _, s in seen))
    meta = {"seed": args.seed, "wall_seconds": round(wall, 2), "merged_from":
            args.from_results, "command": None}
    tg = write_bench_outputs(rows, args.out, config=cfg, meta=meta, quick=args.quick,
                             figures=not args.no_figures)
    print(f"dmirl bench: merged {len(rows)} fits ({n_seeds} seeds, {wall:.1f} s of runs); "
          f"wrote {args.out}/bench.md")
    _print_targets(tg)
    return 0


def _print_targets(tg) -> None:
    for base, v in tg["ratio"].items():
        print(f"  rater-aware / {base} regret at {tg['budget']} ratings ({tg['raters']}): "
              f"{v['ratio']:.2f} [{v['lo']:.2f}, {v['hi']:.2f}]")
    b = tg["best"].get(tg["raters"])
    if b:
        print(f"  best DM-IRL variant within the best method's interval on {b['n_within']} "
              f"of {b['n_tasks']} tasks")
