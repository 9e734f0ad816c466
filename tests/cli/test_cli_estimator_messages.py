import json

import numpy as np

import dmirl
from dmirl.cli import main


def _files(tmp_path):
    rng = np.random.default_rng(0)
    Phi = rng.random((20, 3))
    np.save(tmp_path / "phi.npy", Phi)
    mdp = dmirl.grid_mdp(4, 5, Phi, 0.9)
    ts = dmirl.rollout(mdp, "random", 8, 6, rng=1)
    v = dmirl.true_scores(ts, Phi @ np.array([2.0, -1.0, 0.5]), 0.9)
    lines = ["trajectory_id,t,state"] + [f"T{i},{t},{s}" for i, tr in enumerate(ts)
                                         for t, s in enumerate(tr)]
    (tmp_path / "traj.csv").write_text("\n".join(lines) + "\n")
    (tmp_path / "scores.csv").write_text(
        "trajectory_id,score\n" + "\n".join(f"T{i},{float(x)!r}" for i, x in enumerate(v))
        + "\n")
    M = dmirl.discounted_feature_sums(ts, Phi, 0.9)
    scale = np.abs(Phi).max(axis=0)  # --method lasso's default scaling: Phi-max
    return tmp_path, float(np.abs((M / scale).T @ v).max() / len(v))


def _learn(d, alpha):
    return main(["learn", "--trajectories", str(d / "traj.csv"), "--scores",
                 str(d / "scores.csv"), "--features", str(d / "phi.npy"), "--gamma", "0.9",
                 "--method", "lasso", "--alpha", repr(alpha), "--out", str(d / "out")])


def test_learn_with_an_alpha_that_zeroes_every_weight_says_the_largest_useful_one(
        tmp_path, capsys):
    d, amax = _files(tmp_path)
    assert _learn(d, 10 * amax) == 0
    out = capsys.readouterr().out
    warning = [ln for ln in out.splitlines() if "every weight is zero" in ln]
    assert len(warning) == 1 and f"= {amax:.4g}" in warning[0]
    assert "largest useful alpha" in warning[0] and "Traceback" not in out
    report = json.loads((d / "out" / "report.json").read_text())
    assert report["nonzero_weights"] == 0
    assert any("largest useful alpha" in w for w in report["warnings"])


def test_learn_with_a_useful_alpha_has_no_such_warning(tmp_path, capsys):
    d, amax = _files(tmp_path)
    assert _learn(d, 0.5 * amax) == 0
    assert "every weight is zero" not in capsys.readouterr().out
