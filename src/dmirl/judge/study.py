"""Making a study (terrain, trajectories, scale, judges) and loading it back.

A study is everything in one database (:mod:`dmirl.judge.storage`): its
configuration, the aerial image, the feature matrix ``Phi (S, k)``, the true
cell reward when there is one, and the trajectories with their ``k`` slots.
:class:`Study` is the loaded, read-only view the app and the refit use.

Gold items. With ``gold > 0`` that many extra random trajectories get a
reference score from the ground-truth reward: the true discounted return
``sum_t gamma^t R(s_t)`` (docs/design.md, "Scores and noise") mapped linearly
onto the scale, the lowest true return of the study's trajectories to the
scale's lowest value and the highest to its highest. A judge's scores on gold items are then the data
of the gold-calibrated linear map (:mod:`dmirl.ratings.calibration`).
"""

from __future__ import annotations

import io
import json
import math
import secrets
import time

import numpy as np

from ..mdp import grid_mdp
from ..ratings import true_scores
from ..trajectories import TrajectorySet, discounted_feature_sums, rollout
from .protocol import PROTOCOL_KEYS, Protocol
from .protocol_store import ProtocolRecords
from .scale import Scale

__all__ = ["Study", "new_study", "study_from_terrain", "DEFAULT_PARAM_NAMES",
           "gold_reference_scores", "add_protocol_walks"]

#: Query parameters stored with a judge when the invitation link carries them.
DEFAULT_PARAM_NAMES = ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID")


