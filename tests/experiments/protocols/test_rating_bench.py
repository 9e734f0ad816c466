"""The benchmark of learning from ratings: its tasks, its statistics, a tiny run."""

import math

import numpy as np
import pytest

import dmirl
from dmirl.experiments.protocols.rating_bench import (
    BenchConfig,
    bootstrap_ci,
    make_task,
    paired_differences,
    queries_to_threshold,
    run_bench,
    span_basis,
    targets,
    threshold_rows,
)


# ---------------------------------------------------------------- queries to threshold
def test_queries_to_threshold_worked_case():
    budgets = [5, 10, 30, 60, 100]
    regret = [0.30, 0.08, 0.12, 0.04, 0.02]
    # 0.1 first reached at 10 (the rise at 30 does not undo it), 0.05 at 60
    assert queries_to_threshold(budgets, regret, 0.1) == 10
    assert queries_to_threshold(budgets, regret, 0.05) == 60
    # order of the curve does not matter; never reached is inf
    assert queries_to_threshold(budgets[::-1], regret[::-1], 0.05) == 60
    assert queries_to_threshold(budgets, regret, 0.01) == math.inf
    # at the threshold counts as reached
    assert queries_to_threshold([5, 10], [0.1, 0.0], 0.1) == 5


def test_queries_to_threshold_rejects_curves_of_two_lengths():
    with pytest.raises(ValueError, match="one length"):
        queries_to_threshold([5, 10], [0.1], 0.1)


def _rows(values, method, task="t", raters="affine"):
    """rows for one method: values[seed][budget_index] over budgets (5, 30)."""
    return [dict(task=task, raters=raters, budget=b, method=method, seed=s, regret=v[i],
                 epic=v[i] / 2, tau=1 - v[i])
            for s, v in enumerate(values) for i, b in enumerate((5, 30))]


def test_threshold_rows_per_seed_and_method():
    rows = _rows([[0.2, 0.04], [0.09, 0.2], [0.5, 0.5]], "a")
    q = {r["seed"]: r for r in threshold_rows(rows)}
    assert (q[0]["q0.1"], q[0]["q0.05"]) == (30, 30)
    assert (q[1]["q0.1"], q[1]["q0.05"]) == (5, math.inf)
    assert math.isinf(q[2]["q0.1"])


# ---------------------------------------------------------------- paired differences
def test_paired_differences_pair_by_seed():
    ref = _rows([[0.3, 0.1], [0.5, 0.2], [0.1, 0.0]], "dmirl")
    # "b" is the reference minus 0.05 on every seed, listed in another seed order
    b = _rows([[0.25, 0.05], [0.45, 0.15], [0.05, -0.05]], "b")[::-1]
    out = paired_differences(ref + b, reference="dmirl", metrics=("regret", "tau"))
    reg = [p for p in out if p["metric"] == "regret"]
    assert {p["budget"] for p in reg} == {5, 30}
    for p in reg:
        assert p["median"] == pytest.approx(-0.05)
        assert p["lo"] == pytest.approx(-0.05) and p["hi"] == pytest.approx(-0.05)
        assert p["better"] == 1.0 and p["n"] == 3
    tau = [p for p in out if p["metric"] == "tau"]
    assert all(p["median"] == pytest.approx(0.05) and p["better"] == 1.0 for p in tau)


def test_paired_differences_need_the_reference():
    with pytest.raises(ValueError, match="no rows of method 'dmirl'"):
        paired_differences(_rows([[0.1, 0.1]], "b"), reference="dmirl")


def test_bootstrap_ci_brackets_the_median_and_handles_inf():
    x = np.arange(20.0)
    lo, hi = bootstrap_ci(x)
    assert lo < np.median(x) < hi
    lo, hi = bootstrap_ci([5.0, 10.0, math.inf, math.inf, math.inf])
    assert lo in (5.0, 10.0, math.inf) and hi == math.inf


def test_threshold_table_gives_budgets_not_averages():
    from dmirl.experiments.protocols.rating_bench.summary import threshold_table

    # 4 seeds reach 0.1 at 5, 10, 30, 100: an interpolated median would be 20
    rows = [dict(task="t", raters="affine", budget=b, method="a", seed=s,
                 regret=0.0 if b >= first else 0.5)
            for s, first in enumerate((5, 10, 30, 100)) for b in (5, 10, 30, 100)]
    line = threshold_table(rows, 0.1).splitlines()[-1]
    cell = line.split("|")[3].strip()
    med, lo, hi = cell.replace("[", "").replace(",", "").replace("]", "").split()[:3]
    assert med == "10" and {lo, hi} <= {"5", "10", "30", "100"}
    assert cell.endswith("(4/4)")


def test_targets_ratio_and_best_variant():
    rows = (_rows([[0.4, 0.2], [0.4, 0.2]], "bayes") + _rows([[0.4, 0.1], [0.4, 0.1]], "raters")
            + _rows([[0.4, 0.2], [0.4, 0.2]], "dmirl") + _rows([[0.4, 0.05], [0.4, 0.05]], "gp"))
    tg = targets(rows, budget=30)
    assert tg["ratio"]["bayes"]["ratio"] == pytest.approx(0.5)
    assert tg["ratio"]["bayes"]["met"]
    best = tg["best"]["affine"]["tasks"]["t"]
    # gp (0.05, no spread) beats the best DM-IRL variant (raters, 0.1): not within
    assert best["best"] == "gp" and best["variant"] == "raters" and not best["within"]


