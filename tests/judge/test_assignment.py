"""dmirl.judge.assignment: one result shape for every reason, the deprecated names."""

from __future__ import annotations

import dataclasses

import pytest

from dmirl.judge import assignment
from dmirl.judge.assignment import Assigner, NextClaim, RandomAssignment
from dmirl.judge.study import Study

from .conftest import make_study

NOW = 1000.0


def _assigner(st, quota):
    return Assigner(st, Study(st).psi, lease=600, quota=quota, rng=0)


def test_next_claim_is_one_frozen_shape_for_every_reason(sqlite_url):
    st = make_study(sqlite_url, n=2, k=1)
    a, _ = st.add_judge("a")
    b, _ = st.add_judge("b")
    asg = _assigner(st, quota=1)
    first = asg.next_claim(a, NOW)
    assert first.reason == "claimed" and first.claim is not None and first.done == 0
    assert asg.next_claim(a, NOW + 1) == NextClaim(first.claim, "current", 0)
    st.submit_score(a, first.claim.trajectory_id, 3.0, "s1", NOW + 2)
    assert asg.next_claim(a, NOW + 3) == NextClaim(None, "quota", 1)
    other = asg.next_claim(b, NOW)
    assert other.reason == "claimed" and other.claim.trajectory_id != first.claim.trajectory_id
    c, _ = st.add_judge("c")
    assert asg.next_claim(c, NOW) == NextClaim(None, "empty", 0)  # both slots taken
    with pytest.raises(dataclasses.FrozenInstanceError):
        first.done = 5
    st.close()


def test_with_done_is_deprecated_and_changes_nothing(sqlite_url):
    st = make_study(sqlite_url, n=1, k=1)
    a, _ = st.add_judge("a")
    asg = _assigner(st, quota=1)
    with pytest.warns(DeprecationWarning, match="with_done"):
        got = asg.next_claim(a, NOW, with_done=True)
    assert isinstance(got, NextClaim) and got.reason == "claimed"
    st.close()


def test_random_selection_is_a_deprecated_alias_of_random_assignment():
    with pytest.warns(DeprecationWarning, match="RandomAssignment"):
        alias = assignment.RandomSelection
    assert alias is RandomAssignment
    picks = RandomAssignment().select([[0.0]] * 5, [0, 1], None, 5, 0)
    assert sorted(picks.tolist()) == [0, 1, 2, 3, 4]  # scored candidates too


@pytest.mark.parametrize("name", ["IDRL", "ExpectedPolicyDivergence", "MaxVariance", "DOptimal"])
def test_the_active_strategies_order_the_queue_in_the_app(sqlite_url, caplog, name):
    """Each strategy of dmirl.active gets what it needs from the study (the pool with the
    learner's MDP, a posterior on the scores so far) and orders the queue itself: the
    app never falls back to random order for it."""
    import time

    import numpy as np

    import dmirl.active as active

    st = make_study(sqlite_url, n=12, k=1, length=6)
    study = Study(st)
    picked = []

    class Recording(getattr(active, name)):
        def select(self, pool, scored, model, b, rng):
            idx = super().select(pool, scored, model, b, rng)
            picked.append((type(pool).__name__, model is not None, list(idx)))
            return idx

    a = Assigner(st, study.psi, lease=600, quota=12, rng=0,
                 strategy=Recording(), mdp=study.mdp)
    jid = st.add_judge("ada")[0]
    for _ in range(3):  # score a few, so that the posterior exists
        claim = a.next_claim(jid, time.time()).claim
        st.submit_score(jid, claim.trajectory_id, float(claim.trajectory_id % 5),
                        f"s{claim.trajectory_id}", time.time())
    with caplog.at_level("WARNING", logger="dmirl.judge"):
        claim = a.next_claim(jid, time.time()).claim
    assert "selection strategy failed" not in caplog.text
    pool_kind, had_model, idx = picked[-1]
    if name == "DOptimal":  # needs psi only: the plain inputs, no posterior fitted
        assert pool_kind == "ndarray" and a._posterior == (None, None)
    else:
        assert had_model
        assert pool_kind == ("ndarray" if name == "MaxVariance" else "CandidatePool")
    assert claim is not None and idx and np.all(np.asarray(idx) >= 0)
    st.close()
