"""Solver threads: the settings, workers' shares, bit-identical batches."""

import numpy as np
import pytest

import dmirl
from dmirl.mdp import random_mdp, threads


def test_a_batch_spread_over_threads_gives_bit_identical_answers(monkeypatch, solver_path):
    if solver_path != "compiled":
        pytest.skip("threads are the compiled path's")
    mdp = random_mdp(2500, 3, 4, gamma=0.9, branching=4, rng=21)
    R = np.asarray(mdp.features) @ np.random.default_rng(22).normal(size=(4, 24))
    assert R.size >= threads.THREAD_MIN_WORK  # big enough to be spread
    monkeypatch.setenv("DMIRL_SOLVER_THREADS", "1")
    V1, pol1 = dmirl.solve(mdp, R)
    X1 = dmirl.policy_values(mdp, pol1[:, 0], R)
    monkeypatch.setenv("DMIRL_SOLVER_THREADS", "3")
    V3, pol3 = dmirl.solve(mdp, R)
    X3 = dmirl.policy_values(mdp, pol1[:, 0], R)
    np.testing.assert_array_equal(pol1, pol3)
    np.testing.assert_array_equal(V1, V3)
    np.testing.assert_array_equal(X1, X3)


@pytest.mark.parametrize("value", ["0", "two", "-1"])
def test_solver_threads_setting_is_checked(monkeypatch, value, solver_path):
    monkeypatch.setenv("DMIRL_SOLVER_THREADS", value)
    with pytest.raises(ValueError, match="DMIRL_SOLVER_THREADS"):
        threads.solver_threads()


def test_solver_threads_follow_the_settings(monkeypatch, solver_path):
    monkeypatch.delenv("DMIRL_SOLVER_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # what joblib gives its workers on 2 cores
    assert threads.solver_threads() == 1
    monkeypatch.setenv("DMIRL_SOLVER_THREADS", "3")
    assert threads.solver_threads() == 3


def test_worker_processes_share_the_solver_threads(monkeypatch, solver_path):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setenv("DMIRL_SOLVER_THREADS", "4")
    assert [threads.worker_solver_threads(j) for j in (1, 2, 3, 8, -1, -2)] == [4, 2, 1, 1, 1, 1]
    monkeypatch.delenv("DMIRL_SOLVER_THREADS")
    seen = threads.call_with_solver_threads(2, lambda: threads.solver_threads())
    assert seen == 2
