"""``dmirl compare``: DM-IRL against MaxEnt IRL, preferences and ratings (a door).

Parses the options, loads the comparison config, calls
:func:`dmirl.experiments.protocols.method_comparison.run_compare` and writes
``compare.csv``, ``compare.md``, ``compare.json`` and one plot per protocol into
``--out`` (all or nothing, :class:`dmirl._outdir.OutputDir`). No algorithm lives here.
"""

from __future__ import annotations

import shlex
import sys

__all__ = ["register"]


def register(subparsers) -> None:
    """Add the ``compare`` command to the ``dmirl`` parser."""
    p = subparsers.add_parser(
        "compare",
        help="DM-IRL against MaxEnt IRL, Bradley-Terry and ordinal baselines",
        description="Run every method of a comparison config (DM-IRL l2 / lasso, MaxEnt "
                    "IRL, score-filtered MaxEnt, Bradley-Terry preferences, an ordinal "
                    "rating model) on the same trajectories and judges as the paper's "
                    "figures (Fig. 1c noise, Fig. 1b bins, Fig. 2c transfer protocols) and "
                    "write compare.csv (one row per run), compare.md (tables), "
                    "compare.json (timing) and one PNG per protocol into --out.",
    )
    p.add_argument("--config", default="compare", metavar="NAME_OR_TOML",
                   help="shipped comparison name or a path to a .toml (default: compare)")
    p.add_argument("--terrain", default=None,
                   help="terrain name for every protocol (default: the figures', yell-road)")
    p.add_argument("--protocol", action="append", default=None, metavar="NAME",
                   help="run only this protocol (repeatable): noise, bins, transfer")
    p.add_argument("--method", action="append", default=None, metavar="NAME",
                   help="run only this method (repeatable; names as in the config)")
    p.add_argument("--trials", type=int, default=None,
                   help="trials per protocol (default: the config's)")
    p.add_argument("--seed", type=int, default=None, help="base seed (default: the figures')")
    p.add_argument("--quick", action="store_true", help="a smoke run: 2 trials, 2 counts")
    p.add_argument("--jobs", type=int, default=1,
                   help="parallel workers (-1 = all cores); results do not depend on it")
    p.add_argument("--out", default="results_compare", metavar="DIR",
                   help="output directory (default ./results_compare, beside reproduce's "
                        "./results, not inside it), written all at once after every run "
                        "finished; an existing one is replaced only if 'dmirl compare' "
                        "wrote it")
    p.add_argument("--force", "--overwrite", action="store_true",
                   help="replace --out even if it holds files dmirl compare did not write")
    p.set_defaults(func=_compare)


def _compare(args) -> int:
    from ..experiments.protocols.method_comparison import (
        check_output_dir,
        load_compare_config,
        run_compare,
        write_compare_outputs,
    )
    from . import UsageError

    if args.trials is not None and args.trials < 1:
        raise UsageError(f"--trials: must be >= 1, got {args.trials}")
    if args.seed is not None and args.seed < 0:
        raise UsageError(f"--seed: must be >= 0, got {args.seed}")
    if args.jobs == 0 or args.jobs < -1:
        raise UsageError(f"--jobs: must be a positive integer or -1, got {args.jobs}")
    out = check_output_dir(args.out, force=args.force)
    cfg = load_compare_config(args.config)
    if args.quick:
        cfg = cfg.quick_version()
    cfg = cfg.select(protocols=args.protocol, methods=args.method)
    command = None
    if sys.argv and "compare" in sys.argv[1:]:
        command = "dmirl " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    result = run_compare(cfg, terrain=args.terrain, trials=args.trials, seed=args.seed,
                         jobs=args.jobs)
    # every run finished: only now is --out touched (all files at once, or nothing)
    paths = write_compare_outputs(result, out, command=command)
    print(f"compare: {len(result.rows)} runs in {result.wall_time:.1f} s "
          f"(jobs = {args.jobs}, load average {result.info.get('load_average_before')}) "
          f"-> {paths['csv'].parent}/compare.{{csv,md,json}} + "
          f"{', '.join(p.name + '.png' for p in cfg.protocols)}")
    for m in cfg.methods:
        nf = result.method_fits.get(m.name, 0)
        sec = result.method_seconds.get(m.name, 0.0)
        print(f"  {m.name:<18} {nf:>5} fits {sec:7.2f} s"
              + (f" ({1000 * sec / nf:.1f} ms per fit)" if nf else ""))
    for proto in cfg.protocols:
        exp = result.experiments[proto.name]
        n = exp.trajectories.counts[-1]
        cells = []
        for level in (exp.judge.levels[0], exp.judge.levels[-1]):
            best = max(((result.f_values(proto.name, m.name, level, n).mean(), m.name)
                        for m in cfg.methods if m.runs_in(proto.name)), default=None)
            if best is not None:
                lv = f"{int(level)} bins" if exp.judge.condition == "bins" else f"eta {level:g}"
                cells.append(f"{lv}: {best[1]} {best[0]:.3f}")
        print(f"  {proto.name}, n = {n}, best: " + "; ".join(cells))
    return 0
