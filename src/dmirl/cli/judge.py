"""``dmirl judge``: run a study where real people score trajectories (docs/judge.md).

``init`` makes a study database, ``import`` adds trajectories of any origin,
``invite`` makes more invitation links, ``serve`` runs the web app, ``export``
writes the scores for ``dmirl learn``; ``status``, ``pause``, ``resume``,
``close`` and ``revoke`` run a study in operation. A door: the work is in :mod:`dmirl.judge`.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from . import judge_episodes
from ._judge_common import (
    _DEFAULT_BASE,
    _db,
    _db_option,
    _names,
    _need_extra,
    _open_new,
    _print_links,
    _protocol,
)

if TYPE_CHECKING:  # the commands import them when run
    import numpy as np

    from ..terrain import Terrain

__all__ = ["register"]

def register(sub) -> None:
    p = sub.add_parser("judge", help="a web app where people score trajectories (docs/judge.md)",
                       description="Collect scores of trajectories from real judges in a "
                                   "browser, durably, several at once, and watch the learned "
                                   "reward update. Needs the judge extra: pip install "
                                   "'dmirl[judge]'.")
    jsub = p.add_subparsers(dest="judge_command", metavar="SUBCOMMAND")

    i = jsub.add_parser("init", help="make a study database and print the invitation links",
                        description="Make a study: a terrain (shipped, or a directory from "
                                    "dmirl terrain build), random trajectories on it, the "
                                    "scale, k raters per trajectory; prints one invitation "
                                    "link per judge and the admin link.")
    _db_option(i, "SQLite file to create, or an SQLAlchemy URL (postgresql+psycopg://...)")
    src = i.add_mutually_exclusive_group()
    src.add_argument("--terrain", default=None, help="shipped terrain (default yell-road)")
    src.add_argument("--terrain-dir", type=Path, help="a directory written by dmirl terrain "
                                                      "build (needs --image)")
    i.add_argument("--image", type=Path, help="the terrain's image, with --terrain-dir")
    i.add_argument("--trajectories", type=int, default=60, metavar="N",
                   help="random trajectories to score (default 60; 0 to import your own)")
    i.add_argument("--length", type=int, default=50, help="states per trajectory (default 50)")
    i.add_argument("--raters-per-trajectory", "-k", type=int, default=2, metavar="K",
                   help="judges per trajectory (default 2)")
    i.add_argument("--scale", default="0:10:0.5",
                   help="lo:hi:step (default 0:10:0.5), likert5, likert7, or "
                        "'1=bad,2=fair,3=good' labelled points")
    i.add_argument("--judges", type=int, default=None,
                   help="personal invitation links to make (default 5; 0 with --open-link)")
    i.add_argument("--names", help="comma-separated judge names (default judge-1, judge-2, ...)")
    i.add_argument("--gold", type=int, default=0, metavar="G",
                   help="extra gold trajectories with a reference score from the true reward")
    i.add_argument("--gold-rate", type=float, default=0.1,
                   help="share of tasks that are gold items while any are left (default 0.1)")
    i.add_argument("--lease", type=float, default=600.0,
                   help="claim lease in seconds (default 600)")
    i.add_argument("--undo-window", type=float, default=30.0,
                   help="seconds during which a judge can undo an answer (default 30)")
    i.add_argument("--tasks-per-judge", type=int, default=None,
                   help="tasks per judge (default: an even share of N x K plus the gold items)")
    i.add_argument("--title", default=None,
                   help="study title shown to the judges (default: 'Score the walks', "
                        "or 'Score the episodes' for an episode study)")
    i.add_argument("--consent-file", type=Path, help="text shown once, to be accepted first")
    i.add_argument("--params", default="PROLIFIC_PID,STUDY_ID,SESSION_ID",
                   help="query parameters of the invitation link stored with the judge")
    i.add_argument("--completion-code", help="code shown at the end (default: random)")
    i.add_argument("--seed", type=int, default=0,
                   help="seed of the study's random trajectories (default 0)")
    i.add_argument("--base-url", default=_DEFAULT_BASE,
                   help=f"URL the links start with (default {_DEFAULT_BASE})")
    pr = i.add_argument_group("study protocol (docs/judge.md, \"Protocol\")")
    pr.add_argument("--instructions", type=Path, metavar="FILE.md",
                    help="instructions in Markdown, shown before the first task and on I "
                         "(default: a text on what a good walk is on the terrain)")
    pr.add_argument("--anchors", type=int, default=0, metavar="N",
                    help="example walks shown with the instructions, with reference scores "
                         "spread over the scale (default 0)")
    pr.add_argument("--practice", type=int, default=0, metavar="N",
                    help="practice walks before the real ones, with feedback; never stored "
                         "as scores (default 0)")
    pr.add_argument("--qualify", metavar="TOL:M",
                    help="pass only judges with at least M practice answers within TOL of "
                         "the reference (needs --practice)")
    pr.add_argument("--fail-code", help="completion code of a judge who fails --qualify or "
                                        "is stopped by --gold-block")
    pr.add_argument("--min-view", type=float, default=2.0, metavar="SECONDS",
                    help="refuse a score sooner than this after the walk is shown "
                         "(default 2; 0 off)")
    pr.add_argument("--gold-tolerance", type=float, default=None,
                    help="a gold answer farther than this from its reference is a miss "
                         "(default 20%% of the scale's span)")
    pr.add_argument("--gold-max-miss", type=int, default=None, metavar="M",
                    help="flag a judge with more than M gold misses (default: no flag)")
    pr.add_argument("--gold-block", action="store_true",
                    help="give flagged judges no more tasks")
    pr.add_argument("--exit-question", metavar="TEXT", help="asked once at the end")
    pr.add_argument("--max-cant-judge", type=int, default=None, metavar="N",
                    help="\"can't judge\" answers that count toward a share (default 20%% "
                         "of the share, rounded down)")
    pr.add_argument("--completion-url", metavar="URL",
                    help="send a judge who finished here, {code} replaced by the code "
                         "(http or https)")
    pr.add_argument("--open-link", action="store_true",
                    help="print one study link: each new participant (PROLIFIC_PID) "
                         "becomes a new judge")
    pr.add_argument("--max-judges", type=int, default=None, metavar="N",
                    help="participants of the open link (beyond: the study is full)")
    pr.add_argument("--full-code", help="code shown when the study is full")
    judge_episodes.add_init_options(i)
    i.set_defaults(func=_init)

    im = jsub.add_parser("import", help="add trajectories of any origin to a study",
                         description="Add trajectories (CSV trajectory_id,t,state or NPZ, "
                                     "docs/formats.md) to a study; with --gold-scores, those "
                                     "listed become gold items with that reference score.")
    im.add_argument("trajectories", type=Path,
                    help="trajectories CSV (trajectory_id,t,state) or NPZ, see dmirl learn --formats")
    _db_option(im)
    im.add_argument("--gold-scores", type=Path, help="CSV trajectory_id,score of gold items")
    im.set_defaults(func=_import)

    iv = jsub.add_parser("invite", help="make more invitation links (or an admin link)")
    _db_option(iv)
    iv.add_argument("--judges", type=int, default=1, help="how many links (default 1)")
    iv.add_argument("--names", help="comma-separated names")
    iv.add_argument("--admin", action="store_true", help="make an admin link instead")
    iv.add_argument("--base-url", default=_DEFAULT_BASE,
                    help=f"URL the links start with (default {_DEFAULT_BASE})")
    iv.set_defaults(func=_invite)

    s = jsub.add_parser("serve", help="run the web app",
                        description="Serve the judge and admin pages. Binds to 127.0.0.1 "
                                    "unless --host says otherwise.")
    _db_option(s)
    s.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1; any other needs --secure-cookies "
                        "or --insecure-http)")
    s.add_argument("--port", type=int, default=8000, help="port to bind (default 8000)")
    s.add_argument("--workers", type=int, default=1, metavar="N",
                   help="worker processes (default 1); they share everything through the "
                        "database (SQLite: see docs/judge.md on its limits)")
    s.add_argument("--base-url", default=None,
                   help="the study's public URL (https://example.org/study): the only source "
                        "of the links the app makes (default http://HOST:PORT/ROOT-PATH)")
    s.add_argument("--root-path", default="",
                   help="serve under this path prefix behind a reverse proxy (/study)")
    s.add_argument("--forwarded-allow-ips", default="127.0.0.1",
                   help="proxies whose X-Forwarded-For/-Proto headers are trusted "
                        "(comma-separated IPs, default 127.0.0.1; '*' trusts all)")
    s.add_argument("--access-log", default="-", metavar="FILE",
                   help="one line per request (tokens redacted) to FILE (default '-': "
                        "stderr; 'off' for none)")
    s.add_argument("--session-ttl", type=float, default=86400.0, metavar="SECONDS",
                   help="a session ends this long after its last use (default 86400)")
    s.add_argument("--insecure-http", action="store_true",
                   help="allow a non-loopback --host without --secure-cookies (plain HTTP "
                        "on a network you trust)")
    s.add_argument("--strategy", default="random",
                   help="assignment order: random, or module:attribute of an object (or "
                        "class) with select(pool, scored, model, b, rng)")
    s.add_argument("--loop", default=None, metavar="every=M,add=K[,source=S]",
                   help="the live loop: after every M scores refit and add K items to the "
                        "pool, from the learned reward's policy (source=learned, default), "
                        "propose_policies (proposed) or both (terrain studies)")
    s.add_argument("--secure-cookies", action="store_true",
                   help="mark cookies Secure (when served behind HTTPS)")
    s.add_argument("--seed", type=int, default=None,
                   help="seed of the assignment order (default: fresh)")
    s.set_defaults(func=_serve)

    e = jsub.add_parser("export", help="write the scores for dmirl learn --scores",
                        description="Write one row per score (trajectory_id,score,judge,...) "
                                    "and the can't-judge records to OUT's .cant_judge.csv "
                                    "sibling (and the trajectories and features when asked); "
                                    "all files are complete or none is changed.")
    _db_option(e)
    e.add_argument("--out", required=True, type=Path,
                   help="scores CSV to write (written whole or not at all)")
    e.add_argument("--trajectories", type=Path, help="also write the trajectories CSV")
    e.add_argument("--features", type=Path, help="also write the features (.npy)")
    e.add_argument("--psi", type=Path, help="also write psi, one row per scored item, in "
                                            "the scores' order (.npy, for DMIRL().fit)")
    e.add_argument("--calibration", choices=("raw", "zscore", "gold", "model"), default="raw",
                   help="scores as given (default), per-judge z-scored, gold-calibrated, or "
                        "mapped by the fitted rater model (docs/raters.md)")
    e.set_defaults(func=_export)
    st = jsub.add_parser("status", help="judges, trajectories, leases, the last fit",
                         description="How the study stands: judges done / in progress / "
                                     "flagged, trajectories by number of scores, leases held "
                                     "and expiring, the last fit and agreement.")
    _db_option(st)
    st.add_argument("--json", action="store_true", help="print JSON instead of text")
    st.set_defaults(func=_status)
    for name, what in (("pause", "judges keep their claims but get no new task"),
                       ("resume", "judges get tasks again"),
                       ("close", "judges see the completion page; no answer is taken")):
        sp = jsub.add_parser(name, help=f"{name} the study: {what}")
        _db_option(sp)
        sp.set_defaults(func=_set_state, state={"pause": "paused", "resume": "open",
                                                "close": "closed"}[name])
    rv = jsub.add_parser("revoke", help="revoke a judge's link (or every admin link)",
                         description="The judge's link stops working and its sessions end "
                                     "at once; its unfinished claims go back to the pool, its "
                                     "scores stay. --admin revokes every admin link (make a "
                                     "new one with invite --admin).")
    _db_option(rv)
    who = rv.add_mutually_exclusive_group(required=True)
    who.add_argument("--judge", type=int, metavar="ID", help="the judge's id (see status)")
    who.add_argument("--admin", action="store_true", help="every admin link and session")
    rv.set_defaults(func=_revoke)
    judge_episodes.register(jsub)
    p.set_defaults(func=lambda args: (p.print_help(), 1)[1])


def _init(args) -> int:
    _need_extra()
    if args.env is not None:
        return judge_episodes.init_episodes(args)
    from ..judge.scale import parse_scale
    from ..judge.storage import mask_url
    from ..judge.study import Study, new_study, study_from_terrain

    scale = parse_scale(args.scale)
    if args.judges is None:
        args.judges = 0 if args.open_link else 5
    if args.trajectories < 0 or args.length < 1 or args.judges < 0:
        raise ValueError("--trajectories and --judges must be >= 0 and --length >= 1")
    names = _names(args.names, args.judges)
    consent = args.consent_file.read_text() if args.consent_file else None
    protocol, open_token = _protocol(args, scale)
    opts = dict(title=args.title, lease_seconds=args.lease, undo_window=args.undo_window,
                gold_rate=args.gold_rate, consent_text=consent,
                param_names=[x.strip() for x in args.params.split(",") if x.strip()],
                completion_code=args.completion_code, tasks_per_judge=args.tasks_per_judge,
                min_view=args.min_view, protocol=protocol)
    terrain: dict[str, Any] | Terrain
    if args.terrain_dir is not None:
        terrain = _terrain_from_dir(args.terrain_dir, args.image)
    else:
        from .. import terrain as T

        name = args.terrain or "yell-road"
        if name not in T.available():
            raise ValueError(f"--terrain: unknown terrain {name!r}; shipped: "
                             f"{', '.join(T.available())}")
        terrain = T.load(name)
    storage = _open_new(_db(args))
    try:
        if isinstance(terrain, dict):
            new_study(storage, k=args.raters_per_trajectory, scale=scale, **terrain, **opts)
            if args.trajectories or args.gold:
                from ..judge.study import add_protocol_walks, gold_reference_scores
                from ..mdp import grid_mdp
                from ..ratings import true_scores
                from ..trajectories import rollout

                mdp = grid_mdp(terrain["height"], terrain["width"], terrain["features"],
                               terrain["gamma"])
                n, g = args.trajectories, args.gold
                trajs = rollout(mdp, "random", n + g, args.length, rng=args.seed)
                ids = [f"t{i:04d}" for i in range(n)] + [f"gold{i:03d}" for i in range(g)]
                golds: list[float | None] = [None] * n
                if g:
                    v = true_scores(trajs, terrain["true_reward"], terrain["gamma"])
                    golds += [float(x) for x in gold_reference_scores(v[n:], v, scale)]
                storage.add_trajectories(ids, [list(t) for t in trajs], golds)
                v_study: np.ndarray | list[float]
                if terrain["true_reward"] is not None:
                    v_study = true_scores(trajs, terrain["true_reward"], terrain["gamma"])
                else:
                    v_study = []
                add_protocol_walks(storage, mdp, terrain["true_reward"], terrain["gamma"],
                                   scale, anchors=args.anchors, practice=args.practice,
                                   length=args.length, v_study=v_study, rng=args.seed + 1)
            elif args.anchors or args.practice:
                raise ValueError("--anchors/--practice: need --trajectories > 0 or --gold "
                                 "(the references are spread over their returns)")
        else:
            study_from_terrain(storage, terrain, n=args.trajectories, length=args.length,
                               k=args.raters_per_trajectory, scale=scale, gold=args.gold,
                               rng=args.seed, anchors=args.anchors, practice=args.practice,
                               **opts)
        storage.set_config("n_judges_planned", args.max_judges or len(names))
        study = Study(storage)
        print(f"study in {mask_url(_db(args))}: {len(study.ext_ids)} trajectories "
              f"({sum(g is not None for g in study.gold_scores)} gold), "
              f"{args.raters_per_trajectory} raters each, scale {scale.describe()}, "
              f"{study.quota()} tasks per judge")
        if open_token is not None:
            from ..judge.links import absolute

            query = "&".join(f"{p}={{{{%{p}%}}}}" for p in ("PROLIFIC_PID", "STUDY_ID",
                                                            "SESSION_ID"))
            print("open study link (one for everybody; on Prolific, as the study URL):")
            print(f"  {absolute(args.base_url, '/study/' + open_token)}?{query}")
            cap = f"at most {args.max_judges}" if args.max_judges else "any number of"
            print(f"  ({cap} participants)")
        print("invitation links (send one to each judge; the admin link is for you):"
              if names else "admin link (for you):")
        _print_links(storage, names, args.base_url)
        print(f"serve it: dmirl judge serve --db {mask_url(_db(args))}")
    finally:
        storage.close()
    return 0




def _terrain_from_dir(d: Path, image: Path | None) -> dict:
    import json

    import numpy as np

    from ..terrain import read_cell_rewards, read_image

    meta_path = d / "terrain.json"
    if not meta_path.exists():
        raise FileNotFoundError(f"--terrain-dir: {meta_path}: no such file (make the directory "
                                "with dmirl terrain build)")
    if image is None:
        raise ValueError("--image: needed with --terrain-dir (the directory holds no image)")
    meta = json.loads(meta_path.read_text())
    H, W, cell = int(meta["height"]), int(meta["width"]), int(meta["cell"])
    feat = d / "features_small.npy"
    if not feat.exists():
        raise FileNotFoundError(f"--terrain-dir: {feat}: no such file")
    Phi = np.load(feat, allow_pickle=False)
    reward_path = d / "cell_reward.csv"
    truth = read_cell_rewards(reward_path, H, W) if reward_path.exists() else None
    img = read_image(image)
    if img.shape[:2] != (H * cell, W * cell):
        img = img[:H * cell, :W * cell]
        if img.shape[:2] != (H * cell, W * cell):
            raise ValueError(f"--image: {image} is smaller than {W} x {H} cells of {cell} px")
    return {"image": img, "features": Phi, "height": H, "width": W, "cell": cell,
            "gamma": float(meta.get("gamma", 0.95)), "true_reward": truth,
            "terrain_name": meta.get("name")}


def _import(args) -> int:
    _need_extra()
    from .. import io as dio
    from ..judge.storage import Storage, mask_url
    from ..judge.study import Study

    storage = Storage(_db(args))
    try:
        study = Study(storage)
        trajs, ids = dio.read_trajectories(args.trajectories, n_states=study.Phi.shape[0])
        golds: list[float | None] = [None] * len(ids)
        if args.gold_scores:
            rows, scores, _ = dio.read_scores(args.gold_scores, ids)
            if len(set(rows.tolist())) != rows.size:
                raise ValueError(f"--gold-scores: {args.gold_scores}: a trajectory has two "
                                 "reference scores")
            for r, v in zip(rows.tolist(), scores.tolist()):
                golds[r] = study.scale.check(v) if study.scale.kind == "points" else float(v)
        n = storage.add_trajectories(ids, [list(t) for t in trajs], golds, origin="imported")
        print(f"added {n} trajectories ({sum(g is not None for g in golds)} gold) to "
              f"{mask_url(_db(args))}")
    finally:
        storage.close()
    return 0


def _invite(args) -> int:
    _need_extra()
    from ..judge.storage import Storage

    storage = Storage(_db(args))
    try:
        if args.admin:
            print(f"  admin: {args.base_url.rstrip('/')}/join/{storage.add_admin()}")
        else:
            start = len(storage.judges()) + 1
            _print_links(storage, _names(args.names, args.judges, start), args.base_url,
                         admin=False)
    finally:
        storage.close()
    return 0


def _is_loopback(host: str) -> bool:
    from ..judge.serving import is_loopback

    return is_loopback(host)


def _serve(args) -> int:
    _need_extra()
    import os

    import uvicorn

    from ..judge.serving import OPTIONS_ENV, ServeOptions
    from ..judge.storage import Storage, mask_url

    db = _db(args)
    opts = ServeOptions(db=db, host=args.host, port=args.port, strategy=args.strategy,
                        seed=args.seed, secure_cookies=args.secure_cookies,
                        insecure_http=args.insecure_http, base_url=args.base_url,
                        root_path=args.root_path,
                        access_log=None if args.access_log == "off" else args.access_log,
                        session_ttl=args.session_ttl, workers=args.workers,
                        loop=args.loop).checked()
    st = Storage(db)  # a missing or foreign database fails here, in plain words
    try:
        if opts.loop:
            from ..judge.loop import check_loop_study

            check_loop_study(st.config())
    finally:
        st.close()
    if not _is_loopback(args.host) and not args.secure_cookies:
        print(f"warning: --host {args.host} with --insecure-http: session cookies travel "
              "in clear text", file=sys.stderr)
    print(f"dmirl judge: serving {mask_url(db)} at {opts.base_url} (bound to "
          f"{args.host}:{args.port}, {opts.workers} worker{'s' * (opts.workers > 1)}; open "
          "the invitation links printed by dmirl judge init)", flush=True)
    os.environ[OPTIONS_ENV] = opts.to_env()
    uvicorn.run("dmirl.judge.serving:app_from_env", factory=True, host=args.host,
                port=args.port, workers=opts.workers, log_level="warning", access_log=False,
                proxy_headers=True, forwarded_allow_ips=args.forwarded_allow_ips)
    return 0


def _export(args) -> int:
    _need_extra()
    from ..judge.export import export_study, export_targets
    from ..judge.snapshot import agreement_of, calibrated_values, snapshot
    from ..judge.storage import Storage
    from ..judge.study import Study
    from ..ratings.agreement import agreement_lines

    # every output path is checked before the study is opened or calibrated
    export_targets(args.out, trajectories=args.trajectories, features=args.features,
                   psi=args.psi)
    storage = Storage(_db(args))
    try:
        values = None
        if args.calibration != "raw":
            study = Study(storage)
            values, note = calibrated_values(snapshot(storage), args.calibration, study.scale)
            print(f"calibration: {note}")
        info = export_study(storage, args.out, values=values, trajectories=args.trajectories,
                            features=args.features, psi=args.psi)
        agreement = agreement_of(snapshot(storage))
    finally:
        storage.close()
    print(f"wrote {info['n_scores']} scores to {info['scores']} and {info['n_cant_judge']} "
          f"can't-judge records to {info['cant_judge']}")
    for key in ("trajectories", "features", "psi"):
        if key in info:
            print(f"wrote {key} to {info[key]}")
    print("agreement of the raw scores:")
    for line in agreement_lines(agreement):
        print("  " + line)
    return 0


def _status(args) -> int:
    _need_extra()
    import json

    from ..judge.storage import Storage, mask_url
    from ..judge.study import Study

    storage = Storage(_db(args))
    try:
        info = storage.status(Study(storage).quota())
    finally:
        storage.close()
    if args.json:
        print(json.dumps(info, indent=2, sort_keys=True))
        return 0
    j, lz = info["judges"], info["leases"]
    print(f"study {mask_url(_db(args))}: {info['state']}, calibration {info['calibration']}")
    print(f"judges: {j['total']} ({j['done']} done, {j['in_progress']} in progress, "
          f"{j['not_started']} not started, {j['revoked']} revoked, {j['flagged']} flagged)")
    print("trajectories by number of scores: " + (", ".join(
        f"{n} scores: {c}" for n, c in info["trajectories_by_scores"].items()) or "none"))
    print(f"leases: {lz['held']} held, {lz['expiring']} ending within "
          f"{lz['expiring_within_s']:g} s")
    fit = info["last_fit"]
    if fit is None:
        print("last fit: none yet (serve the study; it refits as scores come in)")
    else:
        print(f"last fit: #{fit['fit_no']} on {fit['n_scores']} scores ({fit['calibration']})"
              + (f", error: {fit['error']}" if fit.get("error") else ""))
    from ..ratings.agreement import agreement_lines

    agreement = info["agreement"]
    if not agreement:
        print("agreement: none yet")
    else:
        print(f"agreement (fit #{fit['fit_no']}):")
        for line in agreement_lines(agreement):
            print("  " + line)
    return 0


def _set_state(args) -> int:
    _need_extra()
    from ..judge.storage import Storage

    storage = Storage(_db(args))
    try:
        storage.set_study_state(args.state)
    finally:
        storage.close()
    print({"paused": "paused: judges keep their claims and get no new task (resume with "
                     "dmirl judge resume)",
           "open": "open: judges get tasks again",
           "closed": "closed: judges see the completion page; no answer is taken"}[args.state])
    return 0


def _revoke(args) -> int:
    _need_extra()
    from ..judge.storage import Storage

    storage = Storage(_db(args))
    try:
        if args.admin:
            n = storage.revoke_admins()
            print(f"revoked every admin link; {n} admin session(s) ended (a new link: "
                  "dmirl judge invite --admin)")
        else:
            n = storage.revoke_judge(args.judge)
            print(f"revoked judge {args.judge}: the link no longer works, {n} session(s) "
                  "ended, unfinished claims went back to the pool; the scores stay")
    finally:
        storage.close()
    return 0
