"""Results depend on the config only: not on jobs, call order or repetition."""

import csv
from pathlib import Path

import numpy as np
import pytest

import dmirl
from dmirl.experiments import (
    Demonstrator,
    ExperimentContext,
    load_config,
    parse_config,
    run,
    trial_seed,
)


def _context(seed=0, S_side=5, k=3):
    rng = np.random.default_rng(seed)
    Phi = rng.random((S_side * S_side, k))
    R = Phi @ rng.normal(size=k) + 0.2 * rng.normal(size=S_side * S_side)
    mdp = dmirl.grid_mdp(S_side, S_side, Phi, 0.9)
    return ExperimentContext.from_arrays(Demonstrator(mdp), R, Phi)


def _config(trials=4, seed=0, nested=True):
    return parse_config({"figure": "figdet", "terrain": {"gamma": 0.9},
                         "trajectories": {"counts": [3, 8], "length": 10, "nested": nested},
                         "judge": {"levels": [0.0, 0.5]},
                         "trials": {"count": trials, "seed": seed}})


def test_one_job_and_two_jobs_give_identical_csvs(tmp_path):
    ctx, cfg = _context(), _config()
    one = run(cfg, ctx, jobs=1, progress=False)
    two = run(cfg, ctx, jobs=2, progress=False)
    one.to_csv(tmp_path / "one.csv")
    two.to_csv(tmp_path / "two.csv")
    assert (tmp_path / "one.csv").read_bytes() == (tmp_path / "two.csv").read_bytes()


def test_repeated_runs_are_identical_and_seeds_change_results():
    ctx = _context()
    a = run(_config(), ctx, progress=False).rows
    b = run(_config(), ctx, progress=False).rows
    c = run(_config(seed=1), ctx, progress=False).rows
    assert a == b
    assert [r[5] for r in a] != [r[5] for r in c]
    assert [r[6] for r in a] != [r[6] for r in c]


def test_a_trial_does_not_depend_on_how_many_trials_run():
    ctx = _context()
    few = run(_config(trials=2), ctx, progress=False).rows
    many = run(_config(trials=4), ctx, progress=False).rows
    assert few == [r for r in many if r[4] < 2]


RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"


@pytest.mark.parametrize("figure", ["fig1b", "fig1c", "fig1d", "fig2c"])
def test_trial_seeds_are_the_ones_of_the_published_results(figure):
    """The seeds in docs/results (written when the figures were run) come back from
    the config alone: a change of seeding would silently change every figure."""
    cfg = load_config(figure)
    recorded = {}
    with open(RESULTS / f"{figure}.csv", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            recorded[int(row["trial"])] = int(row["seed"])
    assert len(recorded) == cfg.trials.count
    assert {t: trial_seed(cfg, t) for t in recorded} == recorded


def test_trial_seed_depends_on_the_seed_figure_and_trial_only():
    base = trial_seed(_config(seed=3), 2)
    assert trial_seed(_config(seed=3, trials=9), 2) == base  # not on the number of trials
    others = {trial_seed(_config(seed=4), 2), trial_seed(_config(seed=3), 1)}
    renamed = parse_config({"figure": "figother", "terrain": {"gamma": 0.9},
                            "trajectories": {"counts": [3, 8], "length": 10},
                            "judge": {"levels": [0.0, 0.5]},
                            "trials": {"count": 4, "seed": 3}})
    others.add(trial_seed(renamed, 2))
    assert base not in others and len(others) == 3
    ind = _config(seed=3, nested=False)
    assert trial_seed(ind, 2, 0.5, 8) != trial_seed(ind, 2, 0.5, 3)
    with pytest.raises(ValueError, match="level, n"):
        trial_seed(ind, 2)