# ---------------------------------------------------------------- tasks
def test_junction_optimum_is_the_far_end_of_the_costly_branch():
    task = make_task("junction", np.random.default_rng(0), 0.9)
    assert task.mdp.n_states == 16 and task.Phi.shape == (16, 6)
    _, policy = dmirl.solve(task.mdp, task.R)
    s = 0
    for _ in range(20):
        s = int(task.mdp.next_state[policy[s], s])
    assert s == 15  # the end of branch B, past its costs


def test_objectworld_reward_follows_levine_rule():
    task = make_task("objectworld", np.random.default_rng(1), 0.9)
    assert task.Phi.shape == (100, 10)
    assert set(np.unique(task.R)) <= {-1.0, 0.0, 1.0}
    # the features are thresholds of one distance: "<= d" implies "<= d + 1"
    for c in (0, 5):
        assert np.all(task.Phi[:, c:c + 4] <= task.Phi[:, c + 1:c + 5])
    near0 = task.Phi[:, 2] == 1  # within 3 of colour 0
    near1 = task.Phi[:, 6] == 1  # within 2 of colour 1
    np.testing.assert_array_equal(task.R, np.where(near0, np.where(near1, 1.0, -1.0), 0.0))


def test_frozenlake_task_comes_from_gymnasium():
    pytest.importorskip("gymnasium")
    task = make_task("frozenlake", np.random.default_rng(0), 0.9)
    assert task.mdp.n_states == 65 and not task.mdp.is_deterministic
    assert task.Phi[:, 0].sum() == 10 and task.Phi[:, 1].sum() == 1  # holes, goal
    assert np.all(task.Phi[-1] == 0)  # the end state


def test_span_basis_keeps_dot_products():
    Phi = np.random.default_rng(0).random((12, 40)) @ np.diag(np.r_[np.ones(20), np.zeros(20)])
    B = span_basis(Phi)
    assert B.shape == (12, 12)
    np.testing.assert_allclose(B @ B.T, Phi @ Phi.T, atol=1e-9)


def test_unknown_task_and_bad_config_are_named():
    with pytest.raises(ValueError, match="unknown 'nope'"):
        make_task("nope", np.random.default_rng(0), 0.9)
    with pytest.raises(ValueError, match="raters: unknown"):
        BenchConfig(raters=("loud",)).check()


# ---------------------------------------------------------------- a tiny run
def test_tiny_run_is_paired_nested_and_reproducible():
    cfg = BenchConfig(tasks=("chain", "frozenlake"), raters=("affine", "affine-k3", "myopic"),
                      budgets=(5, 10), methods=("dmirl", "bayes"), seeds=2)
    rows = run_bench(cfg, seed=3)
    assert len(rows) == 2 * 3 * 2 * 2 * 2
    k3 = [r for r in rows if r["raters"] == "affine-k3"]
    assert {r["k"] for r in k3} == {3} and max(r["n_scores"] for r in k3) == 30
    # myopic raters skip some walks; the affine ones rate every walk once
    assert any(r["n_scores"] < r["budget"] for r in rows if r["raters"] == "myopic")
    assert all(r["n_scores"] == r["budget"] for r in rows if r["raters"] == "affine")
    for r in rows:
        assert 0.0 <= r["regret"] <= 1.0 and 0.0 <= r["epic"] <= 1.0
    again = run_bench(cfg, seed=3)
    strip = [{k: v for k, v in r.items() if k != "seconds"} for r in rows]
    assert strip == [{k: v for k, v in r.items() if k != "seconds"} for r in again]
    other = run_bench(cfg, seed=4)
    assert [r["regret"] for r in other] != [r["regret"] for r in rows]


def test_bradley_terry_in_the_row_space_is_the_same_reward():
    from dmirl.baselines import BradleyTerry
    from dmirl.experiments.protocols.rating_bench.core import _fit

    rng = np.random.default_rng(0)
    Phi = rng.random((30, 40))
    X = rng.random((12, 40))  # more features than walks: the bench fits in X's row space
    v = X @ rng.normal(size=40) + 0.1 * rng.normal(size=12)
    direct = BradleyTerry().fit(X, v).reward(Phi)
    np.testing.assert_allclose(_fit("bradley-terry", X, v, None, None, Phi, 0.9), direct,
                               rtol=1e-4, atol=1e-4 * np.abs(direct).max())


def test_dask_backend_gives_the_rows_of_the_local_run():
    distributed = pytest.importorskip("distributed")
    cfg = BenchConfig(tasks=("chain",), raters=("affine",), budgets=(5, 10),
                      methods=("dmirl", "bayes"), seeds=2)
    local = run_bench(cfg)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        remote = run_bench(cfg, backend="dask", scheduler=cluster.scheduler_address)

    def strip(rows):
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]
    assert strip(remote) == strip(local)
