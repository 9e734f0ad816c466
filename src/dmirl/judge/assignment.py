"""Which trajectory a judge scores next: claims, leases, gold items and the strategy hook.

A judge holds at most what it was handed through a *claim* on a slot (see
:mod:`dmirl.judge.storage`); each ordinary trajectory has ``k`` slots, so it is
scored by exactly ``k`` different judges, and an expired claim puts its slot
back in the pool. Judges never see each other's scores (blind).

The order in which trajectories are handed out is a pluggable *selection
strategy*: any object with a method

    ``select(pool, scored, model, b, rng) -> (b,) int array``

* ``pool`` : ``(N, k)`` array -- the discounted feature sums ``psi(tau)``
  (docs/design.md, "Conventions") of the candidates: the trajectories this judge may
  claim now, followed by the other trajectories that already have a score (for the
  planning strategies of :mod:`dmirl.active`, IDRL and ExpectedPolicyDivergence, a
  :class:`~dmirl.active.CandidatePool` of them with the learner's MDP);
* ``scored`` : ``(m,)`` int array -- indices into ``pool`` of the candidates
  that already have at least one score (never to be picked);
* ``model`` : the latest fitted estimator (a :class:`dmirl.DMIRL`, or None before the
  first fit; for MaxVariance, IDRL and ExpectedPolicyDivergence of :mod:`dmirl.active`,
  which read a posterior, a :class:`~dmirl.BayesianDMIRL` on the scores so far unless
  the fit is one, refitted when the scores change, None before the first score);
* ``b`` : how many to pick (up to 8: the app tries them in order when another
  judge claims the first one first);
* ``rng`` : a :class:`numpy.random.Generator`.

This is the protocol of :mod:`dmirl.active` (``pool`` may be a plain psi
array there). It returns distinct indices into ``pool``, best first; the app hands out
those that are claimable, then the remaining claimable ones (already scored
by someone, or not ranked) in random order. The default,
:class:`RandomAssignment`, picks uniformly at random; the active-selection
strategies of :mod:`dmirl.active` follow the same signature. A strategy must
be quick (it runs inside a request); the app falls back to random order if
it raises.

Gold trajectories (items with a reference score, for calibration) are mixed
in: with probability ``gold_rate`` the next item is a gold item the judge has
not scored yet, when one is left.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .._validation import check_rng
from .storage import Claim

__all__ = ["RandomAssignment", "Assigner", "NextClaim", "SelectionStrategy"]

log = logging.getLogger("dmirl.judge")

class SelectionStrategy(Protocol):  # typing only
    def select(self, pool, scored, model, b, rng): ...


class RandomAssignment:
    """Uniformly random order over all claimable trajectories (the default strategy).

    Unlike :class:`dmirl.active.RandomSelection` it may pick scored candidates:
    the assignment fills every trajectory's ``k`` slots, not only unscored ones.
    """

    def select(self, pool, scored, model, b, rng):
        n = np.asarray(pool).shape[0]
        return check_rng(rng).permutation(n)[: min(int(b), n)]


@dataclass(frozen=True)
class NextClaim:
    """What :meth:`Assigner.next_claim` hands a judge.

    Attributes
    ----------
    claim : Claim or None
        The trajectory slot the judge holds now; None when there is nothing to do.
    reason : str
        ``"current"`` (a live claim the judge already held), ``"claimed"`` (a new
        one), ``"quota"`` (the judge has done its share) or ``"empty"`` (no
        trajectory is open for this judge now).
    done : int
        The judge's finished tasks (effective scores and "can't judge" records).
    """

    claim: Claim | None
    reason: str
    done: int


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
    mdp : TabularMDP, optional
        The learner's MDP (features of psi's columns), for the strategies that plan
        with it (:class:`dmirl.active.IDRL`, ``ExpectedPolicyDivergence``).
    """

    def __init__(self, storage, psi, lease, quota, gold_rate=0.0, strategy=None,
                 model=None, rng=None, mdp=None):
        self.storage = storage
        self.psi = np.asarray(psi, dtype=np.float64)
        self.lease = float(lease)
        self.quota = int(quota)
        self.gold_rate = float(gold_rate)
        self.strategy = RandomAssignment() if strategy is None else strategy
        self.model = model if model is not None else (lambda: None)
        self.rng = check_rng(rng)
        self.mdp = mdp
        self._posterior: tuple = (None, None)  # (the scores it was fitted on, the model)

    def _strategy_inputs(self, union, rows):
        """The pool (with the MDP when psi's columns are its features) and a posterior
        for the strategy: see the module docstring."""
        from .. import active

        X, model = self.psi[union], self.model()
        planning = (active.IDRL, active.ExpectedPolicyDivergence)
        if not isinstance(self.strategy, (active.MaxVariance, *planning)):
            return X, model  # DOptimal, or a strategy of the user's own: the plain inputs
        mdp = self.mdp
        pool = active.CandidatePool(X, mdp) if isinstance(self.strategy, planning) and \
            mdp is not None and getattr(mdp, "n_features", None) == X.shape[1] else X
        if model is None or not hasattr(model, "X_fit_"):
            model = self._posterior_of(rows)
        return pool, model

    def _posterior_of(self, rows):
        """:class:`~dmirl.BayesianDMIRL` on the effective scores ``rows`` (the mean
        score of each scored trajectory), kept while they are unchanged."""
        from ..estimators import BayesianDMIRL

        key = tuple((r.trajectory_id, float(r.value)) for r in rows)
        if not key:
            return None
        if self._posterior[0] != key:
            ids = np.array([t for t, _ in key], dtype=np.int64)
            vals = np.array([v for _, v in key])
            uniq, inv = np.unique(ids, return_inverse=True)
            mean = np.bincount(inv, weights=vals) / np.bincount(inv)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # few scores: rank deficiency is expected
                self._posterior = (key, BayesianDMIRL().fit(self.psi[uniq], mean))
        return self._posterior[1]

    def _order(self, pool):
        if len(pool) <= 1:
            return list(pool)
        if isinstance(self.strategy, RandomAssignment):  # needs no scores: skip the query
            return [pool[i] for i in self.rng.permutation(len(pool))]
        in_pool = set(pool)
        rows = self.storage.effective_scores()
        scored_ids = sorted({r.trajectory_id for r in rows})
        union = list(pool) + [t for t in scored_ids if t not in in_pool]
        scored_set = set(scored_ids)
        scored_pos = np.array([i for i, t in enumerate(union) if t in scored_set],
                              dtype=np.int64)
        b = min(8, len(union) - scored_pos.size)
        ordered = []
        if b > 0:
            try:
                cands, model = self._strategy_inputs(union, rows)
                idx = np.asarray(self.strategy.select(cands, scored_pos, model, b, self.rng),
                                 dtype=np.int64).ravel()
                if idx.size == 0 or idx.min() < 0 or idx.max() >= len(union):
                    raise ValueError(f"select returned invalid indices {idx[:8]!r}")
                ordered = [union[i] for i in dict.fromkeys(idx.tolist())
                           if union[i] in in_pool]
            except Exception as exc:  # a strategy bug must not stop the study
                log.warning("selection strategy failed (%s); using random order", exc)
        chosen = set(ordered)
        rest = [p for p in pool if p not in chosen]
        self.rng.shuffle(rest)
        return ordered + rest

    def next_claim(self, judge_id: int, now: float, *, with_done=None,
                   done: int | None = None) -> NextClaim:
        """The judge's current claim, or a new one, with why and the judge's progress.

        ``done``: the judge's finished tasks when the caller has just counted them
        (:meth:`~dmirl.judge.storage.Storage.n_done`), else they are counted here.
        ``with_done`` is deprecated and ignored: the result always carries ``done``.
        """
        if with_done is not None:
            warnings.warn("Assigner.next_claim(with_done=) is deprecated and ignored; "
                          "next_claim returns a NextClaim with claim, reason and done",
                          DeprecationWarning, stacklevel=2)
        done = self.storage.n_done(judge_id) if done is None else int(done)
        current = self.storage.current_claims(judge_id, now)
        if current:
            return NextClaim(current[0], "current", done)
        if done >= self.quota:
            return NextClaim(None, "quota", done)
        for _ in range(4):
            ordinary, gold = self.storage.claimable(judge_id, now)
            if not ordinary and not gold:
                return NextClaim(None, "empty", done)
            use_gold = bool(gold) and (not ordinary or self.rng.random() < self.gold_rate)
            if use_gold:
                candidates = list(self.rng.permutation(gold)[:4])
            else:
                candidates = self._order(ordinary)[:16]
            for tid in candidates:
                claim = self.storage.try_claim(judge_id, int(tid), now, self.lease)
                if claim is not None:
                    return NextClaim(claim, "claimed", done)
        return NextClaim(None, "empty", done)


def __getattr__(name):
    if name == "RandomSelection":
        warnings.warn("dmirl.judge.assignment.RandomSelection is deprecated; use "
                      "RandomAssignment", DeprecationWarning, stacklevel=2)
        return RandomAssignment
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
