"""``dmirl judge init --env``, ``import-episodes`` and ``simulate``: episode studies of any
Gymnasium environment, and synthetic judges through a running server (docs/judge.md,
"Episode studies"). A door: the work is in :mod:`dmirl.judge.episode_study` and
:mod:`dmirl.judge.simulate`.
"""

from __future__ import annotations

import json
from pathlib import Path

from ._judge_common import (
    _db,
    _db_option,
    _names,
    _need_extra,
    _open_new,
    _print_links,
    _protocol,
)

__all__ = ["add_init_options", "init_episodes", "register"]


def add_init_options(i) -> None:
    """The episode options of ``dmirl judge init``."""
    g = i.add_argument_group("episode studies (docs/judge.md, \"Episode studies\")")
    g.add_argument("--env", metavar="ENV_ID", default=None,
                   help="a Gymnasium environment (FrozenLake-v1, Taxi-v4, CartPole-v1, ...): "
                        "the study's items are its episodes, shown as video")
    g.add_argument("--env-kwargs", metavar="JSON", default=None,
                   help="keyword arguments of gymnasium.make, as a JSON object")
    g.add_argument("--episodes", type=int, default=40, metavar="N",
                   help="episodes to score (default 40)")
    g.add_argument("--policy", default="random", metavar="random|module:attr",
                   help="who acts: the random policy (default), or a callable obs -> "
                        "action / an object with predict(obs) (an SB3 model)")
    g.add_argument("--features", default=None, metavar="module:attr", dest="env_features",
                   help="phi: a callable obs -> (k,) features (default one-hot for Discrete "
                        "observations; required for Box ones)")
    g.add_argument("--max-steps", type=int, default=None, metavar="T",
                   help="steps per episode at most (default the env's time limit)")
    g.add_argument("--gamma", type=float, default=0.99, help="discount of psi (default 0.99)")


def _env_kwargs(text):
    if text is None:
        return {}
    try:
        kw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"--env-kwargs: not JSON ({exc})") from None
    if not isinstance(kw, dict):
        raise ValueError("--env-kwargs: expected a JSON object such as "
                         "'{\"is_slippery\": false}'")
    return kw


def _features(env, spec, option="--features"):
    """``(feature_fn for collect, (nS, k) state features or None, start state)``."""
    import numpy as np
    from gymnasium import spaces

    from ..integrations.episodes import features_of
    from ..judge.episode_study import load_callable

    space = env.observation_space
    fn = None if spec is None else load_callable(spec, option)
    if fn is not None and not callable(fn):
        raise ValueError(f"{option}: {spec} is not callable (expected obs -> (k,) features)")
    if isinstance(space, spaces.Discrete):
        n, s0 = int(space.n), int(space.start)
        if fn is None:
            return None, np.eye(n), s0
        return fn, features_of(fn, [s0 + s for s in range(n)], " (state features)"), s0
    if fn is None:
        raise ValueError(f"--features: required for the {type(space).__name__} observation "
                         f"space of {env.spec.id if env.spec else 'the environment'} (give a "
                         "module:attr callable obs -> (k,) features; one-hot features exist "
                         "only for Discrete observations)")
    return fn, None, None


def _env_facts(env, state_features):
    """``(true_reward or None, grid or None, fps)`` of an environment."""
    true_reward = grid = None
    if state_features is not None:
        try:
            from ..integrations.gym import entering_rewards

            true_reward = entering_rewards(env)
        except (ValueError, AttributeError, TypeError):
            true_reward = None
        desc = getattr(env.unwrapped, "desc", None)
        if desc is not None and getattr(desc, "size", 0) == state_features.shape[0]:
            grid = tuple(desc.shape)
        if true_reward is not None and state_features.shape[0] != true_reward.shape[0]:
            true_reward = None
    fps = min(float(env.metadata.get("render_fps") or 30), 30.0)
    return true_reward, grid, fps


