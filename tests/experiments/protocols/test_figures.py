"""The figures protocol: one trial -> rows of f, checked against hand-built pipelines."""


import numpy as np
import pytest

import dmirl
from dmirl.experiments import (
    CSV_COLUMNS,
    Demonstrator,
    ExperimentContext,
    build_context,
    parse_config,
    read_csv,
    run,
    run_trial,
    trial_seed,
    write_outputs,
)
from dmirl.experiments.context import trial_visitation


class StandInTerrain:
    """A small random terrain with the dmirl.terrain interface used by the runner."""

    def __init__(self, height=6, width=8, k=4, gamma=0.9, seed=0, noise=0.3):
        rng = np.random.default_rng(seed)
        self.height, self.width = height, width
        S = height * width
        self._small = rng.random((S, k))
        self._expanded = np.concatenate([self._small, rng.random((S, 3 * S))], axis=1)
        w = rng.normal(size=k) * 5
        self.cell_reward = self._small @ w + noise * rng.normal(size=S)
        self.mdp = dmirl.grid_mdp(height, width, self._small, gamma)

    def features(self, pool):
        return self._small if pool == "small" else self._expanded.astype(np.float32)

    def split_halves(self):
        half = self.width // 2
        parts = []
        for cols in (slice(0, half), slice(half, self.width)):
            idx = np.arange(self.height * self.width).reshape(self.height, self.width)[:, cols]
            parts.append(_SubTerrain(self, idx.ravel(), self.height, idx.shape[1]))
        return tuple(parts)


class _SubTerrain:
    def __init__(self, parent, idx, height, width):
        self.height, self.width = height, width
        self.cell_reward = parent.cell_reward[idx]
        self._parent, self._idx = parent, idx
        self.mdp = dmirl.grid_mdp(height, width, parent.features("small")[idx],
                                  parent.mdp.gamma)

    def features(self, pool):
        return self._parent.features(pool)[self._idx]


def config(**sections):
    raw = {"figure": "figt",
           "terrain": {"name": "stand-in", "gamma": 0.9},
           "trajectories": {"counts": [3, 6, 10], "length": 12},
           "judge": {"condition": "eta", "levels": [0.0, 1.0]},
           "trials": {"count": 3, "seed": 5}}
    for k, v in sections.items():
        raw[k] = {**raw.get(k, {}), **v}
    return parse_config(raw)


@pytest.fixture(scope="module")
def terrain():
    return StandInTerrain()


def test_rows_cover_every_level_count_and_trial(terrain):
    cfg = config()
    res = run(cfg, terrain=terrain, progress=False)
    assert len(res.rows) == cfg.n_runs == 2 * 3 * 3
    keys = {(r[2], r[3], r[4]) for r in res.rows}
    assert keys == {(l, n, t) for l in (0.0, 1.0) for n in (3, 6, 10) for t in range(3)}
    f = np.array([r[6] for r in res.rows])
    assert np.all((0 <= f) & (f <= 1))
    assert {r[0] for r in res.rows} == {"figt"} and {r[1] for r in res.rows} == {"eta"}


def _dense_optimum(mdp, R, sweeps=3000):
    """start . V* by dense value iteration (independent of dmirl.solve and evaluation)."""
    P = np.stack([p.toarray() for p in mdp.P])  # (A, S, S)
    V = np.zeros(mdp.n_states)
    for _ in range(sweeps):  # gamma^3000 is far below round-off for gamma = 0.9
        V = R + mdp.gamma * (P @ V).max(axis=0)
    return float(mdp.start @ V)


def _dense_f(mdp, R_true, R_hat):
    """f of R_hat in mdp: the learned policy's dense value over dense V*, unclipped."""
    S = mdp.n_states
    R = R_true - R_true.min()
    _, pol = dmirl.solve(mdp, R_hat)  # the learner's policy (what f scores)
    P = np.stack([p.toarray() for p in mdp.P])[pol, np.arange(S)]
    value = mdp.start @ np.linalg.solve(np.eye(S) - mdp.gamma * P, R)
    return value / _dense_optimum(mdp, R)


def _hand_f(terrain, w):
    """f of reward Phi w by dense linear algebra (independent of dmirl.evaluation)."""
    return _dense_f(terrain.mdp, terrain.cell_reward, terrain.features("small") @ w)


def test_a_row_matches_a_hand_built_pipeline(terrain):
    cfg = config()
    rows = run_trial(cfg, build_context(cfg, terrain), 1)
    seed = trial_seed(cfg, 1)
    assert all(r[5] == seed for r in rows)
    # Trajectories: the trial's stream (child 0 of SeedSequence([seed, 0])).
    child = np.random.SeedSequence([seed, 0]).spawn(1)[0]
    traj = dmirl.rollout(terrain.mdp, "random", 10, 12, rng=np.random.default_rng(child))
    states = traj.to_padded()
    disc = 0.9 ** np.arange(12)
    M = np.stack([(terrain.features("small")[s] * disc[:, None]).sum(0) for s in states])
    v = np.array([(terrain.cell_reward[s] * disc).sum() for s in states])
    for n in (3, 6, 10):
        w = np.linalg.lstsq(M[:n], v[:n], rcond=None)[0]
        row = next(r for r in rows if r[2] == 0.0 and r[3] == n)
        assert row[6] == pytest.approx(_hand_f(terrain, w), abs=1e-9)


