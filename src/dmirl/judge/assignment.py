"""Which trajectory a judge scores next: claims, leases, gold items and the strategy hook.

A judge holds at most what it was handed through a *claim* on a slot (see
:mod:`dmirl.judge.storage`); each ordinary trajectory has ``k`` slots, so it is
scored by exactly ``k`` different judges, and an expired claim puts its slot
back in the pool. Judges never see each other's scores (blind).

The order in which trajectories are handed out is a pluggable *selection
strategy*: any object with a method

    ``select(pool, scored, model, b, rng) -> (b,) int array``

* ``pool`` : ``(n, k)`` array -- the discounted feature sums ``psi(tau)`` (SPEC
  §1) of the n trajectories this judge may claim now;
* ``scored`` : ``(m, k)`` array -- ``psi`` of every effective score so far
  (one row per score, so a trajectory scored twice appears twice);
* ``model`` : the latest fitted estimator (a :class:`dmirl.DMIRL`, or None
  before the first fit);
* ``b`` : how many to pick (the app asks for 1; more are tried in order when
  another judge claims the first one first);
* ``rng`` : a :class:`numpy.random.Generator`.

It returns distinct indices into ``pool``, best first. The default,
:class:`RandomSelection`, picks uniformly at random; the active-selection
strategies of :mod:`dmirl.active` follow the same signature. A strategy must
be quick (it runs inside a request); the app falls back to random order if
it raises.

Gold trajectories (items with a reference score, for calibration) are mixed
in: with probability ``gold_rate`` the next item is a gold item the judge has
not scored yet, when one is left.
"""

from __future__ import annotations

import logging

import numpy as np

from .._validation import check_rng

__all__ = ["RandomSelection", "Assigner", "SelectionStrategy"]

log = logging.getLogger("dmirl.judge")

try:  # typing only
    from typing import Protocol

    class SelectionStrategy(Protocol):
        def select(self, pool, scored, model, b, rng): ...
except ImportError:  # pragma: no cover
    SelectionStrategy = object


class RandomSelection:
    """Uniformly random order (the default strategy)."""

    def select(self, pool, scored, model, b, rng):
        n = np.asarray(pool).shape[0]
        return check_rng(rng).permutation(n)[: min(int(b), n)]


class Assigner:
    """Hands out claims.

    Parameters
    ----------
    storage : Storage
    psi : (r, k) array
        ``psi`` of every trajectory of the study, by trajectory id.
    lease : float
        Claim lease in seconds.
    quota : int
        Tasks per judge (scores plus "can't judge").
    gold_rate : float in [0, 1]
    strategy : object with ``select`` (see the module docstring), optional
    model : callable returning the latest fitted estimator or None, optional
    rng : Generator, int or None
    """

    def __init__(self, storage, psi, lease, quota, gold_rate=0.0, strategy=None,
                 model=None, rng=None):
        self.storage = storage
        self.psi = np.asarray(psi, dtype=np.float64)
        self.lease = float(lease)
        self.quota = int(quota)
        self.gold_rate = float(gold_rate)
        self.strategy = RandomSelection() if strategy is None else strategy
        self.model = model if model is not None else (lambda: None)
        self.rng = check_rng(rng)

    def _scored_psi(self):
        rows = self.storage.effective_scores()
        idx = np.array([r.trajectory_id for r in rows], dtype=np.int64)
        return self.psi[idx] if idx.size else np.zeros((0, self.psi.shape[1]))

    def _order(self, pool):
        if len(pool) <= 1:
            return list(pool)
        b = min(len(pool), 8)
        if isinstance(self.strategy, RandomSelection):  # needs no scores: skip the query
            return [pool[i] for i in self.rng.permutation(len(pool))]
        try:
            idx = np.asarray(self.strategy.select(self.psi[pool], self._scored_psi(),
                                                  self.model(), b, self.rng), dtype=np.int64)
            if idx.ndim != 1 or idx.size == 0 or idx.min() < 0 or idx.max() >= len(pool):
                raise ValueError(f"select returned invalid indices {idx[:8]!r}")
        except Exception as exc:  # a strategy bug must not stop the study
            log.warning("selection strategy failed (%s); using random order", exc)
            idx = self.rng.permutation(len(pool))[:b]
        ordered = [pool[i] for i in dict.fromkeys(idx.tolist())]
        rest = [p for p in pool if p not in set(ordered)]
        self.rng.shuffle(rest)
        return ordered + rest

    def next_claim(self, judge_id: int, now: float, with_done: bool = False):
        """The judge's current claim, or a new one; None when there is nothing to do.

        Returns
        -------
        claim : Claim or None
        reason : str
            ``"claimed"``, ``"current"``, ``"quota"`` (the judge has done its
            share) or ``"empty"`` (no trajectory is open for this judge now).
        done : int
            With ``with_done``: the judge's finished tasks.
        """
        done = self.storage.n_done(judge_id)

        def out(claim, reason):
            return (claim, reason, done) if with_done else (claim, reason)

        current = self.storage.current_claims(judge_id, now)
        if current:
            return out(current[0], "current")
        if done >= self.quota:
            return out(None, "quota")
        for _ in range(4):
            ordinary, gold = self.storage.claimable(judge_id, now)
            if not ordinary and not gold:
                return out(None, "empty")
            use_gold = bool(gold) and (not ordinary or self.rng.random() < self.gold_rate)
            if use_gold:
                candidates = list(self.rng.permutation(gold)[:4])
            else:
                candidates = self._order(ordinary)[:16]
            for tid in candidates:
                claim = self.storage.try_claim(judge_id, int(tid), now, self.lease)
                if claim is not None:
                    return out(claim, "claimed")
        return out(None, "empty")
