"""Gymnasium interop against the environments' own models, replays and hand computations."""

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import dmirl  # noqa: E402
from dmirl.integrations.gym import (  # noqa: E402
    LearnedRewardWrapper,
    collect,
    entering_rewards,
    mdp_from_gymnasium,
)

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")



def _latest(base):
    """The newest registered version of a toy-text env (Taxi-v3 became v4 in gymnasium 1.x)."""
    ids = sorted((k for k in gym.registry if k.split("-v")[0] == base),
                 key=lambda k: int(k.rsplit("-v", 1)[1]))
    return ids[-1]


TAXI, CLIFF = _latest("Taxi"), _latest("CliffWalking")
TOY = [("FrozenLake-v1", {"is_slippery": False}), ("FrozenLake-v1", {"is_slippery": True}),
       (TAXI, {}), (CLIFF, {})]
GAMMA = 0.9


def _make(name, kw):
    return gym.make(name, **kw)


def _model(env):
    """Dense T[a, s, s'], the terminal flags of entered states, from env.unwrapped.P."""
    P = env.unwrapped.P
    nS, nA = env.observation_space.n, env.action_space.n
    T = np.zeros((nA, nS, nS))
    terminal = np.zeros(nS, dtype=bool)
    for s in range(nS):
        for a in range(nA):
            for p, s2, _, done in P[s][a]:
                T[a, s, s2] += p
                terminal[s2] |= bool(done)
    return T, terminal


@pytest.mark.parametrize("name, kw", TOY)
def test_transitions_equal_the_environments_model(name, kw):
    env = _make(name, kw)
    mdp = mdp_from_gymnasium(env, gamma=GAMMA)
    T, terminal = _model(env)
    nS = T.shape[1]
    assert mdp.n_states == nS + 1 and mdp.n_actions == T.shape[0]
    live = ~terminal
    for a in range(mdp.n_actions):
        D = mdp.P[a].toarray()
        np.testing.assert_allclose(D[:nS][live, :nS], T[a][live], atol=1e-12)
        # terminal states and the end state move to the end state
        np.testing.assert_array_equal(D[:nS][terminal, nS], 1.0)
        assert D[nS, nS] == 1.0
    np.testing.assert_array_equal(mdp.features, np.vstack([np.eye(nS), np.zeros((1, nS))]))
    np.testing.assert_allclose(mdp.start[:nS], env.unwrapped.initial_state_distrib)
    assert mdp.is_deterministic == (name != "FrozenLake-v1" or not kw["is_slippery"])


def _value_iteration(env, R, gamma, iters=3000):
    """V(s) = R(s) + gamma max_a E[R(s') if s' ends the episode else V(s')]."""
    P = env.unwrapped.P
    nS, nA = env.observation_space.n, env.action_space.n
    _, terminal = _model(env)
    V = np.zeros(nS)
    for _ in range(iters):
        Q = np.zeros((nA, nS))
        for s in range(nS):
            for a in range(nA):
                Q[a, s] = sum(p * (R[s2] if done else V[s2]) for p, s2, _, done in P[s][a])
        V = np.where(terminal, R, R + gamma * Q.max(axis=0))
    return V, Q, terminal


@pytest.mark.parametrize("name, kw", TOY)
def test_solve_matches_value_iteration_on_the_env_model(name, kw):
    env = _make(name, kw)
    nS = env.observation_space.n
    R = np.random.default_rng(0).normal(size=nS)
    mdp = mdp_from_gymnasium(env, gamma=GAMMA)
    V, pol = dmirl.solve(mdp, np.append(R, 0.0))
    V_ref, Q_ref, terminal = _value_iteration(env, R, GAMMA, iters=250)
    np.testing.assert_allclose(V[:nS], V_ref, atol=1e-9 * np.abs(V_ref).max() + 1e-8)
    live = np.flatnonzero(~terminal)
    np.testing.assert_allclose(Q_ref[pol[live], live], Q_ref.max(axis=0)[live], atol=1e-8)


