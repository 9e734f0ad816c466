"""The method-comparison protocol (``dmirl compare``): DM-IRL against the baselines.

A comparison is data (``configs/compare/*.toml``, read into
:class:`CompareConfig`): a list of *protocols*, each a figure config of
:mod:`dmirl.experiments.config` with its levels, counts and trials replaced,
and a list of *methods* (DM-IRL variants and the :mod:`dmirl.baselines`).

Same trajectories, same judges, same f
--------------------------------------
Trial ``t`` of a protocol is seeded exactly like trial ``t`` of its figure
(:func:`~dmirl.experiments.seeding.trial_seed`, nested design): the trial
draws ``max(counts)`` trajectories once
(:func:`~dmirl.experiments.context.trial_trajectories`, the figures' streams),
the judge's noise at every level comes from the figure's stream, and the run
with n trajectories uses the first n. Every method of a trial sees these
trajectories and these scores; all learned rewards of a trial are scored in
one batched :func:`dmirl.learning_score` on the figure's evaluation MDP. So
the DM-IRL l2 rows of protocol ``noise`` are the Fig. 1c CSV's rows for those
cells (a test checks it).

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

Outputs: ``compare.csv`` (:data:`COMPARE_COLUMNS`), ``compare.md`` (per
protocol and level, methods x n), ``compare.json`` (timing, load) and one
``PROTOCOL.png`` per protocol, written all or nothing.
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..._outdir import OutputDir
from ...estimators import DMIRL
from ...evaluation import learning_score
from ...mdp import TabularMDP
from ...trajectories import discounted_visitation, visitation_feature_sums
from ..config import (
    ConfigError,
    ExperimentConfig,
    TrialConfig,
    check_keys,
    load_config,
    read_toml,
    require,
)
from ..context import (
    ExperimentContext,
    build_context,
    judge_scores,
    judged_prefix,
    learner_mdp,
    trial_trajectories,
)
from ..output import environment, json_writer, text_writer, write_all_or_nothing
from ..plotting import Curve, Panel, baseline_rules, draw
from ..report import Report, level_label, mean_se
from ..result import Result, cell_stats, csv_field
from ..runner import check_jobs, run_trials
from ..seeding import judge_noise_rng, trajectory_stream, trial_seed

__all__ = [
    "COMPARE_COLUMNS",
    "CompareConfig",
    "CompareResult",
    "MethodConfig",
    "ProtocolConfig",
    "check_output_dir",
    "load_compare_config",
    "markdown_report",
    "output_files",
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
        return dataclasses.replace(cfg, methods=tuple(
            dataclasses.replace(m, protocols=tuple(p for p in m.protocols if p in keep))
            if m.protocols is not None else m for m in cfg.methods))


_PROTOCOL_KEYS = ("name", "figure", "levels", "counts", "trials", "features", "title")


def parse_compare_config(raw: Mapping) -> CompareConfig:
    """A :class:`CompareConfig` from a parsed TOML mapping (errors name the key)."""
    if not isinstance(raw, Mapping):
        raise ConfigError(f"config: expected a mapping, got {type(raw).__name__}")
    check_keys(raw, ("name", "title", "protocol", "method", "quick"), "config")
    protos = []
    for i, p in enumerate(raw.get("protocol", [])):
        where = f"[[protocol]] #{i}"
        check_keys(p, _PROTOCOL_KEYS, where)
        for need in ("name", "figure"):
            require(p, need, where)
        protos.append(ProtocolConfig(**p))
    methods = []
    for i, m in enumerate(raw.get("method", [])):
        m = dict(m)
        for need in ("name", "kind"):
            require(m, need, f"[[method]] #{i}")
        name, kind = m.pop("name"), m.pop("kind")
        protocols = m.pop("protocols", None)
        methods.append(MethodConfig(name, kind, m, protocols))
    require(raw, "name", "config")
    quick = raw.get("quick")
    if quick is not None:
        check_keys(quick, ("trials", "counts"), "[quick]")
    return CompareConfig(name=raw["name"], title=raw.get("title", ""),
                         protocols=tuple(protos), methods=tuple(methods),
                         quick=dict(quick) if quick is not None else None)


def _shipped_comparisons() -> tuple:
    base = resources.files("dmirl.experiments") / "configs" / "compare"
    return tuple(sorted(p.name[:-5] for p in base.iterdir() if p.name.endswith(".toml")))


def load_compare_config(name_or_path="compare") -> CompareConfig:
    """Load a shipped comparison (``"compare"``) or any TOML file by path."""
    return parse_compare_config(read_toml(name_or_path, kind="comparison", folder="compare",
                                          choices=_shipped_comparisons()))


# ---------------------------------------------------------------------------
# one trial


@dataclass(frozen=True, eq=False)
class _Inputs:
    """What one protocol's trials need, shipped to the workers."""

    protocol: ProtocolConfig
    config: ExperimentConfig
    context: ExperimentContext
    learner_mdp: TabularMDP
    methods: tuple


