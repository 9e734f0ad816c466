"""``dmirl terrain build`` and ``dmirl terrain show``: a door onto :mod:`dmirl.terrain`."""

from __future__ import annotations

from pathlib import Path

__all__ = ["register"]


def register(sub) -> None:
    """Add the ``terrain`` command group (``build``, ``show``) to an argparse subparsers object."""
    p = sub.add_parser("terrain", help="build or show a terrain (image + labels -> rewards, features)",
                       description="Terrain navigation domains: build one from your own image, or "
                                   "draw a panel of a shipped or built one.")
    tsub = p.add_subparsers(dest="terrain_command", metavar="SUBCOMMAND")

    b = tsub.add_parser(
        "build", help="cut an image into cells and write cell rewards, features and metadata",
        description="Make a terrain from an RGB image and a per-pixel label map (a PNG in the "
                    "palette of docs/terrain.md) or a per-cell reward CSV, and write "
                    "cell_reward.csv, features_small.npy (with labels), labels.png and "
                    "terrain.json to --out (formats: docs/terrain.md).")
    b.add_argument("image", type=Path, help="RGB image (PNG, JPEG, ...)")
    src = b.add_mutually_exclusive_group(required=True)
    src.add_argument("--labels", type=Path, help="per-pixel label map PNG (palette of docs/terrain.md)")
    src.add_argument("--cell-reward", type=Path, metavar="CSV",
                     help="true reward per cell: state,reward table or the grid as rows")
    b.add_argument("--cell", type=int, default=25, help="cell side in pixels (default 25)")
    b.add_argument("--gamma", type=float, default=0.95, help="discount recorded with the terrain (default 0.95)")
    b.add_argument("--expanded", action="store_true", help="also write the expanded feature pool")
    b.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="output directory, written all at once; an existing one is replaced "
                        "only if 'dmirl terrain build' wrote it")
    b.add_argument("--force", "--overwrite", action="store_true",
                   help="replace --out even if it holds files terrain build did not write")
    b.set_defaults(func=_build)

    s = tsub.add_parser("show", help="write a PNG panel: image, labels, reward, features",
                        description="Draw a shipped terrain (yell-road, yell-meadow), or an image "
                                    "with its --labels, as a PNG panel: image, labels, true "
                                    "reward, the five small features and the expanded pool's "
                                    "first principal components.")
    s.add_argument("name", help="shipped terrain name, or IMAGE with --labels")
    s.add_argument("--labels", type=Path, help="label map PNG, when NAME is an image file")
    s.add_argument("--cell", type=int, default=25,
                   help="cell side in pixels when NAME is an image file (default 25)")
    s.add_argument("--no-expanded", action="store_true", help="skip the expanded-pool panel")
    s.add_argument("--out", type=Path, required=True, metavar="FILE.png",
                   help="the picture to write (PNG, or another format matplotlib knows by "
                        "its suffix); missing directories are created")
    s.add_argument("--reward-std", type=Path, default=None, metavar="FILE",
                   help="per-cell posterior std of a learned reward (.npy or CSV, e.g. "
                        "BayesianDMIRL.reward_std): adds a panel and outlines the least "
                        "certain cells on the reward")
    s.set_defaults(func=_show)
    p.set_defaults(func=lambda args: (p.print_help(), 1)[1])


def _terrain_from_files(image_path, labels_path, reward_path, cell, gamma):
    from .. import terrain as T

    return T.from_files(image_path, labels=labels_path, cell_reward=reward_path, cell=cell, gamma=gamma)


def _check_build_options(args) -> None:
    from ._common import check_open_unit, check_positive

    check_positive(args.cell, "--cell", integer=True)
    check_open_unit(args.gamma, "--gamma", closed_low=True)


def _build(args) -> int:
    from .. import terrain as T
    from .._outdir import OutputDir

    _check_build_options(args)
    out = OutputDir(args.out, "terrain build", force=args.force)
    t = _terrain_from_files(args.image, args.labels, args.cell_reward, args.cell, args.gamma)
    with out.writing() as tmp:
        meta = T.save(t, tmp, expanded=args.expanded)
    r = t.cell_reward
    print(f"terrain {t.name}: {t.height} x {t.width} cells of {t.cell} px (S = {t.n_states})")
    print(f"cell reward: min {r.min():.3g}, mean {r.mean():.3g}, max {r.max():.3g}")
    if "class_fractions" in meta:
        print("classes: " + ", ".join(f"{k} {v:.1%}" for k, v in meta["class_fractions"].items()))
    print(f"wrote {', '.join(meta['files'])} to {args.out}")
    feats = [f for f in ("features_small.npy", "features_expanded.npy") if f in meta["files"]]
    if feats:
        print(f"learn on it: dmirl learn --features {args.out / feats[0]} --grid {meta['grid']} ...")
    else:
        print(f"no feature file: a terrain built from --cell-reward has no colour model; learn "
              f"on it with your own features ({t.n_states} rows, one per cell): dmirl learn "
              f"--features FILE --grid {meta['grid']} ...")
    return 0


def _show(args) -> int:
    from .. import terrain as T
    from .._outdir import OutputFile
    from ..terrain.show import show
    from . import UsageError
    from ._common import check_positive

    check_positive(args.cell, "--cell", integer=True)
    out = OutputFile(args.out)
    _check_picture_suffix(args.out)
    if args.name in T.available():
        if args.labels is not None:
            raise UsageError(f"--labels: only used when NAME is an image file, not the shipped "
                             f"terrain {args.name!r}")
        t = T.load(args.name)
    elif Path(args.name).is_dir():
        raise UsageError(f"NAME: {args.name} is a directory, not an image file")
    elif Path(args.name).is_file():
        if args.labels is None:
            raise UsageError("--labels: needed when NAME is an image file")
        t = _terrain_from_files(Path(args.name), args.labels, None, args.cell, 0.95)
    else:
        raise UsageError(f"NAME: {args.name!r} is neither a shipped terrain "
                         f"({', '.join(T.available())}) nor an image file")
    std = None
    if args.reward_std is not None:
        from ..terrain.show import read_state_values
        std = read_state_values(args.reward_std, t.n_states)
    with out.writing() as tmp:
        show(t, tmp, expanded=not args.no_expanded, reward_std=std)
    print(f"wrote {args.out}")
    return 0


def _check_picture_suffix(path: Path) -> None:
    """Refuse, before any work, a --out whose suffix matplotlib cannot write."""
    from matplotlib.backend_bases import FigureCanvasBase

    from . import UsageError

    kinds = FigureCanvasBase.get_supported_filetypes()
    suffix = path.suffix.lower().lstrip(".")
    if suffix not in kinds:
        raise UsageError(f"--out {path}: cannot write a picture of type "
                         f"{('.' + suffix) if suffix else '(no suffix)'}; use one of "
                         f"{', '.join('.' + k for k in sorted(kinds))}")
