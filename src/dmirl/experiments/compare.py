"""``dmirl compare``: DM-IRL against the baselines on identical trajectories and judges.

A comparison is data (``configs/compare/*.toml``, read into
:class:`CompareConfig`): a list of *protocols*, each a figure config of
:mod:`dmirl.experiments.config` with its levels, counts and trials replaced,
and a list of *methods* (DM-IRL variants and the :mod:`dmirl.baselines`).

Same trajectories, same judges, same f
--------------------------------------
Trial ``t`` of a protocol is seeded exactly like trial ``t`` of its figure
(:func:`dmirl.experiments.trial_seed`, nested design): the trial draws
``max(counts)`` trajectories once (demonstrators round robin, the same
streams as the runner), the judge's noise at every level comes from the same
stream as the figure's, and the run with n trajectories uses the first n.
Every method of a trial sees these trajectories and these scores; all
learned rewards of a trial are scored in one batched
:func:`dmirl.learning_score` on the figure's evaluation MDP. So the DM-IRL l2
rows of protocol ``noise`` are the Fig. 1c CSV's rows for those cells (a test
checks it).

Methods (``kind``)
------------------
``dmirl`` (:class:`dmirl.DMIRL`; keys ``method``, ``alpha``,
``column_scaling``), ``maxent`` (:class:`dmirl.baselines.MaxEntIRL` on the
learner's MDP of the training states; scores ignored, so one fit per
(trial, n) serves every level), ``filtered_maxent``
(:class:`~dmirl.baselines.ScoreFilteredMaxEnt`, key ``top_fraction``),
``bradley_terry`` (:class:`~dmirl.baselines.BradleyTerry`, key ``C``),
``ordinal`` (:class:`~dmirl.baselines.OrdinalRegression`, keys
``n_classes``, ``alpha``; under a quantising judge the judge's bins are the
classes). A method may list ``protocols = [...]`` to run only there.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
import warnings
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from .._outdir import OutputDir
from ..estimators import DMIRL
from ..evaluation import learning_score
from ..ratings import multiplicative_noise, quantise
from ..trajectories import TrajectorySet, discounted_visitation, rollout, visitation_feature_sums
from . import runner as _runner
from .config import ConfigError, ExperimentConfig, TrialConfig, load_config
from .runner import ExperimentContext, build_context, trial_seed

try:  # Python >= 3.11
    import tomllib as _toml
except ModuleNotFoundError:  # pragma: no cover
    import tomli as _toml

__all__ = [
    "COMPARE_COLUMNS",
    "CompareConfig",
    "CompareResult",
    "MethodConfig",
    "ProtocolConfig",
    "check_output_dir",
    "load_compare_config",
    "markdown_report",
    "parse_compare_config",
    "plot_protocol",
    "run_compare",
    "trial_trajectories",
    "write_compare_outputs",
]

COMPARE_COLUMNS = ("protocol", "method", "condition", "level", "n_trajectories", "trial",
                   "seed", "f", "f_train")

_KINDS = {
    "dmirl": ("method", "alpha", "column_scaling", "tol", "max_iter"),
    "maxent": ("l2", "feature_scaling", "tol"),
    "filtered_maxent": ("top_fraction", "l2", "feature_scaling", "tol"),
    "bradley_terry": ("C",),
    "ordinal": ("n_classes", "alpha"),
}


# ---------------------------------------------------------------------------
# configuration (data)


@dataclass(frozen=True)
class MethodConfig:
    """One method of a comparison: a display name, a kind and its parameters."""

    name: str
    kind: str
    params: Mapping = field(default_factory=dict)
    protocols: tuple | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.strip():
            raise ConfigError(f"method.name: must be a non-empty string, got {self.name!r}")
        if self.kind not in _KINDS:
            raise ConfigError(f"method {self.name!r}: kind must be one of "
                              f"{tuple(_KINDS)}, got {self.kind!r}")
        unknown = sorted(set(self.params) - set(_KINDS[self.kind]))
        if unknown:
            raise ConfigError(f"method {self.name!r}: unknown key(s) {unknown} for kind "
                              f"{self.kind!r}; allowed: {list(_KINDS[self.kind])}")
        object.__setattr__(self, "params", dict(self.params))
        if self.protocols is not None:
            object.__setattr__(self, "protocols", tuple(self.protocols))

    def runs_in(self, protocol: str) -> bool:
        return self.protocols is None or protocol in self.protocols


@dataclass(frozen=True)
class ProtocolConfig:
    """A protocol: a figure config with levels, counts and trials replaced."""

    name: str
    figure: str
    levels: tuple | None = None
    counts: tuple | None = None
    trials: int | None = None
    features: str | None = None
    title: str = ""

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ConfigError(f"protocol.name: must be a short identifier, got {self.name!r}")
        for key in ("levels", "counts"):
            val = getattr(self, key)
            if val is not None:
                if not isinstance(val, (list, tuple)) or not val:
                    raise ConfigError(f"protocol {self.name}: {key} must be a non-empty "
                                      f"list, got {val!r}")
                object.__setattr__(self, key, tuple(val))

    def experiment(self, terrain: str | None = None, trials: int | None = None,
                   seed: int | None = None) -> ExperimentConfig:
        """The figure config this protocol runs (seeding as the figure's)."""
        cfg = load_config(self.figure)
        judge = cfg.judge if self.levels is None else dataclasses.replace(
            cfg.judge, levels=self.levels)
        traj = cfg.trajectories if self.counts is None else dataclasses.replace(
            cfg.trajectories, counts=self.counts)
        terr = cfg.terrain if self.features is None else dataclasses.replace(
            cfg.terrain, features=self.features)
        cfg = cfg.replace(judge=judge, trajectories=traj, terrain=terr)
        if self.trials is not None:
            cfg = cfg.replace(trials=TrialConfig(count=self.trials, seed=cfg.trials.seed))
        if not cfg.trajectories.nested:
            raise ConfigError(f"protocol {self.name}: figure {self.figure} is not nested; "
                              "compare needs the nested design (one trajectory draw per trial)")
        return cfg.with_overrides(terrain=terrain, trials=trials, seed=seed)


@dataclass(frozen=True)
class CompareConfig:
    """A comparison: protocols x methods (see ``configs/compare/compare.toml``)."""

    name: str
    protocols: tuple
    methods: tuple
    title: str = ""
    quick: Mapping | None = None

    def __post_init__(self):
        if not self.protocols:
            raise ConfigError("[[protocol]]: at least one protocol is required")
        if not self.methods:
            raise ConfigError("[[method]]: at least one method is required")
        names = [p.name for p in self.protocols]
        if len(set(names)) != len(names):
            raise ConfigError(f"[[protocol]]: duplicate names in {names}")
        mnames = [m.name for m in self.methods]
        if len(set(mnames)) != len(mnames):
            raise ConfigError(f"[[method]]: duplicate names in {mnames}")
        for m in self.methods:
            for p in m.protocols or ():
                if p not in names:
                    raise ConfigError(f"method {m.name!r}: unknown protocol {p!r} "
                                      f"(protocols: {names})")

    def quick_version(self) -> CompareConfig:
        """Smoke-run version: the ``[quick]`` trials and counts in every protocol."""
        q = dict(self.quick or {})
        trials = q.get("trials", 2)
        protos = []
        for p in self.protocols:
            counts = p.counts
            if "counts" in q and counts is not None and len(counts) > 1:
                counts = tuple(q["counts"])
            protos.append(dataclasses.replace(p, counts=counts,
                                              trials=min(trials, p.trials or trials)))
        return dataclasses.replace(self, protocols=tuple(protos))

    def select(self, protocols=None, methods=None) -> CompareConfig:
        """A copy restricted to some protocols and/or methods (by name)."""
        cfg = self
        if protocols:
            known = [p.name for p in cfg.protocols]
            bad = [p for p in protocols if p not in known]
            if bad:
                raise ConfigError(f"protocols: unknown {bad}; known: {known}")
            cfg = dataclasses.replace(cfg, protocols=tuple(p for p in cfg.protocols
                                                           if p.name in protocols))
        if methods:
            known = [m.name for m in cfg.methods]
            bad = [m for m in methods if m not in known]
            if bad:
                raise ConfigError(f"methods: unknown {bad}; known: {known}")
            cfg = dataclasses.replace(cfg, methods=tuple(m for m in cfg.methods
                                                         if m.name in methods))
        keep = {p.name for p in cfg.protocols}
        cfg = dataclasses.replace(cfg, methods=tuple(
            dataclasses.replace(m, protocols=tuple(p for p in m.protocols if p in keep))
            if m.protocols is not None else m for m in cfg.methods))
        return cfg


def parse_compare_config(raw: Mapping) -> CompareConfig:
    """A :class:`CompareConfig` from a parsed TOML mapping (errors name the key)."""
    if not isinstance(raw, Mapping):
        raise ConfigError(f"config: expected a mapping, got {type(raw).__name__}")
    allowed = ("name", "title", "protocol", "method", "quick")
    unknown = sorted(set(raw) - set(allowed))
    if unknown:
        raise ConfigError(f"config: unknown key(s) {unknown}; allowed: {list(allowed)}")
    protos = []
    for i, p in enumerate(raw.get("protocol", [])):
        keys = ("name", "figure", "levels", "counts", "trials", "features", "title")
        bad = sorted(set(p) - set(keys))
        if bad:
            raise ConfigError(f"[[protocol]] #{i}: unknown key(s) {bad}; allowed: {list(keys)}")
        for need in ("name", "figure"):
            if need not in p:
                raise ConfigError(f"[[protocol]] #{i}: missing required key {need!r}")
        protos.append(ProtocolConfig(**p))
    methods = []
    for i, m in enumerate(raw.get("method", [])):
        m = dict(m)
        for need in ("name", "kind"):
            if need not in m:
                raise ConfigError(f"[[method]] #{i}: missing required key {need!r}")
        name, kind = m.pop("name"), m.pop("kind")
        protocols = m.pop("protocols", None)
        methods.append(MethodConfig(name, kind, m, protocols))
    if "name" not in raw:
        raise ConfigError("config: missing required key 'name'")
    quick = raw.get("quick")
    if quick is not None:
        bad = sorted(set(quick) - {"trials", "counts"})
        if bad:
            raise ConfigError(f"[quick]: unknown key(s) {bad}; allowed: ['counts', 'trials']")
    return CompareConfig(name=raw["name"], title=raw.get("title", ""),
                         protocols=tuple(protos), methods=tuple(methods),
                         quick=dict(quick) if quick is not None else None)


def load_compare_config(name_or_path="compare") -> CompareConfig:
    """Load a shipped comparison (``"compare"``) or any TOML file by path."""
    path = Path(str(name_or_path))
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise FileNotFoundError(f"config: no such file {path}")
        text = path.read_text(encoding="utf-8")
    else:
        res = resources.files("dmirl.experiments") / "configs" / "compare" / \
            f"{name_or_path}.toml"
        if not res.is_file():
            raise ConfigError(f"config: unknown comparison {name_or_path!r}")
        text = res.read_text(encoding="utf-8")
    try:
        raw = _toml.loads(text)
    except _toml.TOMLDecodeError as exc:
        raise ConfigError(f"config {name_or_path}: invalid TOML: {exc}") from None
    return parse_compare_config(raw)


# ---------------------------------------------------------------------------
# one trial


def trial_trajectories(ctx: ExperimentContext, n: int, length: int,
                       ss: np.random.SeedSequence) -> TrajectorySet:
    """The n trajectories of a trial, demonstrators round robin (trajectory i
    from ``demonstrators[i % D]``), drawn from the same streams as the
    figures' runner: child d of ``ss.spawn(D)`` drives demonstrator d."""
    demos = ctx.demonstrators
    D = len(demos)
    streams = ss.spawn(D)
    parts = []
    for d, (demo, child) in enumerate(zip(demos, streams)):
        count = len(range(d, n, D))
        if count:
            parts.append(rollout(demo.mdp, demo.policy, count, length,
                                 rng=np.random.default_rng(child)))
        else:
            parts.append(None)
    if D == 1:
        return parts[0]
    order = np.concatenate([np.arange(d, n, D) for d in range(D)])
    inverse = np.empty(n, dtype=np.int64)
    inverse[order] = np.arange(n)
    used = [p for p in parts if p is not None]
    states = np.concatenate([p.states for p in used])
    actions = np.concatenate([p.actions for p in used])
    lengths = np.concatenate([p.lengths for p in used])
    joined = TrajectorySet(states, np.concatenate([[0], np.cumsum(lengths)]), actions,
                           demos[0].mdp.n_states)
    return joined.subset(inverse)


def _word(text: str) -> int:
    # the runner's seeding words (runner.trial_seed and its noise streams)
    return zlib.crc32(text.encode("utf-8"))


def _level_word(level) -> int:
    return int(round(float(level) * 1_000_000))


def _noise_rng(seed: int, condition: str, level) -> np.random.Generator:
    """The judge-noise stream of the runner for (trial seed, condition, level)."""
    return np.random.default_rng(
        np.random.SeedSequence([seed, 1, _word(condition), _level_word(level)]))


def _possible_range(ctx, length, gamma):
    horizon = (1.0 - gamma ** length) / (1.0 - gamma)
    return float(ctx.train_reward.min()) * horizon, float(ctx.train_reward.max()) * horizon


def _judged(cfg: ExperimentConfig, ctx, v_true, level, n, rng_scores):
    """Scores of the first n trajectories at one level (the figures' judge)."""
    if cfg.judge.condition == "eta":
        return rng_scores[:n]
    if cfg.judge.bin_range == "possible":
        lo, hi = _possible_range(ctx, cfg.trajectories.length, cfg.terrain.gamma)
        return quantise(v_true[:n], int(level), lo, hi)
    return quantise(v_true[:n], int(level))


@dataclass(frozen=True, eq=False)
class _ProtocolData:
    """What one protocol's trials need, shipped to the workers."""

    protocol: ProtocolConfig
    config: ExperimentConfig
    context: ExperimentContext
    learner_mdp: object


def _learner_mdp(cfg: ExperimentConfig, ctx: ExperimentContext, terrain=None):
    """The learner's own MDP over the training states (MaxEnt's soft VI runs there)."""
    if cfg.terrain.split == "halves":
        t = _runner.load_terrain(cfg.terrain.name, cfg.terrain.gamma) if terrain is None \
            else terrain
        mdp = t.split_halves()[0].mdp
    else:
        mdp = ctx.demonstrators[0].mdp
    if mdp.gamma != cfg.terrain.gamma:
        mdp = mdp.with_gamma(cfg.terrain.gamma)
    return mdp


def _make(method: MethodConfig, data: _ProtocolData, condition: str):
    from .. import baselines as bl
    p = method.params
    if method.kind == "dmirl":
        return DMIRL(method=p.get("method", "l2"), alpha=p.get("alpha", 1e-3),
                     column_scaling=p.get("column_scaling", "auto"), tol=p.get("tol", 1e-6),
                     max_iter=p.get("max_iter", 1000), warn_rank=False, warm_start=True)
    if method.kind in ("maxent", "filtered_maxent"):
        kw = dict(mdp=data.learner_mdp, features=data.context.train_features,
                  l2=p.get("l2", 1e-3), feature_scaling=p.get("feature_scaling", "none"),
                  tol=p.get("tol", 1e-7), warm_start=True)
        if method.kind == "maxent":
            return bl.MaxEntIRL(**kw)
        return bl.ScoreFilteredMaxEnt(top_fraction=p.get("top_fraction", 0.5), **kw)
    if method.kind == "bradley_terry":
        return bl.BradleyTerry(C=p.get("C", 1.0))
    n_classes = None if condition == "bins" else p.get("n_classes", 5)
    return bl.OrdinalRegression(n_classes=n_classes, alpha=p.get("alpha", 1e-3),
                                warm_start=True)


def _protocol_trial(data: _ProtocolData, methods: tuple, trial: int):
    """Rows ``(protocol, method, condition, level, n, trial, seed, f, f_train)``
    of one trial and the seconds each method spent fitting. ``f_train`` is f
    in the learner's MDP of the training states (equal to f without a split)."""
    from threadpoolctl import threadpool_limits

    # Tiny dense problems: BLAS threads only contend (5x slower on a busy machine).
    with threadpool_limits(1):
        return _protocol_trial_body(data, methods, trial)


def _protocol_trial_body(data: _ProtocolData, methods: tuple, trial: int):
    from ..baselines import (
        MaxEntConvergenceWarning,
        MaxEntIRL,
        OrdinalConvergenceWarning,
        top_fraction_indices,
    )

    cfg, ctx, proto = data.config, data.context, data.protocol
    gamma, length = cfg.terrain.gamma, cfg.trajectories.length
    counts, levels, cond = cfg.trajectories.counts, cfg.judge.levels, cfg.judge.condition
    seed = trial_seed(cfg, trial)
    traj = trial_trajectories(ctx, counts[-1], length, np.random.SeedSequence([seed, 0]))
    Z = discounted_visitation(traj, ctx.demonstrators[0].mdp.n_states, gamma)
    M = visitation_feature_sums(Z, ctx.train_features)
    v_true = np.asarray(Z @ ctx.train_reward).ravel()
    noisy = {lv: (multiplicative_noise(v_true, float(lv), _noise_rng(seed, cond, lv))
                  if cond == "eta" else None) for lv in levels}
    active = [m for m in methods if m.runs_in(proto.name)]
    keys, W = [], []
    seconds = {m.name: 0.0 for m in active}
    cpu = {m.name: 0.0 for m in active}
    fits = {m.name: 0 for m in active}
    score_free = {}
    # Score-filtered MaxEnt on a kept set already fitted in this trial (another
    # level or n with the same top trajectories) is that same fit: reuse it.
    by_kept = {}
    inners = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MaxEntConvergenceWarning)
        warnings.simplefilter("ignore", OrdinalConvergenceWarning)
        warnings.simplefilter("ignore", UserWarning)
        for m in active:
            if m.kind == "maxent":
                est = _make(m, data, cond)
                t0, c0 = time.perf_counter(), time.process_time()
                for n in counts:
                    est.fit(traj.subset(np.arange(n)))
                    score_free[(m.name, n)] = est.coef_.copy()
                    fits[m.name] += 1
                seconds[m.name] += time.perf_counter() - t0
                cpu[m.name] += time.process_time() - c0
        for level in levels:
            models = {m.name: _make(m, data, cond) for m in active if m.kind != "maxent"}
            for n in counts:
                v = _judged(cfg, ctx, v_true, level, n, noisy[level])
                for m in active:
                    if m.kind == "maxent":
                        w = score_free[(m.name, n)]
                    else:
                        est = models[m.name]
                        t0, c0 = time.perf_counter(), time.process_time()
                        if m.kind == "filtered_maxent":
                            kept = top_fraction_indices(v, est.top_fraction)
                            key = (m.name, tuple(sorted(kept.tolist())))
                            if key not in by_kept:
                                # one warm-started MaxEnt per level: the next kept set
                                # starts from the last optimum (same optimum, fewer steps)
                                inner = inners.setdefault((m.name, level), MaxEntIRL(
                                    **{k: val for k, val in est.get_params().items()
                                       if k != "top_fraction"}))
                                by_kept[key] = inner.fit(traj.subset(kept)).coef_.copy()
                                fits[m.name] += 1
                            w = by_kept[key]
                        else:
                            est.fit(M[:n], v)
                            fits[m.name] += 1
                            w = est.coef_.copy()
                        seconds[m.name] += time.perf_counter() - t0
                        cpu[m.name] += time.process_time() - c0
                    keys.append((m.name, level, n))
                    W.append(w)
    Phi = ctx.eval_features
    Wm = np.column_stack(W)
    sub = Phi.toarray() if sp.issparse(Phi) else np.asarray(Phi, dtype=np.float64)
    t0 = time.perf_counter()
    f = np.atleast_1d(learning_score(ctx.eval_mdp, ctx.eval_reward, sub @ Wm))
    if cfg.terrain.split == "halves":
        # f in the learner's own MDP of the demonstration half: in-domain, no transfer
        PhiT = ctx.train_features
        subT = PhiT.toarray() if sp.issparse(PhiT) else np.asarray(PhiT, dtype=np.float64)
        f_train = np.atleast_1d(learning_score(data.learner_mdp, ctx.train_reward, subT @ Wm))
    else:
        f_train = f
    eval_seconds = time.perf_counter() - t0
    rows = [(proto.name, name, cond, level, int(n), int(trial), int(seed), float(fi),
             float(ft)) for (name, level, n), fi, ft in zip(keys, f, f_train)]
    return rows, seconds, fits, eval_seconds, cpu