def _make(method: MethodConfig, data: _Inputs, condition: str):
    from ... import baselines as bl
    p = method.params
    if method.kind == "dmirl":
        return DMIRL(method=p.get("method", "l2"), alpha=p.get("alpha", 1e-3),
                     feature_scale=p.get("column_scaling", "auto"), tol=p.get("tol", 1e-6),
                     max_iter=p.get("max_iter", 1000), warn_rank=False, warm_start=True)
    if method.kind in ("maxent", "filtered_maxent"):
        kw = dict(mdp=data.learner_mdp, features=data.context.train_features,
                  alpha=p.get("l2", 1e-3), feature_scale=p.get("feature_scaling", "none"),
                  tol=p.get("tol", 1e-7), warm_start=True)
        if method.kind == "maxent":
            return bl.MaxEntIRL(**kw)
        return bl.ScoreFilteredMaxEnt(top_fraction=p.get("top_fraction", 0.5), **kw)
    if method.kind == "bradley_terry":
        return bl.BradleyTerry(alpha=1.0 / p.get("C", 1.0))
    n_classes = None if condition == "bins" else p.get("n_classes", 5)
    return bl.OrdinalRegression(n_classes=n_classes, alpha=p.get("alpha", 1e-3),
                                warm_start=True)


def _protocol_trial(data: _Inputs, trial: int):
    """Rows ``(protocol, method, condition, level, n, trial, seed, f, f_train)``
    of one trial and the seconds each method spent fitting. ``f_train`` is f
    in the learner's MDP of the training states (equal to f without a split)."""
    from ...baselines import (
        MaxEntConvergenceWarning,
        MaxEntIRL,
        OrdinalConvergenceWarning,
        top_fraction_indices,
    )

    cfg, ctx, proto = data.config, data.context, data.protocol
    gamma, length = cfg.terrain.gamma, cfg.trajectories.length
    counts, levels, cond = cfg.trajectories.counts, cfg.judge.levels, cfg.judge.condition
    seed = trial_seed(cfg, trial)
    traj = trial_trajectories(ctx, counts[-1], length, trajectory_stream(seed))
    Z = discounted_visitation(traj, ctx.demonstrators[0].mdp.n_states, gamma)
    M = visitation_feature_sums(Z, ctx.train_features)
    v_true = np.asarray(Z @ ctx.train_reward).ravel()
    scores = {lv: judge_scores(cfg, v_true, lv, judge_noise_rng(seed, cond, lv))
              for lv in levels}
    active = [m for m in data.methods if m.runs_in(proto.name)]
    keys, W = [], []
    seconds = {m.name: 0.0 for m in active}
    cpu = {m.name: 0.0 for m in active}
    fits = {m.name: 0 for m in active}
    score_free = {}
    # Score-filtered MaxEnt on a kept set already fitted in this trial (another
    # level or n with the same top trajectories) is that same fit: reuse it.
    by_kept = {}
    inners: dict = {}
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
                v = judged_prefix(cfg, ctx, scores[level], level, n)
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
    sub = np.asarray(Phi, dtype=np.float64) if isinstance(Phi, np.ndarray) else Phi.toarray()
    t0 = time.perf_counter()
    f = np.atleast_1d(learning_score(ctx.eval_mdp, ctx.eval_reward, sub @ Wm))
    if cfg.terrain.split == "halves":
        # f in the learner's own MDP of the demonstration half: in-domain, no transfer
        PhiT = ctx.train_features
        subT = (np.asarray(PhiT, dtype=np.float64) if isinstance(PhiT, np.ndarray)
                else PhiT.toarray())
        f_train = np.atleast_1d(learning_score(data.learner_mdp, ctx.train_reward, subT @ Wm))
    else:
        f_train = f
    eval_seconds = time.perf_counter() - t0
    rows = [(proto.name, name, cond, level, int(n), int(trial), int(seed), float(fi),
             float(ft)) for (name, level, n), fi, ft in zip(keys, f, f_train)]
    return rows, seconds, fits, eval_seconds, cpu


