"""The active-selection protocol (``dmirl reproduce active``): f per selection rule.

f against the number of scored trajectories, for each rule of
:mod:`dmirl.active` (config ``dmirl/experiments/configs/active.toml``).

For every trial, a candidate pool is drawn on the learner's terrain MDP:
``n_random`` uniform-random rollouts and ``per_policy`` rollouts of each of
``n_policies`` randomised policies of :func:`dmirl.proposals.propose_policies`.
The policies are proposed once per run (from ``n_random`` seeded random
rollouts; their occupancy LPs are the slow part) and rolled out afresh in
every trial. The judge's scores of every candidate are drawn once per
(trial, eta) (docs/design.md, "Scores and noise"), so every rule sees the
same score for the same trajectory (common random numbers). Every rule
starts from the same ``initial`` uniformly chosen candidates and then picks
one trajectory at a time up to ``single_until`` scored, then batches of
``batch`` up to ``max_scored``. After each pick the Bayesian model
(:class:`dmirl.estimators.BayesianDMIRL`, evidence-maximised prior and noise
variances, the configured noise model) is refitted; f (docs/design.md, "The
learning score") of its posterior mean reward is recorded at every count.

Both feature pools see the same trajectories: ``small`` (k = 5) as it is and
``expanded`` (k ~ 63,000) with every column divided by its spread over the
states (constant columns dropped, docs/design.md, "Findings"), replaced
exactly by the ``(S, S)`` factor of its Gram matrix
(:func:`dmirl.active.gram_features`, cached on disk next to the features).

Seeding: trial ``t`` has seed ``seed_from(trials.seed, word("active"), t)``
(:mod:`dmirl.experiments.seeding`); from it the pool, the initial picks, the
judge's noise per level and each rule's randomness per (pool, level, rule)
are derived, so results do not depend on ``jobs``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from ...active import CandidatePool, gram_features, make_strategy, propose_policies
from ...estimators import BayesianDMIRL
from ...evaluation import learning_score, linear_ceiling_reward, policy_score, random_policy
from ...mdp import TabularMDP
from ...ratings import multiplicative_noise
from ...trajectories import discounted_visitation, rollout, visitation_feature_sums
from .. import context as _context
from ..config import ConfigError, check_keys, read_toml, section, shipped_config
from ..output import environment, json_writer, text_writer, write_files
from ..plotting import Curve, Panel, Rule, draw
from ..report import Report
from ..result import Result, cell_stats
from ..runner import check_jobs, run_trials
from ..seeding import level_word, seed_from, word

__all__ = ["CSV_COLUMNS", "ActiveConfig", "ActiveContext", "ActiveResult",
           "build_active_context", "format_needed", "load_active_config",
           "load_active_result", "markdown_report", "output_files", "plot_active",
           "rule_label", "run_active", "scaled_gram_factor", "write_active_outputs"]

CSV_COLUMNS = ("pool", "level", "strategy", "n_scored", "trial", "seed", "f")


@dataclass(frozen=True)
class ActiveConfig:
    """The active-selection protocol as data (see the module docstring)."""

    name: str = "active"
    title: str = "Active selection against random selection"
    terrain: str = "yell-road"
    gamma: float = 0.95
    pools: tuple = ("small", "expanded")
    length: int = 50
    n_random: int = 200
    n_policies: int = 4
    per_policy: int = 25
    reach: float = 0.9
    levels: tuple = (0.0, 0.5, 2.0)
    strategies: tuple = ("random", "d-optimal", "max-variance", "epd", "idrl")
    initial: int = 2
    single_until: int = 15
    batch: int = 5
    max_scored: int = 30
    n_samples: int = 8
    noise: str = "homoscedastic"
    targets: tuple = (0.90, 0.95)
    trials: int = 20
    seed: int = 0
    quick: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        for p in self.pools:
            if p not in ("small", "expanded"):
                raise ConfigError(f"terrain.pools: unknown pool {p!r} (small, expanded)")
        for s in self.strategies:
            make_strategy(s)  # raises with the list of names
        if "random" not in self.strategies:
            raise ConfigError("selection.strategies: must include 'random' (the control)")
        if not 1 <= self.initial <= self.single_until <= self.max_scored:
            raise ConfigError("selection: need 1 <= initial <= single_until <= max_scored")
        if self.max_scored > self.n_random + self.n_policies * self.per_policy:
            raise ConfigError("selection.max_scored: larger than the pool")
        if self.noise not in ("homoscedastic", "multiplicative"):
            raise ConfigError(f"model.noise: must be homoscedastic or multiplicative, got "
                              f"{self.noise!r}")
        if self.trials < 1 or self.batch < 1:
            raise ConfigError("trials.count and selection.batch must be >= 1")

    @property
    def schedule(self) -> tuple:
        """Scored counts at which f is recorded: one at a time, then batches."""
        out = list(range(self.initial, self.single_until + 1))
        while out[-1] < self.max_scored:
            out.append(min(out[-1] + self.batch, self.max_scored))
        return tuple(out)

    def trial_seed(self, trial: int) -> int:
        """The seed of a trial: ``seed_from(seed, word(name), trial)``, the CSV's ``seed``."""
        return seed_from(self.seed, word(self.name), int(trial))

    def quick_version(self) -> ActiveConfig:
        return dataclasses.replace(self, **self.quick) if self.quick else self

    def with_overrides(self, terrain=None, trials=None, seed=None) -> ActiveConfig:
        kw = {k: v for k, v in dict(terrain=terrain, trials=trials, seed=seed).items()
              if v is not None}
        return dataclasses.replace(self, **kw)


