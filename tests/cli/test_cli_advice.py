"""No silent nonsense (issue 9): rank advice, wrong grids, help, --formats, progress."""

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

import dmirl
from dmirl.cli import build_parser, main

# ------------------------------------------------------------------ rank advice


def _learn(d, Phi, ts, v, out, extra=()):
    np.save(d / "phi.npy", Phi)
    (d / "traj.csv").write_text("trajectory_id,t,state\n" + "".join(
        f"T{i},{t},{s}\n" for i, tr in enumerate(ts) for t, s in enumerate(tr)))
    (d / "scores.csv").write_text("trajectory_id,score\n" + "".join(
        f"T{i},{float(x)!r}\n" for i, x in enumerate(v)))
    return main(["learn", "--trajectories", str(d / "traj.csv"), "--scores",
                 str(d / "scores.csv"), "--features", str(d / "phi.npy"), "--gamma", "0.9",
                 "--out", str(out), *extra])


def _warnings(out):
    return json.loads((Path(out) / "report.json").read_text())["warnings"]


def _domain(Phi, r, T=8, seed=1):
    mdp = dmirl.grid_mdp(4, 5, Phi, 0.9)
    return dmirl.rollout(mdp, "random", r, T, rng=seed)


def test_rank_advice_too_few_trajectories(tmp_path):
    Phi = np.random.default_rng(0).random((20, 3))
    assert np.linalg.matrix_rank(Phi) == 3
    ts = _domain(Phi, 1)
    v = dmirl.true_scores(ts, Phi @ [1.0, 2.0, 3.0], 0.9)
    assert _learn(tmp_path, Phi, ts, v, tmp_path / "o") == 0
    (note,) = [w for w in _warnings(tmp_path / "o") if "rank" in w]
    assert "M has rank 1 < 3 features" in note
    assert "score at least 2 more trajectories" in note
    assert "no number of trajectories" not in note


def test_rank_advice_collinear_features_says_trajectories_cannot_help(tmp_path):
    rng = np.random.default_rng(0)
    A = rng.random((20, 2))
    Phi = np.column_stack([A, A[:, 0] + A[:, 1]])  # the third feature is the sum
    assert np.linalg.matrix_rank(Phi) == 2
    ts = _domain(Phi, 30)
    R = Phi @ [1.0, -2.0, 0.5]
    v = dmirl.true_scores(ts, R, 0.9)
    assert _learn(tmp_path, Phi, ts, v, tmp_path / "o") == 0
    (note,) = [w for w in _warnings(tmp_path / "o") if "rank" in w]
    assert "no number of trajectories can help" in note
    assert "collinear (rank(Phi) = 2 < 3)" in note
    assert "more trajectories with" not in note
    # the note claims the reward is still determined: check it against the true reward
    reward = np.loadtxt(tmp_path / "o" / "reward.csv", delimiter=",", skiprows=1)[:, 1]
    np.testing.assert_allclose(reward, R, atol=1e-8)


def test_rank_advice_more_features_than_states(tmp_path):
    Phi = np.random.default_rng(0).random((20, 25))
    ts = _domain(Phi, 40)
    v = dmirl.true_scores(ts, Phi @ np.ones(25), 0.9)
    assert _learn(tmp_path, Phi, ts, v, tmp_path / "o") == 0
    (note,) = [w for w in _warnings(tmp_path / "o") if "rank" in w]
    assert "more features (k = 25) than states (S = 20)" in note
    assert "no number of trajectories" in note


def test_rank_advice_both_causes(tmp_path):
    rng = np.random.default_rng(0)
    A = rng.random((20, 2))
    Phi = np.column_stack([A, 2 * A[:, 0]])
    ts = _domain(Phi, 1)
    v = dmirl.true_scores(ts, Phi @ [1.0, 1.0, 1.0], 0.9)
    assert _learn(tmp_path, Phi, ts, v, tmp_path / "o") == 0
    (note,) = [w for w in _warnings(tmp_path / "o") if "rank" in w]
    assert "score at least 1 more trajectories" in note
    assert "beyond rank(Phi) = 2 more trajectories do not help" in note


def test_rank_advice_is_printed_as_one_line(tmp_path, capsys):
    Phi = np.random.default_rng(0).random((20, 3))
    ts = _domain(Phi, 1)
    _learn(tmp_path, Phi, ts, dmirl.true_scores(ts, Phi[:, 0], 0.9), tmp_path / "o")
    out = capsys.readouterr().out
    (line,) = [ln for ln in out.splitlines() if "M has rank" in ln]
    assert line.startswith("  warning: M has rank 1 < 3 features")


# ----------------------------------------------------------- wrong grid geometry