# ---------------------------------------------------------------------------
# the run


@dataclass(frozen=True, eq=False)
class CompareResult(Result):
    """Rows of a comparison plus floors, roofs and timing.

    Attributes
    ----------
    config : CompareConfig
    rows : list of tuples in :data:`COMPARE_COLUMNS` order
    baselines : dict protocol -> {"floor", "roof", ("roof_transfer")}
    wall_time : float
    info : dict
    experiments : dict protocol -> ExperimentConfig actually run
    method_seconds : dict method -> wall seconds spent fitting (summed over workers;
        ``info["method_cpu_seconds"]`` has the CPU seconds, which a busy machine
        inflates less)
    method_fits : dict method -> number of fits
    """

    config: CompareConfig
    experiments: dict = field(default_factory=dict)
    method_seconds: dict = field(default_factory=dict)
    method_fits: dict = field(default_factory=dict)

    columns = COMPARE_COLUMNS

    def csv_fields(self, row) -> list:
        proto, method, cond, level, n, trial, seed, f, ft = row
        lv = str(int(level)) if cond == "bins" else repr(float(level))
        return [proto, csv_field(method), cond, lv, str(n), str(trial), str(seed), repr(f),
                repr(ft)]

    def f_values(self, protocol, method, level, n, column: str = "f") -> np.ndarray:
        """(trials,) f (or ``column="f_train"``) of one cell."""
        lv = float(level)
        j = COMPARE_COLUMNS.index(column)
        return np.array([r[j] for r in self.rows if r[0] == protocol and r[1] == method
                         and float(r[3]) == lv and r[4] == n])

    def summary(self, protocol, column: str = "f") -> list:
        """Per (method, level, n) with runs: ``dict(method, level, n, mean, sd, se,
        count)`` of f (or of ``column="f_train"``)."""
        exp = self.experiments[protocol]
        out = []
        for m in self.config.methods:
            if not m.runs_in(protocol):
                continue
            for level in exp.judge.levels:
                for n in exp.trajectories.counts:
                    f = self.f_values(protocol, m.name, level, n, column)
                    if f.size:
                        out.append(dict(method=m.name, level=level, n=n, **cell_stats(f)))
        return out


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
    check_jobs(jobs)
    t0 = time.perf_counter()
    load_before = _load_average()
    datas, experiments, baselines = [], {}, {}
    for proto in config.protocols:
        cfg = proto.experiment(terrain=terrain, trials=trials, seed=seed)
        if contexts is not None and proto.name in contexts:
            ctx, learner = contexts[proto.name]
        else:
            ctx = build_context(cfg)
            learner = learner_mdp(cfg, ctx)
        datas.append(_Inputs(proto, cfg, ctx, learner, config.methods))
        experiments[proto.name] = cfg
        baselines[proto.name] = dict(ctx.baselines)
    setup = time.perf_counter() - t0
    # tiny dense problems: one BLAS thread per trial
    results = run_trials(_protocol_trial, [(d, t) for d in datas
                                           for t in range(d.config.trials.count)],
                         jobs=jobs, blas_threads=1)
    methods = config.methods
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
    return CompareResult(config, rows, baselines, time.perf_counter() - t0, info,
                         experiments=experiments, method_seconds=seconds, method_fits=fits)