_SECTIONS = {
    "terrain": ("name", "gamma", "pools"),
    "pool": ("length", "n_random", "n_policies", "per_policy", "reach"),
    "judge": ("levels",),
    "selection": ("strategies", "initial", "single_until", "batch", "max_scored",
                  "n_samples", "targets"),
    "model": ("noise",),
    "trials": ("count", "seed"),
}
#: TOML keys whose field of :class:`ActiveConfig` has another name.
_RENAME = {("terrain", "name"): "terrain", ("trials", "count"): "trials"}


def load_active_config(path=None) -> ActiveConfig:
    """Read the protocol's TOML (the shipped ``active.toml`` when ``path`` is None)."""
    raw = read_toml(shipped_config("active") if path is None else Path(path),
                    kind="active-selection config")
    check_keys(raw, ("protocol", "name", "title", "quick", *_SECTIONS), "config")
    if raw.get("protocol", "active") != "active":
        raise ConfigError(f"protocol: expected 'active', got {raw['protocol']!r}")
    kw = {key: raw[key] for key in ("name", "title") if key in raw}
    for sec, keys in _SECTIONS.items():
        for key, val in section(raw, sec, keys).items():
            kw[_RENAME.get((sec, key), key)] = val
    allowed = {f.name for f in dataclasses.fields(ActiveConfig)} - {"quick"}
    return ActiveConfig(**kw, quick=section(raw, "quick", allowed))


# ---------------------------------------------------------------------------
# context: built once per run


@dataclass(frozen=True, eq=False)
class ActiveContext:
    """Terrain MDP, true reward, the pools' features and the run's proposed policies."""

    mdp: TabularMDP
    reward: np.ndarray
    features: dict  # pool -> (S, d) float64
    mdps: dict      # pool -> TabularMDP with those features
    policies: tuple
    baselines: dict
    description: str = ""


