"""``dmirl reproduce``: regenerate the paper's Figures 1b, 1c, 1d and 2c (a door).

Parses the options, loads the figure configs, calls
:func:`dmirl.experiments.run` and writes ``FIG.csv``, ``FIG.png``, ``FIG.md``
(and ``FIG.json``) into ``--out``. No algorithm lives here.
"""

from __future__ import annotations

import shlex
import sys

__all__ = ["register"]


def register(subparsers) -> None:
    """Add the ``reproduce`` command to the ``dmirl`` parser."""
    from ..experiments.config import available_figures
    figures = available_figures()
    p = subparsers.add_parser(
        "reproduce",
        help="reproduce the paper's figures (1b, 1c, 1d, 2c) with plots and tables",
        description="Run the sweeps behind the paper's Figures 1b, 1c, 1d and 2c on a "
                    "terrain and write FIG.csv (one row per run), FIG.png and FIG.md "
                    "(our numbers beside the paper's) into --out. A figure is a TOML "
                    "config (dmirl/experiments/configs); FIGURE may also be the path "
                    "of your own config file.",
    )
    p.add_argument("figure", metavar="FIGURE",
                   help=f"one of {', '.join(figures)}; 'all' (the paper's figures "
                        f"{', '.join(available_figures('paper'))}); 'companions' (the "
                        "comparison figures: every estimator and feature scaling on the "
                        "same trajectories); 'active' (active selection against random, "
                        "docs/active.md); or a path to a .toml config")
    p.add_argument("--terrain", default=None,
                   help="terrain name passed to dmirl.terrain.load (default: the config's, "
                        "yell-road)")
    p.add_argument("--trials", type=int, default=None,
                   help="number of trials (default: the paper's, from the config)")
    p.add_argument("--quick", action="store_true",
                   help="a small smoke run: 2 trials, a few counts and levels")
    p.add_argument("--seed", type=int, default=None, help="base seed (default 0)")
    p.add_argument("--jobs", type=int, default=1,
                   help="parallel workers (-1 = all cores); results do not depend on it")
    p.add_argument("--backend", choices=("loky", "dask"), default="loky",
                   help="loky processes on this machine, or a Dask cluster")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="address of an existing Dask scheduler (with --backend dask)")
    p.add_argument("--out", default="results", metavar="DIR",
                   help="output directory (default ./results), written all at once after "
                        "every run finished; other figures' files already there are kept")
    p.add_argument("--force", "--overwrite", action="store_true",
                   help="replace --out even if it holds files dmirl reproduce did not write")
    p.add_argument("--from-results", default=None, metavar="DIR",
                   help="'active' only: run nothing; recompute the paired comparisons "
                        "against random (active_paired.csv, active_paired.md) from the "
                        "per-trial rows of DIR/active.csv and DIR/active.json")
    p.add_argument("--progress", dest="progress", action="store_const", const=True,
                   default=None, help="always show the progress bar")
    p.add_argument("--no-progress", dest="progress", action="store_const", const=False,
                   help="never show the progress bar (default: only on a terminal)")
    p.set_defaults(func=_reproduce)


def _reproduce(args) -> int:
    from ..experiments import available_figures, load_config, run, write_outputs
    from ..experiments.protocols.figures import target_rows
    from . import UsageError

    if args.figure == "active":
        return _reproduce_active(args)
    if args.from_results is not None:
        raise UsageError("--from-results: only with FIGURE 'active'")
    groups = {"all": "paper", "companions": "companion"}
    names = (available_figures(groups[args.figure]) if args.figure in groups
             else (args.figure,))
    if args.figure not in groups and args.figure not in available_figures() and \
            not args.figure.endswith(".toml"):
        raise UsageError(f"FIGURE: unknown figure {args.figure!r}; choose one of "
                         f"{', '.join(available_figures())}, 'all', 'companions', or a "
                         ".toml path")
    if args.trials is not None and args.trials < 1:
        raise UsageError(f"--trials: must be >= 1, got {args.trials}")
    if args.seed is not None and args.seed < 0:
        raise UsageError(f"--seed: must be >= 0, got {args.seed}")
    if args.scheduler is not None and args.backend != "dask":
        raise UsageError("--scheduler: only meaningful with --backend dask")
    configs = []
    for name in names:
        cfg = load_config(name)
        if args.quick:
            cfg = cfg.quick_version()
        configs.append(cfg.with_overrides(terrain=args.terrain, trials=args.trials,
                                          seed=args.seed))
    from .._outdir import OutputDir

    figs = [cfg.figure for cfg in configs]
    out = OutputDir(args.out, "reproduce", force=args.force,
                    keep=lambda name: not any(name.startswith(f"{f}.") for f in figs))
    command = None
    if sys.argv and "reproduce" in sys.argv[1:]:
        command = "dmirl " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    total = 0.0
    results = []
    for cfg in configs:
        results.append(run(cfg, jobs=args.jobs, backend=args.backend,
                           scheduler=args.scheduler, progress=args.progress))
    # every run finished: only now is --out touched (all figures at once, or nothing)
    with out.writing() as tmp:
        for result in results:
            write_outputs(result, tmp, command=command)
    for cfg, result in zip(configs, results):
        total += result.wall_time
        base = ", ".join(f"{k} {v:.3f}" for k, v in result.baselines.items())
        print(f"{cfg.figure}: {len(result.rows)} runs in {result.wall_time:.1f} s "
              f"({base}) -> {out.path / cfg.figure}.{{csv,png,md}}")
        for t in target_rows(result):
            if t["mean"] is None:
                continue
            lv = f"{t['level']:g}"
            verdict = "met" if t["met"] else "NOT met"
            who = f" [{t['estimator']}]" if cfg.variants else ""
            print(f"  {lv:>5} / n = {t['n']:>2}: f = {t['mean']:.3f} ± {t['se']:.3f} "
                  f"(paper {t['relation']} {t['paper']:.2f}: {verdict}){who}")
    if len(configs) > 1:
        print(f"total: {total:.1f} s")
    return 0