# ---------------------------------------------------------------------------
# the sweep


@dataclass(frozen=True, eq=False)
class CompareResult:
    """Rows of a comparison plus floors, roofs and timing.

    Attributes
    ----------
    config : CompareConfig
    rows : list of tuples in :data:`COMPARE_COLUMNS` order
    baselines : dict protocol -> {"floor", "roof", ("roof_transfer")}
    experiments : dict protocol -> ExperimentConfig actually run
    wall_time : float
    method_seconds : dict method -> wall seconds spent fitting (summed over workers;
        ``info["method_cpu_seconds"]`` has the CPU seconds, which a busy machine
        inflates less)
    method_fits : dict method -> number of fits
    info : dict
    """

    config: CompareConfig
    rows: list
    baselines: dict
    experiments: dict
    wall_time: float = 0.0
    method_seconds: dict = field(default_factory=dict)
    method_fits: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def f_values(self, protocol, method, level, n, column: str = "f") -> np.ndarray:
        """(trials,) f (or ``column="f_train"``) of one cell."""
        lv = float(level)
        j = COMPARE_COLUMNS.index(column)
        return np.array([r[j] for r in self.rows if r[0] == protocol and r[1] == method
                         and float(r[3]) == lv and r[4] == n])

    def summary(self, protocol, column: str = "f") -> list:
        """Per (method, level, n): dict(method, level, n, mean, se, count) of f
        (or of ``column="f_train"``)."""
        exp = self.experiments[protocol]
        out = []
        for m in self.config.methods:
            if not m.runs_in(protocol):
                continue
            for level in exp.judge.levels:
                for n in exp.trajectories.counts:
                    f = self.f_values(protocol, m.name, level, n, column)
                    if not f.size:
                        continue
                    sd = float(f.std(ddof=1)) if f.size > 1 else 0.0
                    out.append(dict(method=m.name, level=level, n=n, mean=float(f.mean()),
                                    se=sd / math.sqrt(f.size), count=int(f.size)))
        return out

    def to_csv(self, path) -> None:
        lines = [",".join(COMPARE_COLUMNS)]
        for proto, method, cond, level, n, trial, seed, f, ft in self.rows:
            lv = str(int(level)) if cond == "bins" else repr(float(level))
            lines.append(f"{proto},{method},{cond},{lv},{n},{trial},{seed},{f!r},{ft!r}")
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write("\n".join(lines) + "\n")


