"""The episodes of an episode study (SQLAlchemy Core, the tables of schema version 4).

An item of an episode study is an ordinary trajectory row (its ``states`` are what
the learner sees: discrete observations, or the rows of the study's stacked
feature matrix, :mod:`dmirl.judge.episode_study`) plus one row of
``dmirl_episodes`` with what the judge sees and the environment recorded: the
packed frames (:mod:`dmirl.judge.frames`), the observations, actions, rewards and
the discounted environment return. An example or practice item has its episode
row keyed by the protocol item instead. Episode rows are written once, with the
item, and never changed.
"""

from __future__ import annotations

import io
from typing import NamedTuple

import numpy as np
import sqlalchemy as sa

from .frames import FRAME_FORMAT
from .schema import blobs_table, episodes_table, trajectories_table

__all__ = ["EpisodeRecords", "EpisodeRow", "npy_bytes", "npy_array"]


def npy_bytes(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(a), allow_pickle=False)
    return buf.getvalue()


def npy_array(raw):
    return None if raw is None else np.load(io.BytesIO(raw), allow_pickle=False)


class EpisodeRow(NamedTuple):
    """One stored episode (arrays decoded; frames still packed)."""

    id: int
    trajectory_id: int | None
    protocol_item_id: int | None
    n_frames: int
    frames: bytes
    observations: np.ndarray
    actions: np.ndarray | None
    rewards: np.ndarray | None
    env_return: float | None
    terminated: bool | None


def _row(r) -> EpisodeRow:
    return EpisodeRow(r.id, r.trajectory_id, r.protocol_item_id, r.n_frames, r.frames,
                      npy_array(r.observations), npy_array(r.actions), npy_array(r.rewards),
                      r.env_return, r.terminated)


class EpisodeRecords:
    """The episodes' queries on a study's database.

    Parameters
    ----------
    storage : Storage
    """

    def __init__(self, storage):
        self.engine, self._reader = storage.engine, storage.reader

    def add(self, rows) -> int:
        """Store episodes: dicts with ``trajectory_id`` or ``protocol_item_id``, ``frames``
        (packed), ``n_frames``, ``observations``, ``actions``, ``rewards`` (arrays or
        None), ``env_return`` and ``terminated``; returns how many."""
        if not rows:
            return 0
        with self.engine.begin() as conn:
            return self.insert(conn, rows)

    def add_items(self, storage, ext_ids, states, rows, **options) -> int:
        """Add trajectories (:meth:`Storage.add_trajectories`, ``options`` passed on)
        and their episodes ``rows`` (one each, in order) in one transaction: a judge
        never gets an item whose frames are not there yet. Returns how many."""
        def frames(conn, ids):
            for row, tid in zip(rows, ids):
                row["trajectory_id"] = tid
            self.insert(conn, rows)

        return storage.add_trajectories(ext_ids, states, within=frames, **options)

    @staticmethod
    def insert(conn, rows) -> int:
        """:meth:`add`'s insert on an open transaction ``conn``."""
        out = []
        for r in rows:
            if (r.get("trajectory_id") is None) == (r.get("protocol_item_id") is None):
                raise ValueError("episode: belongs to exactly one trajectory or protocol item")
            out.append({"trajectory_id": r.get("trajectory_id"),
                        "protocol_item_id": r.get("protocol_item_id"),
                        "n_frames": int(r["n_frames"]), "frame_format": FRAME_FORMAT,
                        "frames": bytes(r["frames"]),
                        "observations": npy_bytes(r["observations"]),
                        "actions": None if r.get("actions") is None else npy_bytes(r["actions"]),
                        "rewards": None if r.get("rewards") is None else npy_bytes(r["rewards"]),
                        "env_return": None if r.get("env_return") is None
                        else float(r["env_return"]),
                        "terminated": None if r.get("terminated") is None
                        else bool(r["terminated"])})
        if out:
            conn.execute(episodes_table.insert(), out)
        return len(out)

    def _one(self, where):
        with self._reader.connect() as conn:
            r = conn.execute(sa.select(episodes_table).where(where)).first()
        return None if r is None else _row(r)

    def of_trajectory(self, trajectory_id: int) -> EpisodeRow | None:
        return self._one(episodes_table.c.trajectory_id == int(trajectory_id))

    def of_protocol_item(self, item_id: int) -> EpisodeRow | None:
        return self._one(episodes_table.c.protocol_item_id == int(item_id))

    def frames_of_trajectory(self, trajectory_id: int) -> bytes | None:
        """Only the packed frames (what the page asks for most)."""
        e = episodes_table
        with self._reader.connect() as conn:
            return conn.execute(sa.select(e.c.frames).where(
                e.c.trajectory_id == int(trajectory_id))).scalar()

    def frames_of_protocol_item(self, item_id: int) -> bytes | None:
        e = episodes_table
        with self._reader.connect() as conn:
            return conn.execute(sa.select(e.c.frames).where(
                e.c.protocol_item_id == int(item_id))).scalar()

    def frame_count(self, trajectory_id=None, protocol_item_id=None) -> int:
        """Frames of a trajectory's (or a protocol item's) episode; 0 when it has none."""
        e = episodes_table
        where = (e.c.trajectory_id == int(trajectory_id)) if protocol_item_id is None \
            else (e.c.protocol_item_id == int(protocol_item_id))
        with self._reader.connect() as conn:
            return int(conn.execute(sa.select(e.c.n_frames).where(where)).scalar() or 0)

    def n_frames(self) -> dict:
        """``trajectory_id -> n_frames`` of every trajectory's episode."""
        e = episodes_table
        with self._reader.connect() as conn:
            return {int(r.trajectory_id): int(r.n_frames) for r in conn.execute(
                sa.select(e.c.trajectory_id, e.c.n_frames)
                .where(e.c.trajectory_id.is_not(None))).all()}

    def returns(self) -> dict:
        """``trajectory_id -> discounted environment return`` (None when not recorded)."""
        e = episodes_table
        with self._reader.connect() as conn:
            return {int(r.trajectory_id): r.env_return for r in conn.execute(
                sa.select(e.c.trajectory_id, e.c.env_return)
                .where(e.c.trajectory_id.is_not(None))).all()}

    def append_features(self, rows: np.ndarray) -> int:
        """Append rows to the study's stacked ``Phi`` (a Box-observation study's new
        episodes); returns the index of the first new row. One transaction."""
        b = blobs_table
        with self.engine.begin() as conn:
            raw = conn.execute(sa.select(b.c.data).where(b.c.name == "features.npy")).scalar()
            Phi = npy_array(raw)
            rows = np.asarray(rows, dtype=np.float64)
            if rows.ndim != 2 or rows.shape[1] != Phi.shape[1]:
                raise ValueError(f"features: the new episodes have {rows.shape[-1]} features, "
                                 f"the study {Phi.shape[1]}")
            conn.execute(b.update().where(b.c.name == "features.npy").values(
                data=npy_bytes(np.vstack([Phi, rows]))))
        return int(Phi.shape[0])

    def origins(self) -> dict:
        """``trajectory_id -> (origin, fit_id)`` of every item (older rows: "random")."""
        t = trajectories_table
        with self._reader.connect() as conn:
            return {int(r.id): (r.origin or "random", r.fit_id) for r in conn.execute(
                sa.select(t.c.id, t.c.origin, t.c.fit_id)).all()}