def scaled_gram_factor(Phi, cache_dir=None) -> np.ndarray:
    """The ``(S, S)`` Gram factor of a feature pool with its columns divided by their spread.

    Constant columns are dropped; the factor (:func:`dmirl.active.gram_features`)
    gives the Bayesian model the posterior of the full std-scaled pool. Cached
    on disk (``cache_dir``, default :func:`dmirl.terrain.expanded.default_cache_dir`),
    keyed by the content of ``Phi``.

    Parameters
    ----------
    Phi : (S, k) array
    cache_dir : path, optional

    Returns
    -------
    L : (S, S) ndarray
    """
    from ...terrain.expanded import default_cache_dir

    arr = np.ascontiguousarray(Phi)
    h = hashlib.blake2b(digest_size=12)
    h.update(str(arr.shape).encode())
    h.update(arr.view(np.uint8)[:: max(1, arr.nbytes // (1 << 24))].tobytes())
    h.update(arr[:, :: max(1, arr.shape[1] // 512)].tobytes())
    path = Path(cache_dir or default_cache_dir()) / f"gram-std-{h.hexdigest()}.npy"
    if path.is_file():
        try:
            return np.load(path)
        except (OSError, ValueError):
            pass
    sd = arr.std(axis=0, dtype=np.float64)
    keep = np.flatnonzero(sd > 0)
    scaled = (arr[:, keep] / sd[keep]).astype(np.float32)
    L = gram_features(scaled)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, L)
    except OSError:
        pass
    return L


def _run_policies(cfg: ActiveConfig, small) -> tuple:
    """The run's proposed policies (small pool), cached on disk: their LPs are slow."""
    from ...terrain.expanded import default_cache_dir

    if not cfg.n_policies:
        return ()
    h = hashlib.blake2b(digest_size=12)
    for part in (small.features, small.next_state if small.is_deterministic else
                 np.zeros(1), np.asarray(small.start)):
        h.update(np.ascontiguousarray(part).tobytes())
    h.update(repr((cfg.seed, cfg.gamma, cfg.n_random, cfg.n_policies, cfg.length,
                   cfg.reach)).encode())
    path = Path(default_cache_dir()) / f"active-policies-{h.hexdigest()}.npy"
    if path.is_file():
        try:
            return tuple(np.load(path))
        except (OSError, ValueError):
            pass
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, word("active-policies")]))
    base = rollout(small, "random", cfg.n_random, cfg.length, rng=rng)
    M0 = visitation_feature_sums(discounted_visitation(base, small.n_states, cfg.gamma),
                                 small.features)
    policies = propose_policies(small, M0, cfg.n_policies, rng=rng, reach=cfg.reach)[0]
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, np.stack(policies))
    except OSError:
        pass
    return tuple(policies)


def build_active_context(cfg: ActiveConfig, terrain=None) -> ActiveContext:
    """Load the terrain, build both pools' features and propose the run's policies."""
    t = _context.load_terrain(cfg.terrain, cfg.gamma) if terrain is None else terrain
    mdp = _context.with_gamma(t.mdp, cfg.gamma)
    R = np.asarray(t.cell_reward, dtype=np.float64)
    feats, mdps = {}, {}
    for p in cfg.pools:
        F = np.asarray(t.features("small"), dtype=np.float64) if p == "small" else \
            scaled_gram_factor(t.features("expanded"))
        feats[p] = F
        mdps[p] = mdp.with_features(F)
    small = mdp.with_features(np.asarray(t.features("small"), dtype=np.float64))
    policies = _run_policies(cfg, small)
    base = {"floor": policy_score(mdp, random_policy(mdp), R)}
    roofs = learning_score(mdp, R, np.column_stack([linear_ceiling_reward(R, feats[p])
                                                    for p in cfg.pools]))
    for p, f in zip(cfg.pools, np.atleast_1d(roofs)):
        base[f"roof_{p}"] = float(f)
    desc = (f"{cfg.terrain}, gamma {cfg.gamma}, pools "
            + ", ".join(f"{p} (d = {feats[p].shape[1]})" for p in cfg.pools))
    return ActiveContext(mdp, R, feats, mdps, policies, base, desc)


# ---------------------------------------------------------------------------
# one trial


@dataclass(frozen=True, eq=False)
class _Inputs:
    config: ActiveConfig
    context: ActiveContext


def _trial(inputs: _Inputs, trial: int):
    """Rows ``(pool, level, strategy, n, trial, seed, f)`` and pick statistics of one trial."""
    cfg, ctx = inputs.config, inputs.context
    seed = cfg.trial_seed(trial)
    mdp = ctx.mdp
    S = mdp.n_states
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0]))
    blocks = [discounted_visitation(rollout(mdp, "random", cfg.n_random, cfg.length, rng=rng),
                                    S, cfg.gamma)]
    for pol in ctx.policies:
        blocks.append(discounted_visitation(rollout(mdp, pol, cfg.per_policy, cfg.length,
                                                    rng=rng), S, cfg.gamma))
    Z = sp.vstack(blocks, format="csr")
    N = Z.shape[0]
    from_policy = np.arange(N) >= cfg.n_random
    v_true = np.asarray(Z @ ctx.reward).ravel()
    init = np.random.default_rng(np.random.SeedSequence([seed, 1])).choice(
        N, cfg.initial, replace=False)
    scores = {lv: multiplicative_noise(v_true, lv, np.random.default_rng(
        np.random.SeedSequence([seed, 2, level_word(lv)]))) for lv in cfg.levels}
    schedule = cfg.schedule
    strategies = {s: make_strategy(s, n_samples=cfg.n_samples) if s in ("epd", "idrl")
                  else make_strategy(s) for s in cfg.strategies}
    rows, picks, chosen = [], {}, {}
    for p in cfg.pools:
        F = ctx.features[p]
        pool = CandidatePool(visitation_feature_sums(Z, F), ctx.mdps[p], Z)
        keys, W = [], []
        for lv in cfg.levels:
            v = scores[lv]
            for name, strat in strategies.items():
                srng = np.random.default_rng(np.random.SeedSequence(
                    [seed, 3, word(p), level_word(lv), word(name)]))
                scored = list(init)
                for i, n in enumerate(schedule):
                    model = BayesianDMIRL(noise=cfg.noise).fit(pool.psi[scored], v[scored])
                    keys.append((lv, name, n))
                    W.append(model.coef_)
                    if i + 1 < len(schedule):
                        b = schedule[i + 1] - n
                        new = strat.select(pool, np.asarray(scored), model, b, srng)
                        scored.extend(int(j) for j in new)
                picks[(p, lv, name)] = float(from_policy[scored[cfg.initial:]].mean())
                chosen[(p, lv, name)] = scored[cfg.initial:]
        f = np.atleast_1d(learning_score(mdp, ctx.reward, F @ np.column_stack(W)))
        rows += [(p, lv, name, n, int(trial), seed, float(fi))
                 for (lv, name, n), fi in zip(keys, f)]
    # Adaptivity: how many picks a rule shares between the lowest and the highest
    # noise level (same trial, same pool, different scores of the same candidates).
    lo, hi = cfg.levels[0], cfg.levels[-1]
    for p in cfg.pools:
        for name in cfg.strategies:
            a, b = chosen[(p, lo, name)], chosen[(p, hi, name)]
            picks[(p, "shared", name)] = len(set(a) & set(b)) / max(1, len(a))
    return rows, picks