def test_frozenlake_env_reward_as_a_state_reward_gives_the_env_values():
    env = _make("FrozenLake-v1", {"is_slippery": True})
    P, nS, nA = env.unwrapped.P, 16, 4
    R = entering_rewards(env)
    assert R[15] == 1.0 and R.sum() == 1.0
    V, _ = dmirl.solve(mdp_from_gymnasium(env, gamma=GAMMA), np.append(R, 0.0))
    V_env = np.zeros(nS)  # the env's own Bellman equation, transition rewards, done -> 0
    for _ in range(3000):
        V_env = np.array([max(sum(p * (r + (0.0 if d else GAMMA * V_env[s2]))
                                  for p, s2, r, d in P[s][a]) for a in range(nA))
                          for s in range(nS)])
    _, terminal = _model(env)
    live = ~terminal
    np.testing.assert_allclose(V[:nS][live] - R[live], GAMMA * V_env[live], atol=1e-8)
    with pytest.raises(ValueError, match="not a state reward"):
        entering_rewards(_make(TAXI, {}))


def test_user_features_self_absorption_and_start():
    env = _make("FrozenLake-v1", {"is_slippery": False})
    Phi = np.random.default_rng(1).random((16, 3))
    mdp = mdp_from_gymnasium(env, Phi, gamma=0.5, terminal="self", start="uniform")
    assert mdp.n_states == 16 and mdp.n_features == 3
    np.testing.assert_array_equal(mdp.features, Phi)
    np.testing.assert_array_equal(mdp.next_state[:, 15], 15)  # the goal absorbs into itself
    np.testing.assert_allclose(mdp.start, 1 / 16)


def test_bad_environments_and_features_are_named():
    with pytest.raises(ValueError, match=r"CartPole-v1 exposes no discrete model: "
                                         r"env.unwrapped.P is missing"):
        mdp_from_gymnasium(gym.make("CartPole-v1"))
    env = _make("FrozenLake-v1", {})
    with pytest.raises(ValueError, match="features: has 5 rows, but FrozenLake-v1 has 16"):
        mdp_from_gymnasium(env, np.ones((5, 2)))
    with pytest.raises(ValueError, match="terminal: must be one of"):
        mdp_from_gymnasium(env, terminal="stop")
    with pytest.raises(ValueError, match="state 0 is entered with terminated=True and also"):
        mdp_from_gymnasium(_make(TAXI, {}), start="uniform")

    class BoxWithP(gym.Env):
        observation_space = gym.spaces.Box(0, 1, (2,))
        action_space = gym.spaces.Discrete(2)
        P = {0: {0: [(1.0, 0, 0, False)]}}

    with pytest.raises(ValueError, match="Box observation space"):
        mdp_from_gymnasium(BoxWithP())

    class Holes(gym.Env):
        observation_space = gym.spaces.Discrete(2)
        action_space = gym.spaces.Discrete(2)
        P = {0: {0: [(1.0, 1, 0, False)], 1: [(1.0, 0, 0, False)]}, 1: {0: [(1.0, 1, 0, False)]}}

    with pytest.raises(ValueError, match=r"P\[1\]: has no entry for action 1"):
        mdp_from_gymnasium(Holes())
    with pytest.raises(TypeError, match="expected a Gymnasium environment"):
        mdp_from_gymnasium(object())


def _rbf(obs):
    centres = np.array([[-0.5, 0.0], [0.5, 0.0], [0.0, 0.5]])
    x = np.asarray(obs)[[0, 2]]
    return np.exp(-((x - centres) ** 2).sum(axis=1) / 0.1)