def test_noise_at_level_eta_is_the_multiplicative_judge(terrain):
    cfg = config()
    ctx = build_context(cfg, terrain)
    rows = run_trial(cfg, ctx, 0)
    seed = trial_seed(cfg, 0)
    child = np.random.SeedSequence([seed, 0]).spawn(1)[0]
    traj = dmirl.rollout(terrain.mdp, "random", 10, 12, rng=np.random.default_rng(child))
    M = dmirl.discounted_feature_sums(traj, terrain.features("small"), 0.9)
    v_true = dmirl.true_scores(traj, terrain.cell_reward, 0.9)
    import zlib
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1, zlib.crc32(b"eta"), 1_000_000]))
    U = rng.uniform(-1.0, 1.0, size=10)
    v = v_true + 0.5 * U * v_true
    w = np.linalg.lstsq(M[:6], v[:6], rcond=None)[0]
    row = next(r for r in rows if r[2] == 1.0 and r[3] == 6)
    assert row[6] == pytest.approx(_hand_f(terrain, w), abs=1e-9)


def test_noise_free_linear_reward_with_enough_trajectories_gives_f_one():
    t = StandInTerrain(noise=0.0, seed=3)
    cfg = config(judge={"levels": [0.0]}, trajectories={"counts": [10, 20]})
    res = run(cfg, terrain=t, progress=False)
    assert all(r[6] == pytest.approx(1.0, abs=1e-12) for r in res.rows)


def test_baselines_match_independent_computations(terrain):
    cfg = config()
    ctx = build_context(cfg, terrain)
    S, g = terrain.mdp.n_states, terrain.mdp.gamma
    R = terrain.cell_reward - terrain.cell_reward.min()
    P = np.zeros((S, S))
    for a in range(4):
        P[np.arange(S), terrain.mdp.next_state[a]] += 0.25
    v_rand = np.full(S, 1 / S) @ np.linalg.solve(np.eye(S) - g * P, R)
    v_star = _dense_optimum(terrain.mdp, R)
    assert ctx.baselines["floor"] == pytest.approx(v_rand / v_star, rel=1e-9)
    w = np.linalg.pinv(terrain.features("small")) @ terrain.cell_reward
    assert ctx.baselines["roof"] == pytest.approx(_hand_f(terrain, w), abs=1e-9)
    assert ctx.baselines["floor"] < ctx.baselines["roof"] <= 1.0


def test_expanded_pool_lasso_runs_on_float32_features(terrain):
    cfg = config(terrain={"features": "expanded"}, estimator={"method": "lasso"})
    res = run(cfg, terrain=terrain, progress=False)
    assert res.baselines["roof"] == 1.0  # more features than states: interpolation
    assert len(res.rows) == cfg.n_runs


def test_quantised_scores_with_many_bins_approach_the_noise_free_fit(terrain):
    cfg = config(judge={"condition": "bins", "levels": [2, 100000]},
                 trajectories={"counts": [10]})
    noise_free = config(judge={"levels": [0.0]}, trajectories={"counts": [10]})
    fine = [r[6] for r in run(cfg, terrain=terrain, progress=False).rows if r[2] == 100000]
    exact = [r[6] for r in run(noise_free, terrain=terrain, progress=False).rows]
    np.testing.assert_allclose(fine, exact, atol=1e-3)


def test_round_robin_demonstrators_keep_their_order():
    # Three demonstrators that each start in their own state and never move.
    S = 6
    stay = np.tile(np.arange(S), (2, 1))
    demos = []
    for d in range(3):
        start = np.zeros(S)
        start[d] = 1.0
        demos.append(Demonstrator(dmirl.TabularMDP(stay, np.eye(S), 0.9, start=start),
                                  "random", f"d{d}"))
    Z = trial_visitation(ExperimentContext.from_arrays(demos, np.arange(S, dtype=float), np.eye(S),
                                                  baselines=False),
                    7, 4, 0.9, np.random.SeedSequence(0))
    assert Z.shape == (7, S)
    assert list(np.asarray(Z.argmax(axis=1)).ravel()) == [0, 1, 2, 0, 1, 2, 0]