# ---------------------------------------------------------------------------
# the run and its summary


def _se(x) -> float:
    return cell_stats(x)["se"] if np.size(x) > 1 else 0.0


@dataclass(frozen=True, eq=False)
class ActiveResult(Result):
    """Rows of the protocol, the baselines, timing and pick statistics."""

    config: ActiveConfig
    policy_pick_fraction: dict = field(default_factory=dict)

    columns = CSV_COLUMNS

    def csv_fields(self, row) -> list:
        p, lv, s, n, t, seed, f = row
        return [p, repr(float(lv)), s, str(n), str(t), str(seed), repr(f)]

    def f(self, pool, level, strategy) -> np.ndarray:
        """``(trials, len(schedule))`` f of one curve."""
        sched = self.config.schedule
        pos = {n: i for i, n in enumerate(sched)}
        trials = sorted({r[4] for r in self.rows})
        tpos = {t: i for i, t in enumerate(trials)}
        out = np.full((len(trials), len(sched)), np.nan)
        for r in self.rows:
            if r[0] == pool and float(r[1]) == float(level) and r[2] == strategy:
                out[tpos[r[4]], pos[r[3]]] = r[6]
        return out

    def needed(self, pool, level, strategy, target) -> np.ndarray:
        """Per trial, the fewest scored trajectories from which on f stays >= target.

        ``inf`` when f is below the target at ``max_scored``. "Stays" because f
        is not monotone in the number of scores (a lucky early fit would
        otherwise count as reaching the target).
        """
        F = self.f(pool, level, strategy)
        sched = np.array(self.config.schedule, dtype=float)
        stays = np.flip(np.logical_and.accumulate(np.flip(F >= target, 1), 1), 1)
        return np.where(stays[:, -1], sched[np.argmax(stays, 1)], np.inf)

    def goal(self, pool, level, at=15, random_at=None) -> dict:
        """Does some active rule reach, with ``at`` scored, random's f with ``random_at``?"""
        random_at = random_at or self.config.max_scored
        sched = list(self.config.schedule)
        fr = self.f(pool, level, "random")[:, sched.index(random_at)]
        out: dict[str, Any] = dict(random=float(fr.mean()), random_se=_se(fr), rules={})
        for s in self.config.strategies:
            if s == "random":
                continue
            fa = self.f(pool, level, s)[:, sched.index(at)]
            out["rules"][s] = dict(mean=float(fa.mean()), se=_se(fa),
                                   met=bool(fa.mean() >= fr.mean()))
        return out


