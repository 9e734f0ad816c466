"""`dmirl learn`'s defaults on a terrain, through the command line itself.

For each trial: 30 uniform-random trajectories of 50 states on the terrain's grid,
scored by the synthetic judge at eta 0 and 2, written as the CSV files a user would
give; then ``dmirl learn`` with its defaults and with the command line's former
answers (``--method l2 --feature-scale none``; ``--method lasso`` with M-max, which
``--feature-scale`` no longer offers, so that one is fitted in Python), and f of each
learned reward on the whole grid (docs/experiments.md, "Defaults of dmirl learn"):

    python tools/learn_defaults_check.py --terrain yell-meadow --trials 5
"""

from __future__ import annotations

import argparse
import tempfile
import time
from contextlib import redirect_stdout
from io import StringIO
from pathlib import Path

import numpy as np

import dmirl
from dmirl import terrain as T
from dmirl.cli import main

RUNS = {
    "default (auto)": [],
    "--method lasso (Phi-max)": ["--method", "lasso"],
    "--method l2 --feature-scale none (the old default)": ["--method", "l2",
                                                            "--feature-scale", "none"],
}


def run(name, trials, n=30, length=50, gamma=0.95):
    t = T.load(name, gamma=gamma)
    Phi = np.asarray(t.features("expanded"))
    R = np.asarray(t.cell_reward, dtype=float)
    mdp = dmirl.grid_mdp(t.height, t.width, Phi, gamma)
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        np.save(d / "phi.npy", Phi)
        for trial in range(trials):
            ts = dmirl.rollout(mdp, "random", n, length, rng=1000 + trial)
            (d / "traj.csv").write_text("trajectory_id,t,state\n" + "".join(
                f"T{i},{k},{s}\n" for i, tr in enumerate(ts) for k, s in enumerate(tr)))
            M = dmirl.discounted_feature_sums(ts, Phi, gamma)
            for eta in (0.0, 2.0):
                v = dmirl.SyntheticJudge(R, gamma, eta=eta).score(ts, rng=2000 + trial)
                (d / "scores.csv").write_text("trajectory_id,score\n" + "".join(
                    f"T{i},{float(x)!r}\n" for i, x in enumerate(v)))
                rewards = {}
                for label, extra in RUNS.items():
                    argv = ["learn", "--trajectories", str(d / "traj.csv"), "--scores",
                            str(d / "scores.csv"), "--features", str(d / "phi.npy"),
                            "--gamma", str(gamma), "--out", str(d / "out"), "--force",
                            *extra]
                    with redirect_stdout(StringIO()):
                        assert main(argv) == 0
                    rewards[label] = np.loadtxt(d / "out" / "reward.csv", delimiter=",",
                                                skiprows=1)[:, 1]
                w = dmirl.DMIRL("lasso", feature_scale="max").fit(M, v).coef_
                rewards["lasso M-max (the CLI's lasso before)"] = Phi @ w
                for label, r in rewards.items():
                    res.setdefault((eta, label), []).append(
                        float(dmirl.learning_score(mdp, R, r)))
    print(f"{name}, {trials} trials, n = {n} random trajectories, whole grid")
    print("| dmirl learn | eta 0 | eta 2 |\n|---|---|---|")
    for label in [*RUNS, "lasso M-max (the CLI's lasso before)"]:
        cells = []
        for eta in (0.0, 2.0):
            f = np.array(res[(eta, label)])
            cells.append(f"{f.mean():.3f} ± {f.std(ddof=1) / np.sqrt(f.size):.3f}")
        print(f"| {label} | {' | '.join(cells)} |")


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--terrain", default="yell-meadow")
    p.add_argument("--trials", type=int, default=5)
    a = p.parse_args()
    t0 = time.perf_counter()
    run(a.terrain, a.trials)
    print(f"({time.perf_counter() - t0:.0f} s)")