# ---------------------------------------------------------------------------
# tables and plots


def _method_rows(methods, cells, by) -> list:
    """Table rows: each method's ``mean ± se`` per cell, the best of each cell in bold."""
    best = {c: max(by[(m,) + tuple(c)]["mean"] for m in methods if (m, *c) in by) for c in cells}
    rows = []
    for name in methods:
        row = [name]
        for c in cells:
            s = by.get((name, *c))
            txt = "" if s is None else mean_se(s["mean"], s["se"])
            row.append(f"**{txt}**" if s is not None and s["mean"] == best[c] else txt)
        rows.append(row)
    return rows


def markdown_report(result: CompareResult, command: str | None = None) -> str:
    """``compare.md``: per protocol and level a table of mean f ± s.e., methods x n."""
    cfg = result.config
    doc = Report(cfg.title or cfg.name)
    if command:
        doc.paragraph(f"Command: `{command}`")
    doc.paragraph(f"Wall time {result.wall_time:.1f} s (jobs = {result.info.get('jobs')}, "
                  f"load average before/after {result.info.get('load_average_before')} / "
                  f"{result.info.get('load_average_after')}).")
    cpu = result.info.get("method_cpu_seconds", {})
    rows = []
    for m in cfg.methods:
        nf = result.method_fits.get(m.name, 0)
        c = cpu.get(m.name, 0.0)
        rows.append([m.name, nf, f"{result.method_seconds.get(m.name, 0.0):.2f}", f"{c:.2f}",
                     f"{1000 * c / nf:.1f}" if nf else "-"])
    rows.append(["(scoring every reward: learning_score)", "",
                 f"{result.info.get('evaluation_seconds', 0.0):.2f}", "", ""])
    doc.table(["method", "fits", "fitting wall time (s, all workers)", "CPU time (s)",
               "CPU per fit (ms)"], rows)
    for proto in cfg.protocols:
        exp = result.experiments[proto.name]
        cond = exp.judge.condition
        base = result.baselines[proto.name]
        levels, counts = exp.judge.levels, exp.trajectories.counts
        doc.heading(proto.title or proto.name, 2)
        doc.paragraph(f"Protocol `{proto.name}` = figure `{exp.figure}` seeding, "
                      f"{exp.trials.count} trials, terrain "
                      f"{result.info['contexts'][proto.name]}, demonstrators "
                      f"`{exp.trajectories.demonstrators}`. "
                      + ", ".join(f"{k} {v:.3f}" for k, v in base.items()) + ".")
        by = {(s["method"], s["level"], s["n"]): s for s in result.summary(proto.name)}
        methods = [m.name for m in cfg.methods if m.runs_in(proto.name)]
        if len(counts) == 1:
            doc.table(["method"] + [level_label(cond, lv) for lv in levels],
                      _method_rows(methods, [(lv, counts[0]) for lv in levels], by),
                      caption=f"Mean f ± s.e., n = {counts[0]} (columns: judge)")
        else:
            for lv in levels:
                doc.table(["method"] + [f"n = {n}" for n in counts],
                          _method_rows(methods, [(lv, n) for n in counts], by),
                          caption=f"{level_label(cond, lv)}: mean f ± s.e. (columns: "
                                  "trajectories)")
        if exp.terrain.split == "halves":
            n = counts[-1]
            tr = {(s["method"], s["level"]): s for s in result.summary(proto.name, "f_train")
                  if s["n"] == n}
            doc.table(["method"] + [f"{level_label(cond, lv)}: in-domain / transfer"
                                    for lv in levels],
                      [[name] + ["" if tr.get((name, lv)) is None else
                                 f"{mean_se(tr[(name, lv)]['mean'], tr[(name, lv)]['se'])} / "
                                 f"{by[(name, lv, n)]['mean']:.3f}" for lv in levels]
                       for name in methods],
                      caption=f"In-domain check, n = {n}: f of the same rewards in the "
                              "learner's MDP of the demonstration half (no transfer) beside "
                              "f on the evaluation half:")
    return str(doc)


