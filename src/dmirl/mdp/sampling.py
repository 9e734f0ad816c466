"""Sampling successors: the inverse CDF within each state-action's transition row."""

from __future__ import annotations

import numpy as np

from .model import TabularMDP, cached_layout, stacked_transitions

__all__ = ["sample_next_states"]


def _within_row_cumsums(mdp: TabularMDP) -> np.ndarray:
    """Within-row cumulative sums of the stacked matrix's data, (nnz,).

    Computed row by row (a loop over the position within a row, vectorised
    over rows) so that every row's sums start from 0: one cumulative sum over
    the whole matrix would make a probability of 1e-9 lose several percent
    at A * S = 10^6 rows (round-off of a running total near 10^6).
    """
    P = stacked_transitions(mdp)
    lengths = np.diff(P.indptr)
    cum = P.data.astype(np.float64, copy=True)
    rows = np.flatnonzero(lengths > 1)
    for k in range(1, int(lengths.max(initial=0))):
        rows = rows[lengths[rows] > k]
        pos = P.indptr[rows] + k
        cum[pos] += cum[pos - 1]
    out: np.ndarray = cum
    return out


def sample_next_states(mdp: TabularMDP, states: np.ndarray, actions: np.ndarray,
                       u: np.ndarray) -> np.ndarray:
    """Successors of state-action pairs by the inverse CDF of uniform numbers.

    Parameters
    ----------
    mdp : TabularMDP
    states, actions : (n,) int ndarray
        The pairs ``(s_i, a_i)``, in range (not checked: this is the inner
        step of :func:`dmirl.rollout`, which has validated them).
    u : (n,) float ndarray
        Uniform numbers in [0, 1), one per pair (ignored by a deterministic MDP).

    Returns
    -------
    next_states : (n,) int64 ndarray
        ``s'_i`` with ``Pr(s'_i = s') = P[a_i][s_i, s']``: the first successor
        in row ``a_i * S + s_i`` of :func:`stacked_transitions` whose
        cumulative probability exceeds ``u_i`` times the row's total. Each draw
        searches only its own row, whose within-row cumulative sums (cached on
        the MDP) are exact to the round-off of numbers <= 1, so a probability
        of 1e-9 is kept in an MDP of 10^6 rows.
    """
    if mdp.is_deterministic:
        nxt: np.ndarray = mdp.next_state[actions, states]
        return nxt
    P = stacked_transitions(mdp)
    cum = cached_layout(mdp, "cumsums", _within_row_cumsums)
    rows = actions * mdp.n_states + states
    lo = P.indptr[rows].astype(np.int64)
    hi = P.indptr[rows + 1].astype(np.int64) - 1  # the answer lies in [lo, hi]
    target = u * cum[hi]
    while True:
        open_ = lo < hi
        if not open_.any():
            break
        mid = (lo + hi) // 2
        right = open_ & (cum[mid] <= target)
        left = open_ & ~right
        lo = np.where(right, mid + 1, lo)
        hi = np.where(left, mid, hi)
    found: np.ndarray = P.indices[lo].astype(np.int64)
    return found