def run_active(cfg: ActiveConfig, context: ActiveContext | None = None, *, jobs: int = 1,
               terrain=None) -> ActiveResult:
    """Run every trial of the protocol (in ``jobs`` loky processes; rows do not depend on it)."""
    check_jobs(jobs)
    t0 = time.perf_counter()
    ctx = build_active_context(cfg, terrain) if context is None else context
    t_ctx = time.perf_counter() - t0
    inputs = _Inputs(cfg, ctx)
    # small dense algebra in a loop: one BLAS thread per trial
    results = run_trials(_trial, [(inputs, t) for t in range(cfg.trials)], jobs=jobs,
                         blas_threads=1)
    rows: list[tuple] = []
    picks: dict[tuple, list] = {}
    for r, pk in results:
        rows += r
        for key, val in pk.items():
            picks.setdefault(key, []).append(val)
    order = {s: i for i, s in enumerate(cfg.strategies)}
    rows.sort(key=lambda r: (cfg.pools.index(r[0]), cfg.levels.index(r[1]), order[r[2]],
                             r[3], r[4]))
    frac = {f"{p}|{lv if isinstance(lv, str) else format(lv, 'g')}|{s}": float(np.mean(v))
            for (p, lv, s), v in picks.items()}
    info = dict(jobs=jobs, context=ctx.description, context_time_s=t_ctx,
                n_pool=cfg.n_random + len(ctx.policies) * cfg.per_policy)
    return ActiveResult(cfg, rows, dict(ctx.baselines), time.perf_counter() - t0, info, frac)


# ---------------------------------------------------------------------------
# tables and plots


_LABELS = {"random": "random (control)", "d-optimal": "D-optimal", "max-variance":
           "max posterior variance", "epd": "expected policy divergence", "idrl": "IDRL"}


def rule_label(strategy: str) -> str:
    """A selection rule's name for people: ``"idrl"`` -> ``"IDRL"``."""
    return _LABELS.get(strategy, strategy)


def format_needed(x, cap: int = 30) -> str:
    """``median [q1, q3] (m never)`` of per-trial counts; ``>cap`` stands for never."""
    miss = int((~np.isfinite(x)).sum())
    if miss == x.size:
        return "never"
    # quantiles that are data values (a trial's count or "never"), not interpolations
    med, q1, q3 = np.percentile(x, [50, 25, 75], method="inverted_cdf")
    q = lambda v: f"{v:g}" if np.isfinite(v) else f">{cap}"  # noqa: E731
    return f"{q(med)} [{q(q1)}, {q(q3)}]" + (f" ({miss} never)" if miss else "")