def _reproduce_active(args) -> int:
    """``dmirl reproduce active``: :mod:`dmirl.experiments.protocols.active_selection`."""
    from ..experiments.protocols.active_paired import write_paired_outputs
    from ..experiments.protocols.active_selection import (
        load_active_config,
        load_active_result,
        run_active,
        write_active_outputs,
    )
    from . import UsageError

    if args.trials is not None and args.trials < 1:
        raise UsageError(f"--trials: must be >= 1, got {args.trials}")
    if args.seed is not None and args.seed < 0:
        raise UsageError(f"--seed: must be >= 0, got {args.seed}")
    if args.backend != "loky":
        raise UsageError("--backend: 'active' runs on loky processes only")
    from .._outdir import OutputDir

    command = "dmirl " + " ".join(shlex.quote(a) for a in sys.argv[1:]) \
        if sys.argv and "reproduce" in sys.argv[1:] else None
    if args.from_results is not None:
        return _active_from_results(args, load_active_result, write_paired_outputs, command)
    cfg = load_active_config()
    if args.quick:
        cfg = cfg.quick_version()
    cfg = cfg.with_overrides(terrain=args.terrain, trials=args.trials, seed=args.seed)
    out = OutputDir(args.out, "reproduce", force=args.force,
                    keep=lambda name: not name.startswith((f"{cfg.name}.",
                                                           f"{cfg.name}_paired.")))
    result = run_active(cfg, jobs=args.jobs)
    with out.writing() as tmp:
        write_active_outputs(result, tmp, command=command)
        write_paired_outputs(result, tmp, command=command)
    print(f"active: {len(result.rows)} runs in {result.wall_time:.1f} s -> "
          f"{out.path / cfg.name}.{{csv,png,md,json}}, {cfg.name}_paired.{{csv,md}}")
    for p in cfg.pools:
        for lv in cfg.levels:
            if 15 not in cfg.schedule:
                continue
            g = result.goal(p, lv)
            met = [s for s, d in g["rules"].items() if d["met"]]
            print(f"  {p:>8} eta {lv:g}: random@{cfg.max_scored} f = {g['random']:.3f}; "
                  f"reached at 15 by: {', '.join(met) or 'none'}")
    return 0


def _active_from_results(args, load_active_result, write_paired_outputs, command) -> int:
    """``dmirl reproduce active --from-results DIR``: the paired tables of a finished run."""
    from pathlib import Path

    from .._outdir import OutputDir
    from . import UsageError

    if args.trials is not None or args.seed is not None or args.quick or args.terrain:
        raise UsageError("--from-results: the run's own trials, seed and terrain are used; "
                         "drop --trials, --seed, --quick and --terrain")
    src = Path(args.from_results)
    missing = [n for n in ("active.csv", "active.json") if not (src / n).is_file()]
    if missing:
        raise UsageError(f"--from-results {src}: no {' or '.join(missing)} there")
    try:
        result = load_active_result(src)
    except (ValueError, KeyError, TypeError) as exc:
        raise UsageError(f"--from-results {src}: not an active-selection run ({exc})") \
            from None
    name = result.config.name
    out = OutputDir(args.out, "reproduce", force=args.force,
                    keep=lambda n: not n.startswith(f"{name}_paired."))
    with out.writing() as tmp:
        write_paired_outputs(result, tmp, command=command)
    print(f"active: paired comparisons of {len(result.rows)} rows from {src} -> "
          f"{out.path / name}_paired.{{csv,md}}")
    return 0