def test_collect_psi_equals_hand_computation_and_replays():
    env = gym.make("CartPole-v1")
    eps = collect(env, "random", n=4, feature_fn=_rbf, gamma=GAMMA, rng=3)
    assert len(eps) == 4 and eps.psi.shape == (4, 3)
    for i in range(4):
        e = eps.episode(i)
        obs, acts = e["observations"], e["actions"]
        assert len(obs) == len(acts) + 1
        hand = sum(GAMMA ** t * _rbf(o) for t, o in enumerate(obs))
        np.testing.assert_allclose(eps.psi[i], hand, rtol=1e-12)
        ret = sum(GAMMA ** t * r for t, r in enumerate(e["rewards"]))
        assert eps.returns[i] == pytest.approx(ret)
        assert e["terminated"] != e["truncated"] or len(acts) == 500
    # the recorded observations are the env's: replay the actions from the same seed
    seeds = np.random.default_rng(3).integers(0, 2**31 - 1, size=5)
    twin = gym.make("CartPole-v1")
    o, _ = twin.reset(seed=int(seeds[0]))
    e = eps.episode(0)
    np.testing.assert_array_equal(o, e["observations"][0])
    for t, a in enumerate(e["actions"]):
        o, *_ = twin.step(int(a))
        np.testing.assert_array_equal(o, e["observations"][t + 1])
    again = collect(gym.make("CartPole-v1"), "random", n=4, feature_fn=_rbf, gamma=GAMMA, rng=3)
    np.testing.assert_array_equal(again.psi, eps.psi)


def test_collect_discrete_one_hot_matches_core_feature_sums():
    env = _make("FrozenLake-v1", {"is_slippery": True})
    eps = collect(env, "random", n=6, gamma=GAMMA, rng=0)
    traj = eps.to_trajectory_set(n_states=16)
    np.testing.assert_allclose(eps.psi, dmirl.discounted_feature_sums(traj, np.eye(16), GAMMA))
    assert np.all(eps.terminated | eps.truncated)


def test_collect_policies_callable_and_sb3_like():
    env = gym.make("CartPole-v1")

    class Model:  # duck-types stable_baselines3's BaseAlgorithm.predict
        def __init__(self):
            self.calls = []

        def predict(self, obs, deterministic=True):
            self.calls.append(deterministic)
            return np.array(int(obs[2] > 0)), None

    model = Model()
    eps = collect(env, model, n=2, feature_fn=_rbf, rng=0, max_steps=20)
    obs = eps.observations
    mask = np.ones(len(obs), dtype=bool)
    mask[eps.offsets[1:] - 1] = False  # observations that were acted on
    np.testing.assert_array_equal(eps.actions, (obs[mask][:, 2] > 0).astype(int))
    assert model.calls and all(model.calls)
    left = collect(env, lambda o: 0, n=1, feature_fn=_rbf, rng=0, max_steps=5)
    assert np.all(left.actions == 0) and left.lengths[0] <= 6


def test_collect_bad_inputs():
    env = gym.make("CartPole-v1")
    with pytest.raises(ValueError, match="feature_fn: required for the Box observation"):
        collect(env, n=1)
    with pytest.raises(ValueError, match="feature_fn: must return a 1-D array"):
        collect(env, n=1, feature_fn=lambda o: 1.0)
    with pytest.raises(ValueError, match="feature_fn: returned non-finite values at step 0 of episode 0"):
        collect(env, n=1, feature_fn=lambda o: np.array([np.nan, 1.0]))
    flip = iter(range(10_000))
    with pytest.raises(ValueError, match="feature_fn: returned 2 features at step 1 of episode 0, but 1 before"):
        collect(env, n=1, feature_fn=lambda o: np.ones(1 + next(flip) % 2))
    with pytest.raises(ValueError, match="policy: returned"):
        collect(env, lambda o: [0, 1], n=1, feature_fn=_rbf)
    with pytest.raises(TypeError, match="policy: expected 'random', a callable"):
        collect(env, 3, n=1, feature_fn=_rbf)
    with pytest.raises(ValueError, match=f"max_steps: {CLIFF} has no time limit"):
        collect(gym.make(CLIFF), n=1)
    with pytest.raises(ValueError, match="n: must be a positive integer"):
        collect(env, n=0, feature_fn=_rbf)