def _non_neighbour_steps(ts, h, w):
    """Brute force: consecutive states that are neither equal nor 4-neighbours on h x w."""
    bad = 0
    for tr in ts:
        for a, b in zip(tr[:-1], tr[1:]):
            (ra, ca), (rb, cb) = divmod(int(a), w), divmod(int(b), w)
            bad += not (a == b or abs(ra - rb) + abs(ca - cb) == 1)
    return bad


def test_transposed_grid_is_warned_with_the_count(tmp_path):
    Phi = np.random.default_rng(0).random((20, 3))
    ts = _domain(Phi, 10)  # walks on a 4 x 5 grid
    v = dmirl.true_scores(ts, Phi[:, 0], 0.9)
    assert _learn(tmp_path, Phi, ts, v, tmp_path / "good", ["--grid", "4x5"]) == 0
    assert not [w for w in _warnings(tmp_path / "good") if "--grid" in w]
    assert _learn(tmp_path, Phi, ts, v, tmp_path / "bad", ["--grid", "5x4"]) == 0
    (note,) = [w for w in _warnings(tmp_path / "bad") if "--grid" in w]
    n_steps = sum(len(t) - 1 for t in ts)
    bad = _non_neighbour_steps(ts, 5, 4)
    assert bad > 0
    assert f"--grid 5x4: {bad} of {n_steps} steps" in note
    assert "under --grid 4x5 only 0 are: is the grid transposed?" in note


def test_impossible_steps_under_transitions_are_warned(tmp_path):
    Phi = np.random.default_rng(0).random((20, 3))
    ts = _domain(Phi, 6)
    stay = np.tile(np.arange(20), (2, 1))  # a learner's MDP that can only stay put
    np.savez(tmp_path / "dyn.npz", next_state=stay)
    v = dmirl.true_scores(ts, Phi[:, 0], 0.9)
    assert _learn(tmp_path, Phi, ts, v, tmp_path / "o",
                  ["--transitions", str(tmp_path / "dyn.npz")]) == 0
    moves = sum(int(np.sum(t[1:] != t[:-1])) for t in ts)
    (note,) = [w for w in _warnings(tmp_path / "o") if "--transitions" in w]
    assert f"{moves} of {sum(len(t) - 1 for t in ts)} steps" in note
    # the stochastic form of the same dynamics gives the same count
    P = np.stack([np.eye(20)] * 2)
    np.savez(tmp_path / "dynP.npz", P=P)
    assert _learn(tmp_path, Phi, ts, v, tmp_path / "o2",
                  ["--transitions", str(tmp_path / "dynP.npz")]) == 0
    (note2,) = [w for w in _warnings(tmp_path / "o2") if "--transitions" in w]
    assert f"{moves} of" in note2


# ------------------------------------------------------------- help and formats


def _all_parsers(parser, path=("dmirl",)):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _all_parsers(sub, path + (name,))


def test_every_option_has_help_text():
    missing = []
    for path, parser in _all_parsers(build_parser()):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                continue
            if not action.help or action.help == argparse.SUPPRESS:
                missing.append(f"{' '.join(path)} {'/'.join(action.option_strings) or action.dest}")
    assert missing == []


def test_learn_formats_prints_the_shipped_formats(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["learn", "--formats"])  # no other option needed, like --version
    assert exc.value.code == 0
    text = capsys.readouterr().out
    docs = Path(__file__).resolve().parents[2] / "docs" / "formats.md"
    assert text == docs.read_text(encoding="utf-8")  # the package copy is the docs page
    assert "trajectory_id,t,state" in text


def test_learn_help_points_to_formats_not_to_a_docs_file(capsys):
    with pytest.raises(SystemExit):
        main(["learn", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "dmirl learn --formats" in text and "docs/formats.md" not in text


# ------------------------------------------------------------------- progress


def test_no_progress_output_when_stderr_is_not_a_terminal(learn_inputs, tmp_path, capsys):
    d, argv = learn_inputs
    assert main(argv + ["--out", str(tmp_path / "o")]) == 0
    assert capsys.readouterr().err == ""


def test_progress_shows_stages_on_a_terminal(learn_inputs, tmp_path, capsys, monkeypatch):
    import sys

    d, argv = learn_inputs
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    assert main(argv + ["--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "dmirl learn" in err and "fit" in err and "read trajectories" in err


def test_progress_on_a_terminal_for_hardness_reduce(tmp_path, capsys, monkeypatch):
    import sys

    f = tmp_path / "a.cnf"
    f.write_text("p cnf 3 1\n1 2 3 0\n")
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    assert main(["hardness", "reduce", str(f)]) == 0
    assert "exact search (MILP)" in capsys.readouterr().err
