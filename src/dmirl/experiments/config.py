"""Experiment configurations: TOML read into frozen dataclasses, in one place.

Every protocol reads its TOML with :func:`read_toml` and checks it with the
validators here (:func:`section`, :func:`check_keys`, :func:`one_of`, ...), so
errors look alike and name the key.

One :class:`ExperimentConfig` describes everything a figure of the paper
varies (docs/design.md, "Experiments"): the terrain and feature pool, the
demonstrators and the trajectory length, the judge's corruption (noise level
``eta`` or number of quantisation ``bins``), the estimator, the trajectory
counts and the trials, and the numbers the paper states for it.
:func:`dmirl.experiments.run` executes any config; adding a figure means
adding a TOML file. The method comparison and active selection reuse its
sections where they can (:mod:`dmirl.experiments.protocols`).

The shipped configs live in ``dmirl/experiments/configs/*.toml`` and are
listed by :func:`available_figures`. The file format, section by section::

    figure = "fig1c"              # the name used in file names and the CLI
    title = "..."                 # the plot title
    x = "n_trajectories"          # or "level": what the plot's x axis shows
    band = "se"                   # "se" error bars or "sd" shaded band
    companion_of = "fig1d"        # optional: a comparison figure beside a paper figure

    [terrain]
    name = "yell-road"            # dmirl.terrain.load name
    features = "small"            # or "expanded"
    gamma = 0.95
    split = "none"                # or "halves": learn on the left, score on the right

    [trajectories]
    demonstrators = "random"      # or "transfer" (three demonstrators on the left half)
    length = 50                   # states per trajectory
    counts = [5, 10, 30]          # or {start = 5, stop = 30, step = 1}
    nested = true                 # a trial's first n trajectories (learning curve)

    [judge]
    condition = "eta"             # or "bins"
    levels = [0, 0.5, 2]
    bin_range = "possible"        # bins only: "possible" or "observed"

    [estimator]
    method = "l2"                 # "l2" | "linf" | "lasso" | "ridge" | "enet"
    alpha = 1e-3
    column_scaling = "auto"       # scaling from M itself: "auto" | "max" | "none"
    feature_scale = "std"         # or scaling from Phi (dmirl.scaling): "none" | "max" | "std"
    scale_states = "train"        # states Phi's scale is measured over: "train" | "train+eval"
    l1_ratio = 0.5                # enet only
    cv = false                    # true: alpha by cross-validation on the scores (DMIRLCV)
    tol = 1e-6                    # lasso / enet: relative duality gap
    max_iter = 1000               # lasso: working-set iterations

    [[variants]]                  # optional: a comparison figure, one line per
    label = "ridge, LOO"          # estimator, all fitted on the same trajectories
    method = "ridge"              # and scores (keys as in [estimator])
    feature_scale = "std"
    cv = true

    [trials]
    count = 20
    seed = 0

    [quick]                       # overrides for --quick smoke runs
    trials = 2
    counts = [5, 30]
    levels = [0, 2]

    [[paper]]                     # the paper's stated numbers, shown beside ours
    level = 2
    n_trajectories = 9
    relation = ">="               # ">=", ">", "~" (about)
    value = 0.80
    statement = "about 0.8 with eta = 2 after 9 trajectories"
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib as _toml
else:  # pragma: no cover - Python 3.10
    import tomli as _toml

__all__ = [
    "ConfigError",
    "EstimatorConfig",
    "ExperimentConfig",
    "JudgeConfig",
    "PaperTarget",
    "TerrainConfig",
    "TrajectoryConfig",
    "TrialConfig",
    "available_figures",
    "check_keys",
    "finite_real",
    "load_config",
    "one_of",
    "parse_config",
    "positive_int",
    "read_toml",
    "require",
    "section",
    "shipped_config",
]

_FEATURE_POOLS = ("small", "expanded")
_SPLITS = ("none", "halves")
_DEMONSTRATORS = ("random", "transfer")
_CONDITIONS = ("eta", "bins")
_BIN_RANGES = ("possible", "observed")
_METHODS = ("l2", "linf", "lasso", "ridge", "enet")
_SCALINGS = ("auto", "max", "none")
_FEATURE_SCALES = ("none", "max", "std")
_SCALE_STATES = ("train", "train+eval")
_ESTIMATOR_KEYS = ("method", "alpha", "column_scaling", "feature_scale", "scale_states",
                   "l1_ratio", "cv", "tol", "max_iter")
_RELATIONS = (">=", ">", "~", "<=", "<")
_X_AXES = ("n_trajectories", "level")
_BANDS = ("se", "sd")


class ConfigError(ValueError):
    """A config file or mapping is malformed; the message names the key."""


def require(mapping: Mapping, key: str, where: str):
    """``mapping[key]``, or a :class:`ConfigError` naming the missing key."""
    if key not in mapping:
        raise ConfigError(f"{where}: missing required key {key!r}")
    return mapping[key]


def one_of(value, allowed, name):
    """``value`` if it is one of ``allowed``, else a :class:`ConfigError` naming ``name``."""
    if value not in allowed:
        raise ConfigError(f"{name}: must be one of {allowed}, got {value!r}")
    return value


def positive_int(value, name, minimum=1):
    """``value`` as an int if it is an integer >= ``minimum`` (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{name}: must be an integer >= {minimum}, got {value!r}")
    return int(value)


def finite_real(value, name, low=None, high=None, high_open=False):
    """``value`` as a float if it is finite and in ``[low, high]`` (``high`` open)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{name}: must be a finite number, got {value!r}")
    value = float(value)
    if low is not None and value < low:
        raise ConfigError(f"{name}: must be >= {low}, got {value}")
    if high is not None and (value >= high if high_open else value > high):
        raise ConfigError(f"{name}: must be {'<' if high_open else '<='} {high}, got {value}")
    return value


def check_keys(mapping: Mapping, allowed, where: str):
    """Raise a :class:`ConfigError` listing the keys of ``mapping`` not in ``allowed``."""
    unknown = sorted(set(mapping) - set(allowed))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")


@dataclass(frozen=True)
class TerrainConfig:
    """Which terrain, feature pool, discount and split (docs/design.md, "Terrain")."""

    name: str = "yell-road"
    features: str = "small"
    gamma: float = 0.95
    split: str = "none"

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"terrain.name: must be a non-empty string, got {self.name!r}")
        one_of(self.features, _FEATURE_POOLS, "terrain.features")
        object.__setattr__(self, "gamma", finite_real(self.gamma, "terrain.gamma", 0.0, 1.0,
                                                high_open=True))
        one_of(self.split, _SPLITS, "terrain.split")


@dataclass(frozen=True)
class TrajectoryConfig:
    """Who demonstrates, how long, and how many trajectories (docs/design.md, "Experiments")."""

    counts: tuple = (5, 10, 15, 20, 25, 30)
    length: int = 50
    demonstrators: str = "random"
    nested: bool = True

    def __post_init__(self):
        counts = tuple(positive_int(c, "trajectories.counts[]") for c in self.counts)
        if not counts:
            raise ConfigError("trajectories.counts: needs at least one count")
        if len(set(counts)) != len(counts):
            raise ConfigError(f"trajectories.counts: duplicates in {counts}")
        object.__setattr__(self, "counts", tuple(sorted(counts)))
        object.__setattr__(self, "length", positive_int(self.length, "trajectories.length"))
        one_of(self.demonstrators, _DEMONSTRATORS, "trajectories.demonstrators")
        if not isinstance(self.nested, bool):
            raise ConfigError(f"trajectories.nested: must be true or false, got {self.nested!r}")


@dataclass(frozen=True)
class JudgeConfig:
    """The synthetic expert's corruption: noise ``eta`` or quantisation ``bins``.

    See docs/design.md, "Scores and noise".
    """

    condition: str = "eta"
    levels: tuple = (0.0,)
    bin_range: str = "possible"

    def __post_init__(self):
        one_of(self.condition, _CONDITIONS, "judge.condition")
        if not self.levels:
            raise ConfigError("judge.levels: needs at least one level")
        if self.condition == "eta":
            levels = tuple(finite_real(v, "judge.levels[]", 0.0) for v in self.levels)
        else:
            levels = tuple(positive_int(v, "judge.levels[] (bins)") for v in self.levels)
        if len(set(levels)) != len(levels):
            raise ConfigError(f"judge.levels: duplicates in {levels}")
        object.__setattr__(self, "levels", levels)
        one_of(self.bin_range, _BIN_RANGES, "judge.bin_range")


@dataclass(frozen=True)
class EstimatorConfig:
    """Arguments of :class:`dmirl.DMIRL` / :class:`dmirl.DMIRLCV` (docs/design.md, "The method").

    ``feature_scale`` (None: not used) is a :func:`dmirl.scaling.feature_scale`
    method computed from ``Phi`` over the training states (``scale_states =
    "train"``) or over the training and evaluation states (``"train+eval"``,
    both known to the learner); ``cv`` chooses ``alpha`` by cross-validation on
    the scores; ``label`` names the line of a comparison figure.
    """

    method: str = "l2"
    alpha: float = 1e-3
    column_scaling: str = "auto"
    tol: float = 1e-6
    max_iter: int = 1000
    feature_scale: str | None = None
    scale_states: str = "train"
    l1_ratio: float = 0.5
    cv: bool = False
    label: str = ""

    def __post_init__(self):
        one_of(self.method, _METHODS, "estimator.method")
        object.__setattr__(self, "alpha", finite_real(self.alpha, "estimator.alpha", 0.0))
        one_of(self.column_scaling, _SCALINGS, "estimator.column_scaling")
        if self.feature_scale is not None:
            one_of(self.feature_scale, _FEATURE_SCALES, "estimator.feature_scale")
            if self.column_scaling != "auto":
                raise ConfigError("estimator.feature_scale, estimator.column_scaling: give "
                                  "one of them, not both")
        one_of(self.scale_states, _SCALE_STATES, "estimator.scale_states")
        l1 = finite_real(self.l1_ratio, "estimator.l1_ratio", 0.0, 1.0, high_open=True)
        object.__setattr__(self, "l1_ratio", l1)
        if not isinstance(self.cv, bool):
            raise ConfigError(f"estimator.cv: must be true or false, got {self.cv!r}")
        if self.cv and self.method not in ("lasso", "ridge", "enet"):
            raise ConfigError(f"estimator.cv: needs a penalised method (lasso, ridge, "
                              f"enet), got {self.method!r}")
        if self.method in ("lasso", "ridge", "enet") and not self.cv and self.alpha <= 0:
            raise ConfigError(f"estimator.alpha: must be > 0 for {self.method}, got "
                              f"{self.alpha}")
        if not isinstance(self.label, str):
            raise ConfigError(f"estimator.label: must be a string, got {self.label!r}")
        if not self.label:
            object.__setattr__(self, "label", self.describe())
        tol = finite_real(self.tol, "estimator.tol", 0.0)
        if tol <= 0:
            raise ConfigError(f"estimator.tol: must be > 0, got {tol}")
        object.__setattr__(self, "tol", tol)
        object.__setattr__(self, "max_iter", positive_int(self.max_iter, "estimator.max_iter"))

    def describe(self) -> str:
        """A short name: ``"lasso α=0.001, Phi-std (train+eval)"``."""
        name = self.method
        if self.method == "enet":
            name += f" l1={self.l1_ratio:g}"
        if self.cv:
            name += ", α by CV"
        elif self.method in ("lasso", "ridge", "enet"):
            name += f" α={self.alpha:g}"
        if self.feature_scale is not None:
            scale = f"Phi-{self.feature_scale}"
            if self.feature_scale != "none":
                scale += f" ({self.scale_states})"
        else:
            auto = "max" if self.method == "lasso" else "none"
            cs = auto if self.column_scaling == "auto" else self.column_scaling
            scale = "M-max" if cs == "max" else "unscaled"
        return f"{name}, {scale}"


@dataclass(frozen=True)
class TrialConfig:
    """Number of independent trials and the base seed."""

    count: int = 20
    seed: int = 0

    def __post_init__(self):
        object.__setattr__(self, "count", positive_int(self.count, "trials.count"))
        object.__setattr__(self, "seed", positive_int(self.seed, "trials.seed", minimum=0))


@dataclass(frozen=True)
class PaperTarget:
    """A number the paper states for a figure (shown beside ours in FIG.md)."""

    level: float
    value: float
    relation: str = "~"
    n_trajectories: int | None = None
    statement: str = ""

    def __post_init__(self):
        object.__setattr__(self, "level", finite_real(self.level, "paper.level"))
        object.__setattr__(self, "value", finite_real(self.value, "paper.value"))
        one_of(self.relation, _RELATIONS, "paper.relation")
        if self.n_trajectories is not None:
            object.__setattr__(self, "n_trajectories",
                               positive_int(self.n_trajectories, "paper.n_trajectories"))

    def met(self, measured: float, tolerance: float = 0.02) -> bool:
        """Whether ``measured`` satisfies the stated relation ('~' within ``tolerance``)."""
        if self.relation == ">=":
            return measured >= self.value
        if self.relation == ">":
            return measured > self.value
        if self.relation == "<=":
            return measured <= self.value
        if self.relation == "<":
            return measured < self.value
        return abs(measured - self.value) <= tolerance


@dataclass(frozen=True)
class ExperimentConfig:
    """One figure as data; see the module docstring for the TOML layout."""

    figure: str
    title: str = ""
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    trajectories: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    judge: JudgeConfig = field(default_factory=JudgeConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    trials: TrialConfig = field(default_factory=TrialConfig)
    paper: tuple = ()
    x: str = "n_trajectories"
    band: str = "se"
    quick: Mapping | None = None
    variants: tuple = ()
    companion_of: str | None = None

    def __post_init__(self):
        if not isinstance(self.figure, str) or not self.figure.isidentifier():
            raise ConfigError(f"figure: must be a short identifier such as 'fig1c', "
                              f"got {self.figure!r}")
        one_of(self.x, _X_AXES, "x")
        one_of(self.band, _BANDS, "band")
        if self.x == "level" and len(self.trajectories.counts) != 1:
            raise ConfigError("x = 'level' needs exactly one trajectory count, got "
                              f"{self.trajectories.counts}")
        if self.trajectories.demonstrators == "transfer" and self.terrain.split != "halves":
            raise ConfigError("trajectories.demonstrators = 'transfer' needs "
                              "terrain.split = 'halves' (learn on the left half, "
                              "evaluate on the right)")
        object.__setattr__(self, "paper", tuple(self.paper))
        object.__setattr__(self, "variants", tuple(self.variants))
        labels = [v.label for v in self.variants]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"variants: labels must be distinct, got {labels}")
        if self.companion_of is not None and not (
                isinstance(self.companion_of, str) and self.companion_of.isidentifier()):
            raise ConfigError(f"companion_of: must be a figure name such as 'fig1d', got "
                              f"{self.companion_of!r}")
        if self.variants and self.x != "n_trajectories":
            raise ConfigError("variants: a comparison figure needs x = 'n_trajectories'")
        if self.quick is not None:
            check_keys(self.quick, ("trials", "counts", "levels"), "quick")

    # -- derived configs ---------------------------------------------------
    def replace(self, **changes) -> ExperimentConfig:
        """A copy with top-level fields replaced (sections as whole dataclasses)."""
        return dataclasses.replace(self, **changes)

    def with_overrides(self, *, terrain: str | None = None, trials: int | None = None,
                       seed: int | None = None) -> ExperimentConfig:
        """A copy with the CLI's common overrides applied."""
        cfg = self
        if terrain is not None:
            cfg = cfg.replace(terrain=dataclasses.replace(cfg.terrain, name=terrain))
        if trials is not None or seed is not None:
            cfg = cfg.replace(trials=TrialConfig(
                count=cfg.trials.count if trials is None else trials,
                seed=cfg.trials.seed if seed is None else seed))
        return cfg

    def quick_version(self) -> ExperimentConfig:
        """The small smoke-run version (``--quick``): the ``[quick]`` overrides.

        Without a ``[quick]`` section: 2 trials, the first and last trajectory
        count, the first and last level.
        """
        q = dict(self.quick or {})
        counts = tuple(q.get("counts", sorted({self.trajectories.counts[0],
                                               self.trajectories.counts[-1]})))
        levels = tuple(q.get("levels", tuple(dict.fromkeys(
            (self.judge.levels[0], self.judge.levels[-1])))))
        trials = q.get("trials", 2)
        return self.replace(
            trajectories=dataclasses.replace(self.trajectories, counts=counts),
            judge=dataclasses.replace(self.judge, levels=levels),
            trials=TrialConfig(count=min(trials, self.trials.count), seed=self.trials.seed),
        )

    @property
    def max_trajectories(self) -> int:
        return self.trajectories.counts[-1]

    @property
    def n_runs(self) -> int:
        """Number of rows of the figure's CSV: levels x counts x trials (x variants)."""
        return (len(self.judge.levels) * len(self.trajectories.counts) * self.trials.count
                * max(1, len(self.variants)))

    @property
    def estimators(self) -> tuple:
        """The estimator configs a trial fits: the variants, or the one estimator."""
        return self.variants or (self.estimator,)


def _counts(value, where="trajectories.counts"):
    if isinstance(value, Mapping):
        check_keys(value, ("start", "stop", "step"), where)
        start = positive_int(require(value, "start", where), f"{where}.start")
        stop = positive_int(require(value, "stop", where), f"{where}.stop")
        step = positive_int(value.get("step", 1), f"{where}.step")
        if stop < start:
            raise ConfigError(f"{where}: stop {stop} < start {start}")
        return tuple(range(start, stop + 1, step))
    if isinstance(value, (list, tuple)):
        return tuple(value)
    raise ConfigError(f"{where}: expected a list of integers or a table "
                      f"{{start, stop, step}}, got {value!r}")


def section(raw: Mapping, name: str, keys) -> dict:
    """The TOML table ``raw[name]`` (empty when absent) as a dict, its keys checked.

    Lists become tuples (config dataclasses are frozen and hashable).

    Raises
    ------
    ConfigError
        ``[name]`` is not a table, or has a key not in ``keys``.
    """
    sec = raw.get(name, {})
    if not isinstance(sec, Mapping):
        raise ConfigError(f"[{name}]: must be a table, got {type(sec).__name__}")
    check_keys(sec, keys, f"[{name}]")
    return {k: tuple(v) if isinstance(v, list) else v for k, v in sec.items()}


def parse_config(raw: Mapping[str, Any]) -> ExperimentConfig:
    """Build an :class:`ExperimentConfig` from a parsed TOML mapping.

    Raises
    ------
    ConfigError
        Naming the offending key, for unknown keys, missing keys or bad values.
    """
    if not isinstance(raw, Mapping):
        raise ConfigError(f"config: expected a mapping, got {type(raw).__name__}")
    check_keys(raw, ("figure", "title", "x", "band", "terrain", "trajectories",
                         "judge", "estimator", "trials", "quick", "paper", "variants",
                         "companion_of"),
                   "config")

    def traj_convert(kw):
        if "counts" in kw:
            kw["counts"] = _counts(kw["counts"])
        return kw

    paper = raw.get("paper", [])
    if not isinstance(paper, list):
        raise ConfigError("[[paper]]: must be an array of tables")
    targets = []
    for i, p in enumerate(paper):
        check_keys(p, ("level", "value", "relation", "n_trajectories", "statement"),
                       f"[[paper]] #{i}")
        targets.append(PaperTarget(level=require(p, "level", f"[[paper]] #{i}"),
                                   value=require(p, "value", f"[[paper]] #{i}"),
                                   relation=p.get("relation", "~"),
                                   n_trajectories=p.get("n_trajectories"),
                                   statement=p.get("statement", "")))
    variants = raw.get("variants", [])
    if not isinstance(variants, list):
        raise ConfigError("[[variants]]: must be an array of tables")
    parsed_variants = []
    for i, v in enumerate(variants):
        if not isinstance(v, Mapping):
            raise ConfigError(f"[[variants]] #{i}: must be a table")
        check_keys(v, _ESTIMATOR_KEYS + ("label",), f"[[variants]] #{i}")
        try:
            parsed_variants.append(EstimatorConfig(**v))
        except ConfigError as exc:
            raise ConfigError(f"[[variants]] #{i}: {exc}") from None
    quick = raw.get("quick")
    if quick is not None:
        quick = dict(quick)
        if "counts" in quick:
            quick["counts"] = _counts(quick["counts"], "quick.counts")
    return ExperimentConfig(
        figure=require(raw, "figure", "config"),
        title=raw.get("title", ""),
        terrain=TerrainConfig(**section(raw, "terrain", ("name", "features", "gamma",
                                                         "split"))),
        trajectories=TrajectoryConfig(**traj_convert(section(
            raw, "trajectories", ("counts", "length", "demonstrators", "nested")))),
        judge=JudgeConfig(**section(raw, "judge", ("condition", "levels", "bin_range"))),
        estimator=EstimatorConfig(**section(raw, "estimator", _ESTIMATOR_KEYS)),
        trials=TrialConfig(**section(raw, "trials", ("count", "seed"))),
        paper=tuple(targets),
        x=raw.get("x", "n_trajectories"),
        band=raw.get("band", "se"),
        quick=quick,
        variants=tuple(parsed_variants),
        companion_of=raw.get("companion_of"),
    )


def shipped_config(name: str, folder: str = ""):
    """The resource of a shipped config ``configs/[folder/]name.toml`` (may not exist)."""
    base = resources.files("dmirl.experiments") / "configs"
    return (base / folder if folder else base) / f"{name}.toml"


def read_toml(name_or_path, *, kind: str = "figure", folder: str = "",
              choices=()) -> dict:
    """The parsed TOML of a shipped config (by name) or of any file (by path).

    Every protocol reads its config here, then builds its frozen dataclass.

    Parameters
    ----------
    name_or_path : str, Path or importlib.resources.abc.Traversable
        A path (ending in ``.toml`` or existing), the name of a shipped config,
        or a package resource (:func:`shipped_config`).
    kind : str
        What the config is (``"figure"``, ``"comparison"``), for the messages.
    folder : str
        The shipped configs' subfolder of ``configs/``.
    choices : sequence of str
        The shipped names, listed when ``name_or_path`` is none of them.

    Raises
    ------
    FileNotFoundError
        A path that is not a file.
    ConfigError
        An unknown name, or invalid TOML.
    """
    if not isinstance(name_or_path, (str, os.PathLike)):  # a resource of a package
        text = name_or_path.read_text(encoding="utf-8")
    elif (path := Path(name_or_path)).suffix == ".toml" or path.exists():
        if not path.is_file():
            raise FileNotFoundError(f"config: no such file {path}")
        text = path.read_text(encoding="utf-8")
    else:
        res = shipped_config(str(name_or_path), folder)
        if not res.is_file():
            listed = f"; shipped {kind}s: {', '.join(choices)}" if choices else ""
            raise ConfigError(f"config: unknown {kind} {name_or_path!r}{listed}")
        text = res.read_text(encoding="utf-8")
    try:
        return _toml.loads(text)
    except _toml.TOMLDecodeError as exc:
        raise ConfigError(f"config {name_or_path}: invalid TOML: {exc}") from None


#: Shipped configs of other protocols (read by their own modules, e.g.
#: ``active.toml`` by :mod:`dmirl.experiments.protocols.active_selection`).
_PROTOCOL_CONFIGS = frozenset({"active"})


def available_figures(kind: str = "any") -> tuple:
    """Names of the shipped figure configs, sorted (``fig1b``, ``fig1c``, ...).

    Parameters
    ----------
    kind : {"any", "paper", "companion"}
        ``"paper"``: the paper's figures; ``"companion"``: the comparison
        figures beside them (configs with ``companion_of``); ``"any"``: both.
        Configs of other protocols (``active``) are never listed.
    """
    base = resources.files("dmirl.experiments") / "configs"
    names = tuple(sorted(p.name[:-5] for p in base.iterdir()
                         if p.name.endswith(".toml") and p.name[:-5] not in _PROTOCOL_CONFIGS))
    if kind == "any":
        return names
    if kind not in ("paper", "companion"):
        raise ValueError(f"kind: must be 'any', 'paper' or 'companion', got {kind!r}")
    companion = {n for n in names if read_toml(n).get("companion_of") is not None}
    return tuple(n for n in names if (n in companion) == (kind == "companion"))


def load_config(name_or_path) -> ExperimentConfig:
    """Load a shipped figure config by name (``"fig1c"``) or any TOML file by path."""
    return parse_config(read_toml(name_or_path, choices=available_figures()))