def test_wrapper_reward_is_learned_and_the_rest_intact():
    coef = np.array([1.5, -2.0, 0.25])
    est = dmirl.DMIRL().fit(np.eye(3), coef)  # a fitted estimator with coef_ == coef
    np.testing.assert_allclose(est.coef_, coef)
    wrapped = LearnedRewardWrapper(gym.make("CartPole-v1"), _rbf, est)
    twin = gym.make("CartPole-v1")
    o1, i1 = wrapped.reset(seed=11)
    o2, i2 = twin.reset(seed=11)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = int(rng.integers(2))
        o1, r1, te1, tr1, info1 = wrapped.step(a)
        o2, r2, te2, tr2, info2 = twin.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == pytest.approx(float(_rbf(o2) @ coef), rel=1e-12)  # the post-step obs
        assert (te1, tr1) == (te2, tr2)
        assert info1["original_reward"] == r2
        assert {k: v for k, v in info1.items() if k != "original_reward"} == info2
        if te1 or tr1:
            break
    assert te1 or tr1


def test_wrapper_bad_estimators_and_features():
    env = gym.make("CartPole-v1")
    with pytest.raises(ValueError, match="estimator: is not fitted"):
        LearnedRewardWrapper(env, _rbf, dmirl.DMIRL())
    w = LearnedRewardWrapper(env, _rbf, np.ones(4))
    with pytest.raises(ValueError, match="returns 3 features, but the estimator has 4"):
        w.reset(seed=0)
    with pytest.raises(TypeError, match="feature_fn: expected a callable"):
        LearnedRewardWrapper(env, "rbf", np.ones(3))


def test_readme_snippet_runs():
    import pathlib
    import re

    readme = (pathlib.Path(__file__).parents[2] / "README.md").read_text()
    section = readme.split("## Gymnasium environments", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    ns = {}
    exec(compile(code, "README.md", "exec"), ns)
    np.testing.assert_allclose(ns["est"].coef_, [0.2, 1.0, 0.2], atol=1e-8)
    obs, _ = ns["train_env"].reset(seed=0)
    obs, r, *_ = ns["train_env"].step(0)
    assert r == pytest.approx(float(ns["phi"](obs) @ ns["est"].coef_))


def test_cartpole_example_runs(capsys):
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).parents[2] / "examples" / "gym_cartpole.py"
    spec = importlib.util.spec_from_file_location("gym_cartpole", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(["--episodes", "30", "--model-episodes", "60", "--eval-episodes", "3"])
    out = capsys.readouterr().out
    assert "planned on the learned reward" in out and "cos(w_hat, w_true)" in out


def test_record_keeps_one_frame_per_observation_and_the_same_episodes_as_collect():
    pytest.importorskip("pygame")
    from dmirl.integrations.gym import record

    env = gym.make("FrozenLake-v1", render_mode="rgb_array")
    eps, frames = record(env, "random", 3, rng=4)
    plain = collect(gym.make("FrozenLake-v1"), "random", 3, rng=4)
    np.testing.assert_array_equal(eps.observations, plain.observations)
    np.testing.assert_allclose(eps.psi, plain.psi)
    assert [len(f) for f in frames] == list(eps.lengths)
    for f in frames:
        assert f.dtype == np.uint8 and f.shape[1:] == (256, 256, 3)
    # the first frame is the env's own drawing after the seeded reset
    np.testing.assert_array_equal(frames[0][0], _first_frame(4))
    with pytest.raises(ValueError, match="rendered nothing"):
        record(gym.make("FrozenLake-v1"), "random", 1, rng=0)


def _first_frame(seed):
    env = gym.make("FrozenLake-v1", render_mode="rgb_array")
    rng = np.random.default_rng(seed)
    env.reset(seed=int(rng.integers(0, 2**31 - 1, size=4)[0]))
    return env.render()