def test_transfer_context_scores_on_the_other_half(terrain):
    left, right = terrain.split_halves()
    rng = np.random.default_rng(4)
    demos = [Demonstrator(dmirl.random_mdp(left.mdp.n_states, 4, 1, gamma=0.9, rng=rng),
                          rng.dirichlet(np.ones(4), size=left.mdp.n_states), f"d{i}")
             for i in range(3)]
    ctx = ExperimentContext.from_arrays(demos, left.cell_reward, left.features("small"),
                                        right.mdp, right.cell_reward, right.features("small"))
    assert set(ctx.baselines) == {"floor", "roof", "roof_transfer"}
    cfg = config(terrain={"split": "halves"}, trajectories={"demonstrators": "transfer"})
    res = run(cfg, context=ctx, progress=False)
    assert len(res.rows) == cfg.n_runs
    # By hand: trial 1, noise-free; trajectory j from demonstrator j % 3 on its
    # own stream; the reward is fitted on the left and applied to the right.
    seed = trial_seed(cfg, 1)
    streams = np.random.SeedSequence([seed, 0]).spawn(3)
    n_max = cfg.trajectories.counts[-1]
    per_demo = [dmirl.rollout(d.mdp, d.policy, len(range(i, n_max, 3)), 12,
                              rng=np.random.default_rng(streams[i])).to_padded()
                for i, d in enumerate(demos)]
    states = np.stack([per_demo[j % 3][j // 3] for j in range(n_max)])
    disc = 0.9 ** np.arange(12)
    Phi_left = left.features("small")
    M = np.einsum("jtk,t->jk", Phi_left[states], disc)
    v = (left.cell_reward[states] * disc).sum(axis=1)
    rows = {(r[3], r[4]): r[6] for r in res.rows if r[2] == 0.0}
    for n in cfg.trajectories.counts:
        w = np.linalg.lstsq(M[:n], v[:n], rcond=None)[0]
        want = _dense_f(right.mdp, right.cell_reward, right.features("small") @ w)
        assert rows[(n, 1)] == pytest.approx(want, abs=1e-9)
    # the roof of the transfer: the least-squares reward fitted on the left
    w_roof = np.linalg.lstsq(Phi_left, left.cell_reward, rcond=None)[0]
    assert ctx.baselines["roof_transfer"] == pytest.approx(
        _dense_f(right.mdp, right.cell_reward, right.features("small") @ w_roof), abs=1e-9)


def test_summary_of_a_result_without_rows_has_empty_cells():
    from dmirl.experiments import ExperimentResult
    cfg = config()
    summ = ExperimentResult(cfg, [], {}).summary()
    assert len(summ) == 2 * 3
    assert all(c["count"] == 0 and np.isnan(c["mean"]) and np.isnan(c["se"]) for c in summ)


def test_independent_runs_have_their_own_seeds(terrain):
    cfg = config(trajectories={"nested": False})
    res = run(cfg, terrain=terrain, progress=False)
    seeds = [r[5] for r in res.rows]
    assert len(set(seeds)) == len(seeds)
    assert seeds[0] == trial_seed(cfg, res.rows[0][4], res.rows[0][2], res.rows[0][3])


def test_outputs_have_the_exact_csv_schema(terrain, tmp_path):
    cfg = config()
    res = run(cfg, terrain=terrain, progress=False)
    paths = write_outputs(res, tmp_path)
    header = paths["csv"].read_text().splitlines()[0]
    assert header == "figure,condition,level,n_trajectories,trial,seed,f"
    assert tuple(header.split(",")) == CSV_COLUMNS
    assert read_csv(paths["csv"]) == res.rows
    from dmirl.experiments import load_result
    back = load_result(tmp_path, "figt", config=cfg)
    assert back.rows == res.rows and back.baselines == res.baselines
    assert back.summary() == res.summary()
    md = paths["md"].read_text()
    assert "floor" in md and "roof" in md and "± " in md
    assert paths["png"].stat().st_size > 1000


def test_validation_of_run_arguments(terrain):
    with pytest.raises(ValueError, match="backend"):
        run(config(), terrain=terrain, backend="spark")
    with pytest.raises(ValueError, match="jobs"):
        run(config(), terrain=terrain, jobs=0)
    with pytest.raises(ValueError, match="train_reward"):
        ExperimentContext.from_arrays(Demonstrator(terrain.mdp), np.zeros(3),
                                      terrain.features("small"))


def test_procedural_terrain_names_load_a_seeded_terrain():
    from dmirl.experiments import load_terrain
    a = load_terrain("procedural:3:6x8", 0.9)
    assert (a.height, a.width, a.mdp.gamma) == (6, 8, 0.9)
    b = load_terrain.__wrapped__("procedural:3:6x8", 0.9)  # bypass the cache
    np.testing.assert_array_equal(a.cell_reward, b.cell_reward)
    res = run(config(), terrain=a, progress=False)
    assert len(res.rows) == config().n_runs
    with pytest.raises(ValueError, match="procedural:SEED"):
        load_terrain("procedural:x", 0.9)