def markdown_report(res: ActiveResult, command=None) -> str:
    """``active.md``: per pool and level, f at chosen counts and the counts to reach targets."""
    cfg = res.config
    sched = list(cfg.schedule)
    def label(s: str) -> str:
        return _LABELS.get(s, s)
    doc = Report(cfg.title)
    if command:
        doc.paragraph("```bash", command, "```")
    doc.paragraph(f"{res.info.get('context', '')}; {cfg.trials} trials, seed {cfg.seed}; "
                  f"pool of {res.info.get('n_pool')} candidates ({cfg.n_random} random "
                  f"rollouts + {cfg.n_policies} proposed policies x {cfg.per_policy}), "
                  f"length {cfg.length}; {cfg.initial} random picks first, then one at a "
                  f"time to {cfg.single_until}, then batches of {cfg.batch}; model: "
                  f"BayesianDMIRL({cfg.noise} noise, evidence-maximised); wall time "
                  f"{res.wall_time:.1f} s with {res.info.get('jobs')} job(s).")
    doc.paragraph("Baselines: " + ", ".join(f"{k} {v:.3f}" for k, v in res.baselines.items()))
    show = [n for n in (5, 10, 15, 20, 30) if n in sched]
    for p in cfg.pools:
        doc.heading(f"{p} pool", 2)
        for lv in cfg.levels:
            doc.heading(f"eta = {lv:g}", 3)
            rows = []
            for s in cfg.strategies:
                F = res.f(p, lv, s)
                cells = [f"{np.nanmean(F[:, sched.index(n)]):.3f} ± "
                         f"{_se(F[:, sched.index(n)]):.3f}" for n in show]
                need = [format_needed(res.needed(p, lv, s, t), cfg.max_scored)
                        for t in cfg.targets]
                frac = res.policy_pick_fraction.get(f"{p}|{lv:g}|{s}")
                rows.append([label(s), *cells, *need, f"{frac:.0%}"])
            doc.table(["rule"] + [f"f at {n}" for n in show]
                      + [f"n to f >= {t:g}" for t in cfg.targets] + ["picks from policies"],
                      rows)
    doc.heading(f"Adaptivity: picks shared between eta = {cfg.levels[0]:g} and eta = "
                f"{cfg.levels[-1]:g}", 2)
    doc.table(["rule", *cfg.pools],
              [[label(s)] + ["-" if c is None else f"{c:.0%}" for c in
                             (res.policy_pick_fraction.get(f"{p}|shared|{s}")
                              for p in cfg.pools)] for s in cfg.strategies],
              caption="Same trial, same pool of candidates, different judge's scores: the "
                      "fraction of a rule's picks made at both noise levels (a rule that "
                      "ignores the scores shares all of them; random shares by chance).")
    doc.heading(f"Goal: <= 15 scored (actively chosen) reach random's f at {cfg.max_scored}",
                2)
    rows = []
    for p in cfg.pools:
        for lv in cfg.levels:
            if 15 not in sched or cfg.max_scored not in sched:
                continue
            g = res.goal(p, lv)
            best = max(g["rules"].items(), key=lambda kv: kv[1]["mean"])
            met = [label(s) for s, d in g["rules"].items() if d["met"]] or ["none"]
            rows.append([p, f"{lv:g}", f"{g['random']:.3f} ± {g['random_se']:.3f}",
                         f"{label(best[0])} {best[1]['mean']:.3f} ± {best[1]['se']:.3f}",
                         ", ".join(met)])
    doc.table(["pool", "eta", "random at 30", "best rule at 15", "met by"], rows)
    doc.paragraph("f is the paper's learning score of the posterior-mean reward; ± one "
                  "standard error over trials; 'n to f >= x' is the median over trials of "
                  "the fewest scored trajectories (the counts of the schedule) from which on "
                  "f stays >= x, with the interquartile range, and how many trials never got "
                  f"there within {cfg.max_scored}.")
    return str(doc)