_RULES = {"floor": dict(color="0.4", linestyle=":", label="floor"),
          "roof": dict(color="0.4", linestyle="--", label="roof"),
          "roof_transfer": dict(color="0.4", linestyle="-.", label="roof_transfer")}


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
    counts, levels = exp.trajectories.counts, exp.judge.levels
    n_panels = 1 if len(counts) == 1 else len(levels)
    panels = []
    for i in range(n_panels):
        curves = []
        for j, name in enumerate(methods):
            if len(counts) == 1:
                pts = [s for s in summ if s["method"] == name]
                x = np.array([float(s["level"]) for s in pts])
            else:
                pts = [s for s in summ if s["method"] == name and s["level"] == levels[i]]
                x = np.array([s["n"] for s in pts])
            curves.append(Curve(x, np.array([s["mean"] for s in pts]),
                                np.array([s["se"] for s in pts]), name,
                                style=dict(marker="o", markersize=3, capsize=2,
                                           linewidth=1.1, color=f"C{j}")))
        single = len(counts) == 1
        panels.append(Panel(
            curves, baseline_rules(result.baselines[protocol], _RULES, width=0.9),
            title=protocol if single else f"{protocol}: {level_label(cond, levels[i])}",
            xlabel=f"number of bins (n = {counts[0]})" if single
            else "number of trajectories scored",
            xscale="log" if single else None, ylabel="learning score f" if i == 0 else "",
            legend=6 if i == n_panels - 1 else None))
    return draw(panels, path, figsize=(3.6 * n_panels + 0.4, 3.6))


# ---------------------------------------------------------------------------
# outputs

#: The files of a comparison's output besides one ``PROTOCOL.png`` per protocol.
_OUTPUT_FILES = ("compare.csv", "compare.md", "compare.json")


def _is_unmarked_compare_output(path: Path) -> bool:
    """``path`` holds only a comparison's files and no marker
    (:data:`dmirl._outdir.MARKER`): a comparison written before the marker existed."""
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
    :class:`dmirl._outdir.OutputDir` as written by ``compare``, or, unmarked,
    holding only ``compare.{csv,md,json}`` and PNGs); with ``force``, any
    directory but the current one.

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


def output_files(result: CompareResult, command: str | None = None,
                 plot: bool = True) -> dict:
    """The files of a comparison: ``{key: (name, write)}`` for ``csv``, ``md``,
    ``json`` and ``png_PROTOCOL``."""
    meta = dict(name=result.config.name, wall_time_s=result.wall_time,
                method_seconds=result.method_seconds, method_fits=result.method_fits,
                baselines=result.baselines, info=result.info,
                protocols={k: dict(figure=v.figure, levels=list(v.judge.levels),
                                   counts=list(v.trajectories.counts),
                                   trials=v.trials.count, seed=v.trials.seed,
                                   terrain=v.terrain.name, features=v.terrain.features)
                           for k, v in result.experiments.items()},
                **environment(), command=command)
    csv_name, md_name, json_name = _OUTPUT_FILES
    files: dict[str, tuple[str, Callable[..., Any]]] = {"csv": (csv_name, result.to_csv),
             "md": (md_name, text_writer(markdown_report(result, command))),
             "json": (json_name, json_writer(meta))}
    if plot:
        for p in result.config.protocols:
            files[f"png_{p.name}"] = (f"{p.name}.png", lambda path, name=p.name:
                                      plot_protocol(result, name, path))
    return files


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
    target = out_dir if isinstance(out_dir, OutputDir) else check_output_dir(out_dir,
                                                                              force=force)
    return write_all_or_nothing(target, output_files(result, command, plot))