def _load_average():
    try:
        return tuple(round(x, 2) for x in os.getloadavg())
    except OSError:  # pragma: no cover - not on this platform
        return None


def run_compare(config: CompareConfig, *, terrain: str | None = None,
                trials: int | None = None, seed: int | None = None, jobs: int = 1,
                contexts: dict | None = None) -> CompareResult:
    """Run every protocol x method of a comparison.

    Parameters
    ----------
    config : CompareConfig
    terrain : str, optional
        Terrain name for every protocol (default: the figures', yell-road).
    trials, seed : int, optional
        Override every protocol's trial count / the base seed.
    jobs : int
        Worker processes (1 = in this process, -1 = all cores); the rows do
        not depend on it.
    contexts : dict protocol -> (ExperimentContext, learner MDP), optional
        Prebuilt contexts (tests, other MDPs); built from the terrain otherwise.

    Returns
    -------
    CompareResult
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs == 0 or jobs < -1:
        raise ValueError(f"jobs: must be a positive integer or -1, got {jobs!r}")
    t0 = time.perf_counter()
    load_before = _load_average()
    datas, experiments, baselines = [], {}, {}
    for proto in config.protocols:
        cfg = proto.experiment(terrain=terrain, trials=trials, seed=seed)
        if contexts is not None and proto.name in contexts:
            ctx, learner = contexts[proto.name]
        else:
            ctx = build_context(cfg)
            learner = _learner_mdp(cfg, ctx)
        datas.append(_ProtocolData(proto, cfg, ctx, learner))
        experiments[proto.name] = cfg
        baselines[proto.name] = dict(ctx.baselines)
    setup = time.perf_counter() - t0
    tasks = [(d, t) for d in datas for t in range(d.config.trials.count)]
    methods = config.methods
    if jobs == 1:
        results = [_protocol_trial(d, methods, t) for d, t in tasks]
    else:
        from joblib import Parallel, delayed

        from ..mdp import call_with_solver_threads, worker_solver_threads
        threads = worker_solver_threads(jobs)
        results = Parallel(n_jobs=jobs, backend="loky")(
            delayed(call_with_solver_threads)(threads, _protocol_trial, d, methods, t)
            for d, t in tasks)
    rows, seconds, fits = [], {m.name: 0.0 for m in methods}, {m.name: 0 for m in methods}
    cpu = {m.name: 0.0 for m in methods}
    eval_seconds = 0.0
    for r, s, nf, ev, c in results:
        rows.extend(r)
        for k, v in s.items():
            seconds[k] += v
        for k, v in c.items():
            cpu[k] += v
        for k, v in nf.items():
            fits[k] += v
        eval_seconds += ev
    order_p = {p.name: i for i, p in enumerate(config.protocols)}
    order_m = {m.name: i for i, m in enumerate(methods)}
    rows.sort(key=lambda r: (order_p[r[0]], order_m[r[1]],
                             experiments[r[0]].judge.levels.index(r[3]),
                             r[4], r[5]))
    info = dict(jobs=jobs, setup_seconds=setup, evaluation_seconds=eval_seconds,
                method_cpu_seconds=cpu,
                load_average_before=load_before, load_average_after=_load_average(),
                cpu_count=os.cpu_count(),
                contexts={d.protocol.name: d.context.description for d in datas})
    return CompareResult(config, rows, baselines, experiments, time.perf_counter() - t0,
                         seconds, fits, info)


# ---------------------------------------------------------------------------
# outputs


def _fmt_level(cond, level):
    return f"{int(level)} bins" if cond == "bins" else f"η = {float(level):g}"


def markdown_report(result: CompareResult, command: str | None = None) -> str:
    """``compare.md``: per protocol and level a table of mean f ± s.e., methods x n."""
    cfg = result.config
    lines = [f"# {cfg.title or cfg.name}", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines.append(f"Wall time {result.wall_time:.1f} s (jobs = {result.info.get('jobs')}, "
                 f"load average before/after {result.info.get('load_average_before')} / "
                 f"{result.info.get('load_average_after')}).")
    lines.append("")
    lines += ["| method | fits | fitting wall time (s, all workers) | CPU time (s) | "
              "CPU per fit (ms) |", "|---|---|---|---|---|"]
    cpu = result.info.get("method_cpu_seconds", {})
    for m in cfg.methods:
        nf = result.method_fits.get(m.name, 0)
        sec = result.method_seconds.get(m.name, 0.0)
        c = cpu.get(m.name, 0.0)
        per = f"{1000 * c / nf:.1f}" if nf else "-"
        lines.append(f"| {m.name} | {nf} | {sec:.2f} | {c:.2f} | {per} |")
    lines.append(f"| (scoring every reward: learning_score) | | "
                 f"{result.info.get('evaluation_seconds', 0.0):.2f} | | |")
    lines.append("")
    for proto in cfg.protocols:
        exp = result.experiments[proto.name]
        cond = exp.judge.condition
        base = result.baselines[proto.name]
        lines += [f"## {proto.title or proto.name}", ""]
        lines.append(f"Protocol `{proto.name}` = figure `{exp.figure}` seeding, "
                     f"{exp.trials.count} trials, terrain {result.info['contexts'][proto.name]}, "
                     f"demonstrators `{exp.trajectories.demonstrators}`. "
                     + ", ".join(f"{k} {v:.3f}" for k, v in base.items()) + ".")
        lines.append("")
        summ = result.summary(proto.name)
        by = {(s["method"], s["level"], s["n"]): s for s in summ}
        methods = [m.name for m in cfg.methods if m.runs_in(proto.name)]
        counts = exp.trajectories.counts
        if len(counts) == 1:
            n = counts[0]
            lines += [f"Mean f ± s.e., n = {n} (columns: judge)", "",
                      "| method | " + " | ".join(_fmt_level(cond, lv) for lv in exp.judge.levels)
                      + " |", "|---|" + "---|" * len(exp.judge.levels)]
            best = {lv: max(by[(mm, lv, n)]["mean"] for mm in methods if (mm, lv, n) in by)
                    for lv in exp.judge.levels}
            for name in methods:
                cells = []
                for lv in exp.judge.levels:
                    s = by.get((name, lv, n))
                    if s is None:
                        cells.append("")
                        continue
                    txt = f"{s['mean']:.3f} ± {s['se']:.3f}"
                    cells.append(f"**{txt}**" if s["mean"] == best[lv] else txt)
                lines.append(f"| {name} | " + " | ".join(cells) + " |")
            lines.append("")
        else:
            for lv in exp.judge.levels:
                lines += [f"{_fmt_level(cond, lv)}: mean f ± s.e. (columns: trajectories)", "",
                          "| method | " + " | ".join(f"n = {n}" for n in counts) + " |",
                          "|---|" + "---|" * len(counts)]
                best = {n: max(by[(mm, lv, n)]["mean"] for mm in methods if (mm, lv, n) in by)
                        for n in counts}
                for name in methods:
                    cells = []
                    for n in counts:
                        s = by.get((name, lv, n))
                        if s is None:
                            cells.append("")
                            continue
                        txt = f"{s['mean']:.3f} ± {s['se']:.3f}"
                        cells.append(f"**{txt}**" if s["mean"] == best[n] else txt)
                    lines.append(f"| {name} | " + " | ".join(cells) + " |")
                lines.append("")
        if exp.terrain.split == "halves":
            n = counts[-1]
            tr = {(s["method"], s["level"]): s for s in result.summary(proto.name, "f_train")
                  if s["n"] == n}
            lines += [f"In-domain check, n = {n}: f of the same rewards in the learner's MDP "
                      "of the demonstration half (no transfer) beside f on the evaluation "
                      "half:", "",
                      "| method | " + " | ".join(f"{_fmt_level(cond, lv)}: in-domain / transfer"
                                                for lv in exp.judge.levels) + " |",
                      "|---|" + "---|" * len(exp.judge.levels)]
            for name in methods:
                cells = []
                for lv in exp.judge.levels:
                    a, b = tr.get((name, lv)), by.get((name, lv, n))
                    cells.append("" if a is None else
                                 f"{a['mean']:.3f} ± {a['se']:.3f} / {b['mean']:.3f}")
                lines.append(f"| {name} | " + " | ".join(cells) + " |")
            lines.append("")
    return "\n".join(lines)


def _figure(figsize):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=figsize, dpi=110)
    FigureCanvasAgg(fig)
    return fig


def plot_protocol(result: CompareResult, protocol: str, path=None):
    """f against n (one panel per level) or against bins, one line per method.

    Returns
    -------
    matplotlib.figure.Figure
        Drawn on the non-interactive Agg canvas (no display needed); written
        as a PNG to ``path`` when given. Floor and roof are horizontal lines.
    """
    exp = result.experiments[protocol]
    cond = exp.judge.condition
    summ = result.summary(protocol)
    methods = [m.name for m in result.config.methods if m.runs_in(protocol)]
    counts = exp.trajectories.counts
    levels = exp.judge.levels
    panels = 1 if len(counts) == 1 else len(levels)
    fig = _figure(figsize=(3.6 * panels + 0.4, 3.6))
    base = result.baselines[protocol]
    for i in range(panels):
        ax = fig.add_subplot(1, panels, i + 1)
        for j, name in enumerate(methods):
            if len(counts) == 1:
                pts = [s for s in summ if s["method"] == name]
                x = np.array([float(s["level"]) for s in pts])
            else:
                pts = [s for s in summ if s["method"] == name and s["level"] == levels[i]]
                x = np.array([s["n"] for s in pts])
            y = np.array([s["mean"] for s in pts])
            e = np.array([s["se"] for s in pts])
            ax.errorbar(x, y, yerr=e, marker="o", markersize=3, capsize=2, linewidth=1.1,
                        color=f"C{j}", label=name)
        for key, style in (("floor", ":"), ("roof", "--"), ("roof_transfer", "-.")):
            if key in base:
                ax.axhline(base[key], color="0.4", linestyle=style, linewidth=0.9,
                           label=f"{key} ({base[key]:.2f})")
        if len(counts) == 1:
            ax.set_xscale("log")
            ax.set_xlabel(f"number of bins (n = {counts[0]})")
            ax.set_title(f"{protocol}", fontsize=9)
        else:
            ax.set_xlabel("number of trajectories scored")
            ax.set_title(f"{protocol}: {_fmt_level(cond, levels[i])}", fontsize=9)
        ax.set_ylim(0.0, 1.02)
        ax.grid(True, alpha=0.3)
        if i == 0:
            ax.set_ylabel("learning score f")
    fig.axes[-1].legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig


#: The files of a comparison's output besides one ``PROTOCOL.png`` per protocol.
_OUTPUT_FILES = ("compare.csv", "compare.md", "compare.json")


def _is_unmarked_compare_output(path: Path) -> bool:
    """``path`` holds only a comparison's files, written before ``dmirl compare``
    marked its output directory (:data:`dmirl._outdir.MARKER`)."""
    import json

    try:
        meta = json.loads((path / "compare.json").read_text(encoding="utf-8"))
        entries = list(path.iterdir())
    except (OSError, ValueError):
        return False
    return (isinstance(meta, dict) and {"method_fits", "protocols"} <= meta.keys()
            and all(e.is_file() and not e.is_symlink()
                    and (e.name in _OUTPUT_FILES or e.name.endswith(".png"))
                    for e in entries))


def check_output_dir(out_dir, *, force: bool = False, option: str = "--out") -> OutputDir:
    """Check that ``out_dir`` may be replaced by a comparison's outputs, before any work.

    It may be absent, empty, or a previous comparison's output (marked by
    :class:`dmirl._outdir.OutputDir` as written by ``compare``, or, from before
    the marker, holding only ``compare.{csv,md,json}`` and PNGs); with
    ``force``, any directory but the current one.

    Returns
    -------
    out : dmirl._outdir.OutputDir
        Write the outputs inside ``with out.writing() as tmp:``.

    Raises
    ------
    dmirl._outdir.OutputError
        A one-line reason (a file in the way, another non-empty directory, the
        current directory); nothing is touched.
    """
    return OutputDir(out_dir, "compare", force=force, option=option,
                     legacy=_is_unmarked_compare_output)


def write_compare_outputs(result: CompareResult, out_dir, command: str | None = None,
                          plot: bool = True, *, force: bool = False) -> dict:
    """Write ``compare.csv``, ``compare.md``, ``compare.json`` and one PNG per
    protocol as the directory ``out_dir``, all or nothing
    (:class:`dmirl._outdir.OutputDir`): a failed write leaves ``out_dir`` as it
    was; a previous comparison there is replaced whole, any other non-empty
    directory is refused unless ``force`` (:func:`check_output_dir`).

    Parameters
    ----------
    result : CompareResult
    out_dir : path or dmirl._outdir.OutputDir
        The output directory, or the one :func:`check_output_dir` returned
        before the comparison ran.
    command : str, optional
        The command line, recorded in ``compare.md`` and ``compare.json``.
    plot : bool
        Also write one PNG per protocol.
    force : bool
        Replace a non-empty directory that ``dmirl compare`` did not write
        (ignored when ``out_dir`` is already an ``OutputDir``).

    Returns
    -------
    dict name -> path (inside ``out_dir``)
    """
    import json
    import platform

    target = out_dir if isinstance(out_dir, OutputDir) else check_output_dir(out_dir,
                                                                              force=force)
    names = dict(zip(("csv", "md", "json"), _OUTPUT_FILES))
    if plot:
        names.update({f"png_{p.name}": f"{p.name}.png" for p in result.config.protocols})

    def write(tmp: Path):
        result.to_csv(tmp / names["csv"])
        (tmp / names["md"]).write_text(markdown_report(result, command), encoding="utf-8")
        meta = dict(name=result.config.name, wall_time_s=result.wall_time,
                    method_seconds=result.method_seconds, method_fits=result.method_fits,
                    baselines=result.baselines, info=result.info,
                    protocols={k: dict(figure=v.figure, levels=list(v.judge.levels),
                                       counts=list(v.trajectories.counts),
                                       trials=v.trials.count, seed=v.trials.seed,
                                       terrain=v.terrain.name, features=v.terrain.features)
                               for k, v in result.experiments.items()},
                    machine=platform.platform(), python=platform.python_version(),
                    command=command)
        (tmp / names["json"]).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
        if plot:
            for p in result.config.protocols:
                plot_protocol(result, p.name, tmp / names[f"png_{p.name}"])

    with target.writing() as tmp:
        write(tmp)
    return {k: target.path / v for k, v in names.items()}