def plot_active(res: ActiveResult, path=None):
    """f against the number scored, one panel per (pool, level), one line per rule.

    Returns
    -------
    matplotlib.figure.Figure
        Mean f ± one standard error over trials; dotted floor, dashed roof.
    """
    cfg = res.config
    sched = np.array(cfg.schedule)
    panels = []
    for i, p in enumerate(cfg.pools):
        for j, lv in enumerate(cfg.levels):
            curves = []
            for s in cfg.strategies:
                F = res.f(p, lv, s)
                se = np.nanstd(F, 0, ddof=1) / math.sqrt(F.shape[0]) if F.shape[0] > 1 else 0
                curves.append(Curve(sched, np.nanmean(F, 0), se, _LABELS.get(s, s),
                                    kind="band", band=dict(alpha=0.15),
                                    style=dict(color="k", lw=2) if s == "random"
                                    else dict(lw=1.3)))
            rules = [Rule(res.baselines["floor"], dict(color="0.5", ls=":", lw=1))]
            roof = res.baselines.get(f"roof_{p}")
            if roof is not None:
                rules.append(Rule(roof, dict(color="0.3", ls="--", lw=1)))
            panels.append(Panel(curves, rules, title=f"{p} pool, eta = {lv:g}",
                                xlabel="scored trajectories" if i == len(cfg.pools) - 1
                                else "", ylabel="f" if j == 0 else "", ylim=None,
                                legend=7 if i == j == 0 else None))
    return draw(panels, path, ncols=len(cfg.levels), dpi=100, sharex=True,
                figsize=(4.2 * len(cfg.levels), 3.4 * len(cfg.pools)),
                suptitle=f"{cfg.title} ({cfg.trials} trials, ± s.e.; dotted floor, "
                         "dashed roof)")


# ---------------------------------------------------------------------------
# outputs


def output_files(res: ActiveResult, command=None, plot: bool = True) -> dict:
    """The files of the protocol: ``{key: (name, write)}`` for ``csv``, ``md``, ``png``, ``json``."""
    cfg = res.config
    goal = {f"{p}|{lv:g}": res.goal(p, lv) for p in cfg.pools for lv in cfg.levels
            if 15 in cfg.schedule}
    needed = {f"{p}|{lv:g}|{s}|{t:g}": [None if not np.isfinite(x) else float(x)
                                         for x in res.needed(p, lv, s, t)]
              for p in cfg.pools for lv in cfg.levels for s in cfg.strategies
              for t in cfg.targets}
    meta = dict(config={k: v for k, v in dataclasses.asdict(cfg).items() if k != "quick"},
                baselines=res.baselines, wall_time_s=res.wall_time, info=res.info,
                goal=goal, needed=needed, policy_pick_fraction=res.policy_pick_fraction,
                **environment())
    files = {"csv": (f"{cfg.name}.csv", res.to_csv),
             "md": (f"{cfg.name}.md", text_writer(markdown_report(res, command)))}
    if plot:
        files["png"] = (f"{cfg.name}.png", lambda path: plot_active(res, path))
    files["json"] = (f"{cfg.name}.json", json_writer(meta))
    return files


def write_active_outputs(res: ActiveResult, out_dir, command=None, plot: bool = True) -> dict:
    """Write ``active.csv``, ``active.md``, ``active.png`` and ``active.json`` into ``out_dir``."""
    return write_files(out_dir, output_files(res, command, plot))


def load_active_result(out_dir, name: str = "active") -> ActiveResult:
    """An :class:`ActiveResult` back from ``active.csv`` and ``active.json`` (re-table, re-plot)."""
    out = Path(out_dir)
    meta = json.loads((out / f"{name}.json").read_text(encoding="utf-8"))
    conf: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v
                            for k, v in meta["config"].items()}
    cfg = ActiveConfig(**conf)
    rows = []
    lines = (out / f"{name}.csv").read_text(encoding="utf-8").splitlines()
    if tuple(lines[0].split(",")) != CSV_COLUMNS:
        raise ValueError(f"{out / name}.csv: expected columns {','.join(CSV_COLUMNS)}")
    for line in lines[1:]:
        p, lv, st, n, t, seed, f = line.split(",")
        rows.append((p, float(lv), st, int(n), int(t), int(seed), float(f)))
    return ActiveResult(cfg, rows, meta["baselines"], meta["wall_time_s"], meta["info"],
                        meta["policy_pick_fraction"])
