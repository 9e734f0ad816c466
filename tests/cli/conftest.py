"""Shared inputs and checks for the CLI tests: small valid files, tree snapshots."""

from pathlib import Path

import numpy as np
import pytest

import dmirl
from dmirl.cli import main


def snapshot(root: Path) -> dict:
    """Every file and directory under ``root`` (hidden ones too) -> its bytes (or "dir")."""
    root = Path(root)
    if not root.exists():
        return {}
    out = {}
    for p in sorted(root.rglob("*")):
        out[str(p.relative_to(root))] = "dir" if p.is_dir() else p.read_bytes()
    return out


def leftovers(parent: Path) -> list:
    """Temporary siblings an interrupted write would leave (``.NAME.partial-*``, ``.old-*``)."""
    return sorted(p.name for p in Path(parent).iterdir()
                  if ".partial-" in p.name or ".old-" in p.name)


def write_learn_inputs(d: Path, *, S_shape=(4, 5), k=3, r=8, T=6, seed=0, gamma=0.9):
    """Valid ``dmirl learn`` inputs in ``d``: phi.npy, traj.csv, scores.csv (exact scores)."""
    h, w = S_shape
    rng = np.random.default_rng(seed)
    Phi = rng.random((h * w, k))
    np.save(d / "phi.npy", Phi)
    mdp = dmirl.grid_mdp(h, w, Phi, gamma)
    ts = dmirl.rollout(mdp, "random", r, T, rng=seed + 1)
    wt = rng.normal(size=k)
    v = dmirl.true_scores(ts, Phi @ wt, gamma)
    lines = ["trajectory_id,t,state"] + [f"T{i},{t},{s}" for i, tr in enumerate(ts)
                                         for t, s in enumerate(tr)]
    (d / "traj.csv").write_text("\n".join(lines) + "\n")
    (d / "scores.csv").write_text(
        "trajectory_id,score\n" + "\n".join(f"T{i},{float(x)!r}" for i, x in enumerate(v))
        + "\n")
    return Phi, ts, wt, v


@pytest.fixture
def tree():
    """``tree.snapshot(dir)``, ``tree.leftovers(parent)`` and ``tree.write_learn_inputs(d)``
    (the functions above; stateless)."""
    class Tree:
        pass
    t = Tree()
    t.snapshot, t.leftovers, t.write_learn_inputs = snapshot, leftovers, write_learn_inputs
    return t


@pytest.fixture
def learn_inputs(tmp_path):
    """(dir, argv prefix) of a valid ``dmirl learn`` run on a 4 x 5 grid, k = 3, gamma 0.9."""
    d = tmp_path / "in"
    d.mkdir()
    write_learn_inputs(d)
    argv = ["learn", "--trajectories", str(d / "traj.csv"), "--scores", str(d / "scores.csv"),
            "--features", str(d / "phi.npy"), "--gamma", "0.9"]
    return d, argv


@pytest.fixture
def fails(capsys):
    """``fails(argv, *names)``: run the CLI, assert exit code 2 and one error line naming
    every one of ``names``, no traceback; return that line."""
    def run(argv, *names, code=2):
        rc = main([str(a) for a in argv])
        cap = capsys.readouterr()
        assert rc == code, (rc, cap.err)
        lines = cap.err.strip().splitlines()
        assert len(lines) == 1, cap.err
        assert "Traceback" not in cap.err and "Error:" not in cap.err
        assert "error: " in lines[0]
        for n in names:
            assert str(n) in lines[0], (n, lines[0])
        return lines[0]
    return run