def _png_bytes(image: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def _npy_bytes(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(a), allow_pickle=False)
    return buf.getvalue()


def gold_reference_scores(v_true_gold, v_true_all, scale: Scale) -> np.ndarray:
    """Map true returns onto the scale: ``lo + (hi - lo) (v - min) / (max - min)``.

    Parameters
    ----------
    v_true_gold : (g,) array
        True discounted returns of the gold items.
    v_true_all : (r,) array
        True returns of all the study's trajectories (they fix min and max).
    scale : Scale
    """
    lo_v, hi_v = float(np.min(v_true_all)), float(np.max(v_true_all))
    span = hi_v - lo_v if hi_v > lo_v else 1.0
    return scale.lo + (scale.hi - scale.lo) * (np.asarray(v_true_gold) - lo_v) / span


def new_study(storage, *, image, features, height, width, cell, gamma, scale: Scale, k: int,
              title: str | None = None, true_reward=None, terrain_name=None,
              lease_seconds: float = 600.0, undo_window: float = 30.0,
              gold_rate: float = 0.1, consent_text: str | None = None,
              param_names=DEFAULT_PARAM_NAMES, completion_code: str | None = None,
              tasks_per_judge: int | None = None, method: str = "auto", min_view: float = 2.0,
              protocol: dict | None = None, extra: dict | None = None) -> None:
    """Write a new study's configuration and assets into ``storage`` (no trajectories yet).

    ``title`` defaults to "Score the walks" ("Score the episodes" for an episode
    study), the word the page uses for its items. ``min_view`` is the seconds a walk
    must be on screen before its score is accepted (0: off); ``protocol`` holds the
    other protocol settings, keys of :data:`~dmirl.judge.protocol.PROTOCOL_KEYS` (see
    :class:`~dmirl.judge.protocol.Protocol`);
    ``extra`` more configuration (an episode study's ``kind`` and environment,
    :mod:`dmirl.judge.episode_study`; its image is a poster frame of any size).
    """
    extra = dict(extra or {})
    if title is None:
        title = ("Score the episodes" if extra.get("kind") == "episodes"
                 else "Score the walks")
    protocol = dict(protocol or {})
    unknown = sorted(set(protocol) - set(PROTOCOL_KEYS))
    if unknown:
        raise ValueError(f"protocol: unknown settings {', '.join(unknown)}")
    if min_view < 0 or not math.isfinite(min_view):
        raise ValueError(f"--min-view: must be a non-negative number of seconds, got {min_view}")
    protocol["min_view"] = float(min_view)
    features = np.asarray(features, dtype=np.float64)
    S = int(height) * int(width)
    if features.ndim != 2 or features.shape[0] != S:
        raise ValueError(f"features: expected ({S}, k) for a {height} x {width} grid, got "
                         f"shape {features.shape}")
    image = np.asarray(image)
    if extra.get("kind", "terrain") == "terrain" and image.shape[:2] != (height * cell,
                                                                         width * cell):
        raise ValueError(f"image: {image.shape[1]} x {image.shape[0]} px does not match "
                         f"{width} x {height} cells of {cell} px")
    if k < 1:
        raise ValueError(f"--raters-per-trajectory: must be at least 1, got {k}")
    if not 0.0 <= gold_rate <= 1.0:
        raise ValueError(f"--gold-rate: must lie in [0, 1], got {gold_rate}")
    if lease_seconds <= 0 or undo_window < 0:
        raise ValueError("--lease must be positive and --undo-window non-negative")
    config = {
        "title": str(title),
        "scale": scale.to_dict(),
        "k": int(k),
        "lease_seconds": float(lease_seconds),
        "undo_window": float(undo_window),
        "gold_rate": float(gold_rate),
        "gamma": float(gamma),
        "height": int(height),
        "width": int(width),
        "cell": int(cell),
        "n_features": int(features.shape[1]),
        "terrain": terrain_name,
        "has_truth": true_reward is not None,
        "consent_text": consent_text,
        "param_names": list(param_names),
        "completion_code": completion_code or secrets.token_hex(4).upper(),
        "tasks_per_judge": None if tasks_per_judge is None else int(tasks_per_judge),
        "method": method,
        "created_at": time.time(),
        **protocol,
        **extra,
    }
    blobs = {"image.png": _png_bytes(image), "features.npy": _npy_bytes(features)}
    if true_reward is not None:
        r = np.asarray(true_reward, dtype=np.float64).ravel()
        if r.shape != (S,):
            raise ValueError(f"true reward: expected {S} cell values, got {r.size}")
        blobs["true_reward.npy"] = _npy_bytes(r)
    storage.init_study(config, blobs)


def add_protocol_walks(storage, mdp, true_reward, gamma, scale: Scale, *, anchors: int,
                       practice: int, length: int, v_study, rng=None) -> None:
    """Add ``anchors`` example and ``practice`` practice walks with reference scores.

    Random walks of ``length`` states whose true returns are mapped onto the scale
    like gold items' (against ``v_study``, the true returns of the study's own
    walks, joined by the candidates' so every reference lies on the scale), rounded
    to the nearest scale value, and picked so that each kind spreads over the scale
    (:func:`~dmirl.judge.protocol.spread_items`).
    """
    need = int(anchors) + int(practice)
    if need == 0:
        return
    if true_reward is None:
        raise ValueError("--anchors/--practice: the walks' reference scores come from the "
                         "terrain's true reward, and this terrain has none")
    from .protocol import spread_items

    cands = rollout(mdp, "random", max(40, 12 * need), length, rng=rng)
    v = true_scores(cands, true_reward, gamma)
    span = np.concatenate([np.asarray(v_study, dtype=np.float64).ravel(), v])
    values = np.asarray(scale.values, dtype=np.float64)
    refs = [float(values[np.argmin(np.abs(values - x))])
            for x in gold_reference_scores(v, span, scale)]
    a = spread_items(refs, anchors, scale.lo, scale.hi)
    p = spread_items(refs, practice, scale.lo, scale.hi, exclude=a)
    # practice in a mixed order (low, high, middle...), not a staircase
    p = [p[i] for i in np.random.default_rng(0).permutation(len(p))]
    rec = ProtocolRecords(storage)
    rec.add_protocol_items("anchor", [np.asarray(cands[i]) for i in a], [refs[i] for i in a])
    rec.add_protocol_items("practice", [np.asarray(cands[i]) for i in p], [refs[i] for i in p])


def study_from_terrain(storage, terrain, *, n: int, length: int, k: int, scale: Scale,
                       gold: int = 0, rng=None, anchors: int = 0, practice: int = 0,
                       **options) -> None:
    """A study on a terrain: ``n`` random walks of ``length`` states, k raters each.

    ``gold`` extra walks become gold items (reference scores from the terrain's
    true reward, :func:`gold_reference_scores`); ``anchors`` example and
    ``practice`` practice walks are added by :func:`add_protocol_walks`.
    ``options`` go to :func:`new_study`.
    """
    if n < 0 or gold < 0:
        raise ValueError("--trajectories and --gold must be non-negative")
    mdp = terrain.mdp
    Phi = np.asarray(terrain.features("small"))
    new_study(storage, image=terrain.image, features=Phi, height=terrain.height,
              width=terrain.width, cell=terrain.cell, gamma=terrain.gamma, scale=scale, k=k,
              true_reward=terrain.cell_reward, terrain_name=terrain.name, **options)
    v = np.zeros(0)
    if n + gold:
        trajs = rollout(mdp, "random", n + gold, length, rng=rng)
        seqs = [np.asarray(t) for t in trajs]
        ids = [f"t{i:04d}" for i in range(n)] + [f"gold{i:03d}" for i in range(gold)]
        golds: list[float | None] = [None] * n
        v = true_scores(trajs, terrain.cell_reward, terrain.gamma)
        if gold:
            golds += [float(x) for x in gold_reference_scores(v[n:], v, scale)]
        storage.add_trajectories(ids, seqs, golds)
    add_protocol_walks(storage, mdp, terrain.cell_reward, terrain.gamma, scale,
                       anchors=anchors, practice=practice, length=length, v_study=v,
                       rng=None if rng is None else np.random.default_rng(rng).integers(2**31))


class Study:
    """The loaded study: configuration, arrays and the learner's MDP.

    Attributes
    ----------
    config : dict
    scale : Scale
    Phi : (S, k) ndarray
    true_reward : (S,) ndarray or None
    ext_ids : list of str
        Trajectory identifiers, by trajectory id.
    sequences : list of (n_i,) int lists
    gold_scores : list of float or None
    psi : (r, k) ndarray
        ``psi(tau)`` of every trajectory (docs/design.md, "Conventions").
    """

    def __init__(self, storage):
        self.storage = storage
        self.config = storage.config()
        if not self.config:
            raise ValueError(f"--db: {storage.url} has no study configuration")
        self.scale = Scale.from_dict(self.config["scale"])
        self.Phi = np.load(io.BytesIO(storage.blob("features.npy")), allow_pickle=False)
        raw = storage.blob("true_reward.npy")
        self.true_reward = None if raw is None else np.load(io.BytesIO(raw), allow_pickle=False)
        self.image_png = storage.blob("image.png")
        self.height, self.width = int(self.config["height"]), int(self.config["width"])
        self.cell = int(self.config["cell"])
        self.gamma = float(self.config["gamma"])
        self._mdp = None
        self.kind = self.config.get("kind", "terrain")
        #: What the judge is shown, as the page and the API's messages name it.
        self.noun = "episode" if self.kind == "episodes" else "walk"
        self.protocol = Protocol.from_config(self.config, self.scale)
        self.reload_trajectories()

    def reload_trajectories(self):
        if self.kind == "episodes" and self.config.get("observations") == "box":
            # imported episodes add rows to a Box study's stacked Phi (and states of the MDP)
            self.Phi = np.load(io.BytesIO(self.storage.blob("features.npy")), allow_pickle=False)
            self._mdp = None
        self.ext_ids, self.sequences, self.gold_scores = self.storage.trajectories()
        if self.sequences:
            lengths = [len(s) for s in self.sequences]
            ts = TrajectorySet(np.concatenate([np.asarray(s, dtype=np.int64)
                                               for s in self.sequences]),
                               np.concatenate([[0], np.cumsum(lengths)]), None,
                               self.Phi.shape[0])
            self.psi = discounted_feature_sums(ts, self.Phi, self.gamma)
        else:
            self.psi = np.zeros((0, self.Phi.shape[1]))

    def image_array(self):
        """The image as an ``(H, W, 3)`` uint8 array (decoded once)."""
        if getattr(self, "_image", None) is None:
            from PIL import Image

            self._image = np.asarray(Image.open(io.BytesIO(self.image_png)).convert("RGB"))
        return self._image

    @property
    def mdp(self):
        """The learner's MDP: the terrain's grid, or an episode study's
        (:func:`~dmirl.judge.episode_config.episode_mdp`; its true reward, when the
        model has an end state, gets a 0 there)."""
        if self._mdp is None:
            if self.kind == "episodes":
                from .episode_config import episode_mdp

                self._mdp, sink = episode_mdp(self.config, self.Phi, self.gamma)
                if sink and self.true_reward is not None:
                    self.true_reward = np.append(self.true_reward, 0.0)
            else:
                self._mdp = grid_mdp(self.height, self.width, self.Phi, self.gamma)
        return self._mdp

    @property
    def grid_shape(self):
        """``(height, width)`` when the states are the cells of a grid, else None."""
        if self.kind == "episodes":
            g = self.config.get("grid")
            return None if g is None else (int(g[0]), int(g[1]))
        return self.height, self.width

    @property
    def n_judges(self) -> int:
        return len(self.storage.judges())

    def quota(self) -> int:
        """Tasks per judge: the configured number, else an even share plus the gold items."""
        q = self.config.get("tasks_per_judge")
        if q:
            return int(q)
        n_ordinary = sum(g is None for g in self.gold_scores)
        n_gold = len(self.gold_scores) - n_ordinary
        judges = max(1, int(self.config.get("n_judges_planned") or self.n_judges or 1))
        return int(math.ceil(n_ordinary * int(self.config["k"]) / judges)) + n_gold

    def cells(self, tid: int) -> list:
        """``[[row, col], ...]`` of trajectory ``tid``'s states (row-major grid)."""
        return self.cells_of(self.sequences[tid])

    def cells_of(self, states) -> list:
        """``[[row, col], ...]`` of a list of states (a JSON list is accepted too)."""
        if isinstance(states, str):
            states = json.loads(states)
        s = np.asarray(states, dtype=np.int64).reshape(-1)
        return np.stack(np.divmod(s, self.width), axis=1).tolist()

    def public_config(self) -> dict:
        c = self.config
        out = {"title": c["title"], "scale": self.scale.to_dict(), "height": self.height,
               "width": self.width, "cell": self.cell,
               "undo_window": float(c["undo_window"]), "kind": self.kind, "noun": self.noun}
        if self.kind == "episodes":
            from .episode_config import public_episode_config

            out.update(public_episode_config(c), grid=c.get("grid"))
        return out

    def to_json(self) -> str:
        return json.dumps(self.public_config())
