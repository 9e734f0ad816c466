import json

import numpy as np
import pytest

import dmirl
from dmirl.cli import main


def test_demo_on_a_random_grid_prints_f(capsys):
    assert main(["demo", "--terrain", "grid", "--trajectories", "20"]) == 0
    out = capsys.readouterr().out
    f = float(out.split("f(w_hat) = ")[1].split()[0])
    assert 0.0 <= f <= 1.0 and "floor" in out and "roof" in out


@pytest.fixture
def byo_files(tmp_path):
    rng = np.random.default_rng(0)
    Phi = rng.random((20, 3))
    np.save(tmp_path / "phi.npy", Phi)
    mdp = dmirl.grid_mdp(4, 5, Phi, 0.9)
    ts = dmirl.rollout(mdp, "random", 8, 6, rng=1)
    w = np.array([2.0, -1.0, 0.5])
    v = dmirl.true_scores(ts, Phi @ w, 0.9)
    lines = ["trajectory_id,t,state"] + [f"T{i},{t},{s}" for i, tr in enumerate(ts)
                                         for t, s in enumerate(tr)]
    (tmp_path / "traj.csv").write_text("\n".join(lines) + "\n")
    (tmp_path / "scores.csv").write_text(
        "trajectory_id,score\n" + "\n".join(f"T{i},{float(x)!r}" for i, x in enumerate(v)) + "\n")
    return tmp_path, w


def test_learn_recovers_weights_and_writes_outputs(byo_files, capsys):
    d, w = byo_files
    rc = main(["learn", "--trajectories", str(d / "traj.csv"), "--scores",
               str(d / "scores.csv"), "--features", str(d / "phi.npy"), "--gamma", "0.9",
               "--grid", "4x5", "--out", str(d / "out")])
    assert rc == 0
    weights = np.loadtxt(d / "out" / "weights.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(weights[:, 1], w, atol=1e-8)
    report = json.loads((d / "out" / "report.json").read_text())
    assert report["rank_M"] == 3 and report["fit_residual_inf"] < 1e-8
    policy = np.loadtxt(d / "out" / "policy.csv", delimiter=",", skiprows=1)
    assert policy.shape == (20, 3)


def test_learn_reports_bad_input_without_traceback(byo_files, capsys):
    d, _ = byo_files
    (d / "bad.csv").write_text("trajectory_id,score\nT0,abc\n")
    rc = main(["learn", "--trajectories", str(d / "traj.csv"), "--scores",
               str(d / "bad.csv"), "--features", str(d / "phi.npy")])
    err = capsys.readouterr().err
    assert rc == 2 and "column score has non-numeric values" in err
    assert "Traceback" not in err


def test_learn_warns_about_rank_deficiency(byo_files, capsys):
    d, _ = byo_files
    (d / "few.csv").write_text("trajectory_id,score\nT0,1.0\n")
    rc = main(["learn", "--trajectories", str(d / "traj.csv"), "--scores",
               str(d / "few.csv"), "--features", str(d / "phi.npy"), "--out", str(d / "o")])
    out = capsys.readouterr().out
    assert rc == 0 and "rank 1 < 3 features" in out and "2 more trajectories" in out
    assert "7 of 8 trajectories have no score" in out
