"""The Dask backend runs the same trials and returns the same rows as the local run."""

import numpy as np
import pytest

import dmirl
from dmirl.experiments import Demonstrator, ExperimentContext, parse_config, run

distributed = pytest.importorskip("distributed")


def test_local_cluster_results_equal_the_local_run(tmp_path):
    rng = np.random.default_rng(0)
    Phi = rng.random((20, 3))
    R = Phi @ np.array([3.0, -1.0, 0.5]) + 0.1 * rng.normal(size=20)
    ctx = ExperimentContext.from_arrays(Demonstrator(dmirl.grid_mdp(4, 5, Phi, 0.9)), R, Phi)
    cfg = parse_config({"figure": "figdask", "terrain": {"gamma": 0.9},
                        "trajectories": {"counts": [3, 6], "length": 8},
                        "judge": {"levels": [0.0, 1.0]}, "trials": {"count": 3}})
    local = run(cfg, ctx, progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        by_address = run(cfg, ctx, backend="dask", scheduler=cluster.scheduler_address,
                         progress=False)
        by_client = run(cfg, ctx, backend="dask", scheduler=client, progress=False)
    assert by_address.rows == local.rows
    assert by_client.rows == local.rows
    local.to_csv(tmp_path / "a.csv")
    by_address.to_csv(tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_run_trials_on_a_cluster_keeps_the_order_of_the_work():
    from dmirl.experiments.runner import run_trials

    work = [(3, t) for t in (4, 0, 2)] + [(2, 10)]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        assert run_trials(pow, work, backend="dask",
                          scheduler=cluster.scheduler_address) == [81, 1, 9, 1024]