def init_episodes(args) -> int:
    """``dmirl judge init --env ENV_ID ...``: an episode study."""
    from ..judge.episode_study import (
        episode_instructions,
        load_callable,
        make_env,
        study_from_episodes,
    )
    from ..judge.scale import parse_scale
    from ..judge.storage import mask_url
    from ..judge.study import Study

    scale = parse_scale(args.scale)
    if args.judges is None:
        args.judges = 0 if args.open_link else 5
    if args.episodes < 1 or args.judges < 0 or args.gold < 0:
        raise ValueError("--episodes must be >= 1, --judges and --gold >= 0")
    if args.max_steps is not None and args.max_steps < 1:
        raise ValueError(f"--max-steps: must be >= 1, got {args.max_steps}")
    names = _names(args.names, args.judges)
    consent = args.consent_file.read_text() if args.consent_file else None
    protocol, open_token = _protocol(args, scale)
    protocol.setdefault("instructions_md", episode_instructions(scale, args.env))
    kwargs = _env_kwargs(args.env_kwargs)
    env = make_env(args.env, kwargs)  # first: a clear error without the gym extra
    from ..integrations.gym import record

    fn, state_features, s0 = _features(env, args.env_features)
    policy = "random" if args.policy == "random" else load_callable(args.policy, "--policy")
    need = args.anchors + args.practice
    candidates = 6 * need
    total = args.episodes + args.gold + candidates
    episodes, frames = record(env, policy, total, fn, args.gamma, rng=args.seed,
                              max_steps=args.max_steps)
    true_reward, grid, fps = _env_facts(env, state_features)
    env.close()
    opts = dict(title=args.title, lease_seconds=args.lease, undo_window=args.undo_window,
                gold_rate=args.gold_rate, consent_text=consent,
                param_names=[x.strip() for x in args.params.split(",") if x.strip()],
                completion_code=args.completion_code, tasks_per_judge=args.tasks_per_judge,
                min_view=args.min_view, protocol=protocol)
    env_info = {"env_id": args.env, "env_kwargs": kwargs, "features": args.env_features,
                "policy": args.policy, "max_steps": args.max_steps, "fps": fps}
    storage = _open_new(_db(args))
    try:
        info = study_from_episodes(
            storage, episodes, frames, scale=scale, k=args.raters_per_trajectory,
            env=env_info, state_features=state_features, start_state=s0 or 0,
            gold=args.gold, candidates=candidates, anchors=args.anchors,
            practice=args.practice, true_reward=true_reward, grid=grid, **opts)
        storage.set_config("n_judges_planned", args.max_judges or len(names))
        study = Study(storage)
        n_frames = sum(len(f) for f in frames[:args.episodes + args.gold])
        print(f"episode study of {args.env} in {mask_url(_db(args))}: {info['n']} episodes "
              f"({info['gold']} gold, {n_frames} frames), {args.raters_per_trajectory} raters "
              f"each, scale {scale.describe()}, {study.quota()} tasks per judge"
              + (f", {info['anchors']} examples, {info['practice']} practice"
                 if need else ""))
        if open_token is not None:
            from ..judge.links import absolute

            print("open study link (one for everybody):")
            print(f"  {absolute(args.base_url, '/study/' + open_token)}")
        print("invitation links (send one to each judge; the admin link is for you):"
              if names else "admin link (for you):")
        _print_links(storage, names, args.base_url)
        print(f"serve it: dmirl judge serve --db {mask_url(_db(args))}")
    finally:
        storage.close()
    return 0


def register(jsub) -> None:
    """``import-episodes`` and ``simulate`` under ``dmirl judge``."""
    ie = jsub.add_parser(
        "import-episodes", help="add episodes recorded elsewhere to an episode study",
        description="Add episodes saved by imitation (an .npz or a HuggingFace datasets "
                    "directory, the layouts dmirl.integrations reads) to a study made with "
                    "dmirl judge init --env. Frames come from the file (an npz key or a "
                    "dataset column 'frames', one per observation) or, for toy-text "
                    "environments, are rendered from the observations.")
    ie.add_argument("file", type=Path, help="the episodes (.npz or a datasets directory)")
    _db_option(ie)
    ie.set_defaults(func=_import_episodes)

    sm = jsub.add_parser(
        "simulate", help="synthetic judges through a running server's HTTP API",
        description="Pilot a study before paying anyone: N synthetic judges join, consent, "
                    "answer the practice, and score their share through the running "
                    "server's API exactly as browsers do, with the project's judge models "
                    "(multiplicative noise, quantisation, a per-judge affine bias).")
    _db_option(sm)
    sm.add_argument("--url", default="http://127.0.0.1:8000", help="the running server")
    sm.add_argument("--judges", type=int, default=3, help="synthetic judges (default 3)")
    sm.add_argument("--noise", type=float, default=0.25, metavar="ETA",
                    help="multiplicative noise level eta (default 0.25)")
    sm.add_argument("--bins", type=int, default=None, metavar="B",
                    help="quantise into B bins of the scale (default: the scale's own values)")
    sm.add_argument("--bias", type=float, default=0.0, metavar="SD",
                    help="per-judge affine bias: slope exp(N(0, SD)), offset N(0, SD) x the "
                         "scale's span (default 0)")
    sm.add_argument("--cant-judge-rate", type=float, default=0.0, metavar="P",
                    help="share of tasks answered with can't judge (default 0)")
    sm.add_argument("--seed", type=int, default=0, help="seed of the judges (default 0)")
    sm.add_argument("--pause", type=float, default=None, metavar="SECONDS",
                    help="seconds a judge watches before scoring (default the study's "
                         "--min-view)")
    sm.set_defaults(func=_simulate)


def _import_episodes(args) -> int:
    _need_extra()
    from ..judge.episode_import import import_episodes
    from ..judge.storage import Storage, mask_url

    storage = Storage(_db(args))
    try:
        n, frames = import_episodes(storage, args.file)
    finally:
        storage.close()
    print(f"added {n} episodes ({frames}) to {mask_url(_db(args))}")
    return 0


def _simulate(args) -> int:
    _need_extra()
    from ..judge.simulate import simulate_judges
    from ..judge.storage import Storage

    if args.judges < 1:
        raise ValueError(f"--judges: must be >= 1, got {args.judges}")
    if not 0.0 <= args.cant_judge_rate < 1.0:
        raise ValueError(f"--cant-judge-rate: must lie in [0, 1), got {args.cant_judge_rate}")
    storage = Storage(_db(args))
    try:
        report = simulate_judges(storage, args.url, n_judges=args.judges, eta=args.noise,
                                 bins=args.bins, bias=args.bias,
                                 cant_judge_rate=args.cant_judge_rate, rng=args.seed,
                                 pause=args.pause, log=print)
    finally:
        storage.close()
    print(f"{report['n_scores']} scores, {report['n_cant_judge']} can't judge, "
          f"{report['n_practice']} practice answers from {args.judges} judges; "
          f"study {'complete' if report['complete'] else 'not complete'}")
    return 0 if not report["errors"] else 1
