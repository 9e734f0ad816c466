"""Results depend on the config only: not on jobs, call order or repetition."""

import numpy as np

import dmirl
from dmirl.experiments import Demonstrator, ExperimentContext, parse_config, run, trial_seed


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


def test_trial_seed_is_a_seed_sequence_of_the_config_words():
    import zlib
    cfg = _config(seed=3)
    want = np.random.SeedSequence([3, zlib.crc32(b"figdet"), 2]).generate_state(1, np.uint32)[0]
    assert trial_seed(cfg, 2) == int(want)
    ind = _config(seed=3, nested=False)
    assert trial_seed(ind, 2, 0.5, 8) != trial_seed(ind, 2, 0.5, 3)
