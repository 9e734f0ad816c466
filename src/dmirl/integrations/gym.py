"""Gymnasium interop: environments in, a learned-reward wrapper out.

Needs the ``gym`` extra (``pip install 'dmirl[gym]'``); the core never imports
this module.

* :func:`mdp_from_gymnasium` (also ``dmirl.TabularMDP.from_gymnasium``) -- the
  model of a toy-text environment (``env.unwrapped.P``: FrozenLake,
  slippery or not, Taxi, CliffWalking) as a :class:`dmirl.TabularMDP`.
* :func:`collect` -- run episodes of *any* environment (discrete or
  continuous observations) with a policy and return an
  :class:`~dmirl.integrations.episodes.EpisodeSet` with per-step observations
  and ``psi``: score them, fit ``dmirl.DMIRL`` on ``psi``.
* :func:`record` -- :func:`collect` that also keeps every observation's
  rendered frame (``render_mode="rgb_array"``), to show the episodes to people.
* :class:`LearnedRewardWrapper` -- replace the environment's reward by the
  learned ``feature_fn(obs) @ coef_`` and train any agent (e.g. SB3) on it.

How a Gymnasium model maps to dmirl's
-------------------------------------
Gymnasium's ``P[s][a]`` lists ``(prob, next_state, reward, terminated)``;
dmirl's MDP has transitions and state features only (rewards are learned or
given separately as a state reward ``R(s)`` counted in every state occupied,
the first included; docs/design.md, "Conventions"). Termination becomes absorption: a state entered
with ``terminated=True`` is *terminal*; with ``terminal="sink"`` (default)
every terminal state moves, under every action, to one extra absorbing *end*
state (index ``n`` = the env's number of states, zero features), so a
terminal state is counted once -- exactly as an episode that ends there --
and nothing accrues afterwards. ``terminal="self"`` makes terminal states
absorb into themselves instead (no extra state; their features then accrue
forever). The environment's own transitions *out of* terminal states (which
an episode never takes) are ignored. A state entered both with
``terminated=True`` and ``False`` (from a non-terminal state) cannot be
modelled this way and raises. Time limits (``truncated``) are not dynamics:
the MDP is the infinite-horizon discounted one. The env's rewards are not part
of the MDP; :func:`entering_rewards` turns them into a state reward when they
depend on the entered state only (FrozenLake).
"""

from __future__ import annotations

import numbers

import numpy as np
import scipy.sparse as sp

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("dmirl.integrations.gym needs gymnasium: pip install 'dmirl[gym]'"
                      ) from exc

from .._validation import as_float_array, check_gamma, check_rng
from ..mdp import TabularMDP
from .episodes import EpisodeSet, features_of

__all__ = [
    "LearnedRewardWrapper",
    "collect",
    "entering_rewards",
    "mdp_from_gymnasium",
    "one_hot_features",
    "record",
    "terminal_states",
]

_TERMINAL = ("sink", "self")


def _env_name(env) -> str:
    spec = getattr(env, "spec", None)
    return getattr(spec, "id", None) or type(getattr(env, "unwrapped", env)).__name__


def _discrete_n(space, what: str, env) -> int:
    if not isinstance(space, spaces.Discrete):
        raise ValueError(f"env: {_env_name(env)} has a {type(space).__name__} {what} "
                         f"space ({space}); a tabular model needs Discrete states and actions")
    if int(space.start) != 0:
        raise ValueError(f"env: {_env_name(env)}'s {what} space starts at {space.start}; "
                         "dmirl numbers states and actions from 0")
    return int(space.n)


def _read_model(env):
    """(nS, nA, rows, cols, acts, probs, rewards, terminated) from ``env.unwrapped.P``."""
    if not hasattr(env, "unwrapped") and not hasattr(env, "P"):
        raise TypeError(f"env: expected a Gymnasium environment, got {type(env).__name__}")
    u = getattr(env, "unwrapped", env)
    P = getattr(u, "P", None)
    if P is None:
        raise ValueError(
            f"env: {_env_name(env)} exposes no discrete model: env.unwrapped.P is missing "
            "(the toy-text dict P[s][a] = [(prob, next_state, reward, terminated), ...]); "
            "use dmirl.integrations.gym.collect for model-free environments")
    nS = _discrete_n(getattr(u, "observation_space", None) or env.observation_space,
                     "observation", env)
    nA = _discrete_n(getattr(u, "action_space", None) or env.action_space, "action", env)
    src, dst, act, prob, rew, term = [], [], [], [], [], []
    for s in range(nS):
        try:
            Ps = P[s]
        except (KeyError, IndexError, TypeError):
            raise ValueError(f"env.unwrapped.P: has no entry for state {s} "
                             f"(expected states 0..{nS - 1})") from None
        for a in range(nA):
            try:
                outs = Ps[a]
            except (KeyError, IndexError, TypeError):
                raise ValueError(f"env.unwrapped.P[{s}]: has no entry for action {a} "
                                 f"(expected actions 0..{nA - 1})") from None
            if len(outs) == 0:
                raise ValueError(f"env.unwrapped.P[{s}][{a}]: lists no outcomes")
            for out in outs:
                try:
                    p, s2, r, t = out
                except (TypeError, ValueError):
                    raise ValueError(f"env.unwrapped.P[{s}][{a}]: expected (prob, next_state, "
                                     f"reward, terminated) tuples, got {out!r}") from None
                src.append(s)
                act.append(a)
                dst.append(int(s2))
                prob.append(float(p))
                rew.append(float(r))
                term.append(bool(t))
    arr = [np.asarray(x) for x in (src, dst, act, prob, rew, term)]
    if arr[1].min() < 0 or arr[1].max() >= nS:
        raise ValueError(f"env.unwrapped.P: a next state lies outside 0..{nS - 1}")
    return (nS, nA, *arr)


def _reachable(nS, src, dst, live, d):
    """States reachable from the support of ``d`` along live (non-terminal-source) moves."""
    A = sp.csr_matrix((np.ones(int(live.sum())), (src[live], dst[live])), shape=(nS, nS))
    seen = d > 0
    frontier = seen.copy()
    while frontier.any():
        nxt = (A.T @ frontier.astype(np.float64)) > 0
        frontier = nxt & ~seen
        seen |= nxt
    return seen


def _terminal_mask(nS, src, dst, term, d):
    is_term = np.zeros(nS, dtype=bool)
    is_term[dst[term]] = True
    # entering a terminal state without termination, from a live state an episode
    # can reach (the env's rows of unreachable states, e.g. Taxi's after delivery,
    # are never stepped from)
    reach = _reachable(nS, src, dst, ~is_term[src], d)
    bad = ~term & is_term[dst] & ~is_term[src] & reach[src]
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"env.unwrapped.P: state {int(dst[j])} is entered with terminated=True and also "
            f"with terminated=False (from state {int(src[j])}, reachable from the start "
            "distribution); dmirl's model needs termination to be a property of the "
            "entered state")
    return is_term


def terminal_states(env) -> np.ndarray:
    """Indices of the states an episode of ``env`` ends in (entered with ``terminated``)."""
    nS, _, src, dst, _, _, _, term = _read_model(env)
    return np.flatnonzero(_terminal_mask(nS, src, dst, term, _start(env, None, nS)))


def entering_rewards(env) -> np.ndarray:
    """The env's reward as a state reward ``R(s')`` received on entering ``s'``: (nS,).

    Gymnasium's return ``sum_t gamma^t r_{t+1}`` then equals
    ``(V(s_0) - R(s_0)) / gamma`` with dmirl's value ``V = sum_t gamma^t R(s_t)``
    on the ``terminal="sink"`` MDP, so both have the same optimal policies.
    States never entered get 0.

    Raises
    ------
    ValueError
        When the reward depends on more than the entered state (Taxi's
        illegal pick-ups, CliffWalking's cliff, which returns to the start).
    """
    nS, _, src, dst, _, prob, rew, term = _read_model(env)
    is_term = _terminal_mask(nS, src, dst, term, _start(env, None, nS))
    live = ~is_term[src] & (prob > 0)
    R = np.zeros(nS)
    seen = np.zeros(nS, dtype=bool)
    for s2, r, s in zip(dst[live], rew[live], src[live]):
        if seen[s2] and R[s2] != r:
            raise ValueError(f"env: {_env_name(env)}'s reward on entering state {s2} is "
                             f"not unique ({R[s2]:g} and {r:g}, the latter from state {s}); "
                             "it is not a state reward")
        R[s2], seen[s2] = r, True
    return R


def one_hot_features(n: int) -> np.ndarray:
    """``(n, n)`` identity: one feature per state (the default of :func:`mdp_from_gymnasium`)."""
    return np.eye(int(n))


def mdp_from_gymnasium(env, features=None, gamma: float = 0.99, start=None,
                       terminal: str = "sink") -> TabularMDP:
    """The model of a discrete Gymnasium environment as a :class:`dmirl.TabularMDP`.

    Parameters
    ----------
    env : gymnasium.Env
        An environment exposing ``env.unwrapped.P`` with Discrete observation
        and action spaces (FrozenLake, Taxi, CliffWalking).
    features : (nS, k) array, optional
        ``phi(s)`` of the env's states; one-hot (``k = nS``) by default. With
        ``terminal="sink"`` a zero row is appended for the end state.
    gamma : float in [0, 1)
    start : (nS,) array, "env" or "uniform", optional
        Start distribution. Default (None or "env"): the env's
        ``initial_state_distrib`` when it has one, else uniform over its states.
    terminal : {"sink", "self"}
        How terminal states absorb (module docstring).

    Returns
    -------
    TabularMDP
        Over ``nS + 1`` states with ``terminal="sink"`` (the last is the end
        state), ``nS`` otherwise; deterministic (``next_state``) when every
        (s, a) has a single outcome, stochastic (``P[a]``) otherwise.

    Raises
    ------
    ValueError
        When the env has no discrete model (naming what is missing), or the
        features or start distribution do not fit it.
    """
    if terminal not in _TERMINAL:
        raise ValueError(f"terminal: must be one of {_TERMINAL}, got {terminal!r}")
    g = check_gamma(gamma)
    nS, nA, src, dst, act, prob, _, term = _read_model(env)
    d = _start(env, start, nS)
    is_term = _terminal_mask(nS, src, dst, term, d)
    sink = terminal == "sink"
    S = nS + 1 if sink else nS
    keep = ~is_term[src]
    src, dst, act, prob = src[keep], dst[keep], act[keep], prob[keep]
    # terminal rows (and the sink's) absorb, under every action
    absorb_from = np.flatnonzero(is_term)
    absorb_to = np.full(absorb_from.size, nS) if sink else absorb_from
    if sink:
        absorb_from = np.append(absorb_from, nS)
        absorb_to = np.append(absorb_to, nS)
    mats = []
    for a in range(nA):
        m = act == a
        rows = np.concatenate([src[m], absorb_from])
        cols = np.concatenate([dst[m], absorb_to])
        vals = np.concatenate([prob[m], np.ones(absorb_from.size)])
        Pa = sp.csr_matrix((vals, (rows, cols)), shape=(S, S))
        Pa.sum_duplicates()
        Pa.eliminate_zeros()
        mats.append(Pa)
    if features is None:
        Phi = one_hot_features(nS)
    else:
        Phi = as_float_array(features, "features", ndim=2)
        if Phi.shape[0] != nS:
            raise ValueError(f"features: has {Phi.shape[0]} rows, but {_env_name(env)} has "
                             f"{nS} states")
    if sink:
        Phi = np.vstack([Phi, np.zeros((1, Phi.shape[1]))])
    if sink:
        d = np.append(d, 0.0)
    if all(np.all(Pa.data == 1.0) and np.all(np.diff(Pa.indptr) == 1) for Pa in mats):
        nxt = np.stack([Pa.indices for Pa in mats]).astype(np.int64)
        return TabularMDP(nxt, Phi, g, d)
    return TabularMDP(mats, Phi, g, d)


def _start(env, start, nS):
    if start is None or (isinstance(start, str) and start == "env"):
        d = getattr(getattr(env, "unwrapped", env), "initial_state_distrib", None)
        if d is not None:
            d = np.asarray(d, dtype=np.float64).ravel()
            if d.shape == (nS,) and np.all(d >= 0) and abs(d.sum() - 1.0) < 1e-9:
                return d
        return np.full(nS, 1.0 / nS)
    if isinstance(start, str):
        if start != "uniform":
            raise ValueError(f"start: must be an (nS,) array, 'env' or 'uniform', got "
                             f"{start!r}")
        return np.full(nS, 1.0 / nS)
    d = as_float_array(start, "start", shape=(nS,))
    if np.any(d < 0) or abs(d.sum() - 1.0) > 1e-9:
        raise ValueError("start: must be a probability distribution over the env's "
                         f"{nS} states")
    return d


# ---------------------------------------------------------------------------
# episodes


def _as_policy(policy, env, deterministic):
    if isinstance(policy, str):
        if policy != "random":
            raise ValueError(f"policy: the only named policy is 'random', got {policy!r}")
        return lambda obs: env.action_space.sample()
    predict = getattr(policy, "predict", None)
    if callable(predict):  # a Stable-Baselines3 model (duck-typed: no SB3 import)
        def act(obs):
            out = predict(obs, deterministic=deterministic)
            return out[0] if isinstance(out, tuple) else out
        return act
    if callable(policy):
        return policy
    raise TypeError(f"policy: expected 'random', a callable obs -> action or a model with "
                    f".predict(obs), got {type(policy).__name__}")


def _as_action(a, space):
    if isinstance(space, spaces.Discrete):
        arr = np.asarray(a)
        if arr.size != 1 or not (np.issubdtype(arr.dtype, np.integer) or
                                 (np.issubdtype(arr.dtype, np.floating)
                                  and float(arr.ravel()[0]).is_integer())):
            raise ValueError(f"policy: returned {a!r} for a {space} action space "
                             "(expected one integer)")
        return int(arr.ravel()[0])
    return np.asarray(a)


def _default_feature_fn(env):
    space = env.observation_space
    if isinstance(space, spaces.Discrete):
        n, s0 = int(space.n), int(space.start)
        eye = np.eye(n)
        return lambda obs: eye[int(obs) - s0]
    raise ValueError(f"feature_fn: required for the {type(space).__name__} observation space "
                     f"of {_env_name(env)} (one-hot features are the default only for "
                     "Discrete observations)")


def collect(env, policy="random", n: int = 10, feature_fn=None, gamma: float = 0.99,
            rng=None, max_steps: int | None = None, deterministic: bool = True) -> EpisodeSet:
    """Run n episodes of any Gymnasium environment and record them with ``psi``.

    Parameters
    ----------
    env : gymnasium.Env
        Discrete or continuous observations (not Dict/Tuple spaces).
    policy : "random", callable or model with ``predict``
        ``"random"`` samples ``env.action_space``; a callable maps an
        observation to an action; an object with ``predict(obs,
        deterministic=...)`` returning ``(action, state)`` -- a
        Stable-Baselines3 model -- is used through it (duck-typed).
    n : int
        Number of episodes.
    feature_fn : callable, optional
        ``feature_fn(obs) -> (k,)``; default one-hot for Discrete observations.
    gamma : float in [0, 1]
        Discount of ``psi`` and of the recorded returns.
    rng : Generator, int or None
        Seeds every ``env.reset`` and the action space's sampler.
    max_steps : int, optional
        Cap on steps per episode (episodes stopped by it have ``terminated``
        and ``truncated`` both False). Required when the env has no time limit.
    deterministic : bool
        Passed to ``predict``.

    Returns
    -------
    EpisodeSet
        Observations (reset and after every step), actions, rewards, how each
        episode ended, ``features`` (N, k) and ``psi`` (n, k).
    """
    if not (hasattr(env, "reset") and hasattr(env, "step")):
        raise TypeError(f"env: expected a Gymnasium environment, got {type(env).__name__}")
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise ValueError(f"n: must be a positive integer, got {n!r}")
    if max_steps is not None and (isinstance(max_steps, bool) or
                                  not isinstance(max_steps, numbers.Integral) or max_steps < 1):
        raise ValueError(f"max_steps: must be a positive integer, got {max_steps!r}")
    spec = getattr(env, "spec", None)
    if max_steps is None and getattr(spec, "max_episode_steps", None) is None:
        raise ValueError(f"max_steps: {_env_name(env)} has no time limit; pass max_steps")
    if isinstance(env.observation_space, (spaces.Dict, spaces.Tuple)):
        raise ValueError(f"env: {type(env.observation_space).__name__} observation spaces "
                         "are not supported (flatten them with gymnasium.wrappers."
                         "FlattenObservation)")
    g = check_gamma(gamma, allow_one=True)
    rng = check_rng(rng)
    fn = _default_feature_fn(env) if feature_fn is None else feature_fn
    if not callable(fn):
        raise TypeError(f"feature_fn: expected a callable obs -> (k,) array, got "
                        f"{type(fn).__name__}")
    pol = _as_policy(policy, env, deterministic)
    seeds = rng.integers(0, 2**31 - 1, size=n + 1)
    env.action_space.seed(int(seeds[-1]))
    all_obs, all_acts, all_rews, lengths, terms, truncs, feats = [], [], [], [], [], [], []
    for i in range(n):
        obs, _ = env.reset(seed=int(seeds[i]))
        ep_obs, t = [obs], 0
        terminated = truncated = False
        while not (terminated or truncated) and (max_steps is None or t < max_steps):
            a = _as_action(pol(obs), env.action_space)
            obs, r, terminated, truncated, _ = env.step(a)
            ep_obs.append(obs)
            all_acts.append(a)
            all_rews.append(float(r))
            t += 1
        all_obs.extend(ep_obs)
        feats.append(features_of(fn, ep_obs, f" of episode {i}"))
        if feats[-1].shape[1] != feats[0].shape[1]:
            raise ValueError(f"feature_fn: returned {feats[-1].shape[1]} features in episode "
                             f"{i}, but {feats[0].shape[1]} in episode 0")
        lengths.append(len(ep_obs))
        terms.append(bool(terminated))
        truncs.append(bool(truncated))
    F = np.concatenate(feats)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    obs_arr = np.asarray(all_obs)
    acts = np.asarray(all_acts) if all_acts else None
    return EpisodeSet(obs_arr, offsets, F, g, acts,
                      np.asarray(all_rews, dtype=np.float64) if all_acts else None,
                      np.asarray(terms), np.asarray(truncs))


class _FrameRecorder(gymnasium.Wrapper):
    """Keeps ``env.render()`` after every reset and step (one frame per observation)."""

    def __init__(self, env):
        super().__init__(env)
        self.frames = []

    def _grab(self):
        frame = self.env.render()
        if frame is None:
            raise ValueError(f"env: {_env_name(self.env)} rendered nothing; make it with "
                             "render_mode='rgb_array'")
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] not in (3, 4):
            raise ValueError(f"env: render() returned shape {frame.shape}, expected an "
                             "(H, W, 3) RGB frame (render_mode='rgb_array')")
        self.frames.append(np.ascontiguousarray(frame[..., :3], dtype=np.uint8))

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        self._grab()
        return out

    def step(self, action):
        out = self.env.step(action)
        self._grab()
        return out


def record(env, policy="random", n: int = 10, feature_fn=None, gamma: float = 0.99,
           rng=None, max_steps: int | None = None, deterministic: bool = True):
    """:func:`collect` n episodes and keep the frame of every observation.

    Parameters
    ----------
    env : gymnasium.Env
        Made with ``render_mode="rgb_array"``.
    policy, n, feature_fn, gamma, rng, max_steps, deterministic
        As for :func:`collect` (the same seeds give the same episodes).

    Returns
    -------
    episodes : EpisodeSet
    frames : list of r (T_i + 1, H, W, 3) uint8 arrays
        Episode i's frames, one per observation (the reset one first).
    """
    rec = _FrameRecorder(env)
    episodes = collect(rec, policy, n, feature_fn, gamma, rng, max_steps, deterministic)
    frames = np.stack(rec.frames) if rec.frames else np.zeros((0, 1, 1, 3), np.uint8)
    if len(frames) != len(episodes.observations):
        raise ValueError(f"env: {len(frames)} frames for {len(episodes.observations)} "
                         "observations")
    off = episodes.offsets
    return episodes, [frames[off[i]:off[i + 1]] for i in range(len(episodes))]


# ---------------------------------------------------------------------------
# the learned reward, back into the environment


def _coef_of(estimator) -> np.ndarray:
    coef = getattr(estimator, "coef_", None)
    if coef is None:
        if hasattr(estimator, "fit"):
            raise ValueError("estimator: is not fitted (no coef_); call fit(psi, scores) first")
        coef = estimator
    w = as_float_array(coef, "estimator.coef_", ndim=1)
    if w.size == 0:
        raise ValueError("estimator.coef_: is empty")
    return w


class LearnedRewardWrapper(gymnasium.Wrapper):
    """Replace an environment's reward by a learned one, ``feature_fn(obs) @ coef_``.

    ``step`` returns the reward of the *post-step* observation, ``R(o_{t+1})``:
    the agent's return ``sum_t gamma^t R(o_{t+1})`` is then dmirl's value
    ``sum_t gamma^t R(o_t)`` minus ``R(o_0)`` (fixed before any action), over
    gamma, so the optimal policies are DM-IRL's; and a terminal state's reward
    is received (with the pre-step observation, entering a rewarding terminal
    state would never pay). The original reward is passed in
    ``info["original_reward"]``; ``terminated``, ``truncated`` and the rest of
    ``info`` are the environment's.

    Parameters
    ----------
    env : gymnasium.Env
    feature_fn : callable
        ``feature_fn(obs) -> (k,)``, as used to fit the estimator.
    estimator : fitted DMIRL (or anything with ``coef_``), or a (k,) array
        The learned weights ``w_hat``.
    """

    def __init__(self, env, feature_fn, estimator):
        super().__init__(env)
        if not callable(feature_fn):
            raise TypeError(f"feature_fn: expected a callable obs -> (k,) array, got "
                            f"{type(feature_fn).__name__}")
        self.feature_fn = feature_fn
        self.coef_ = _coef_of(estimator)
        self.coef_.setflags(write=False)

    def learned_reward(self, obs) -> float:
        """``feature_fn(obs) @ coef_``, with the feature vector checked."""
        phi = features_of(self.feature_fn, [obs])[0]
        if phi.size != self.coef_.size:
            raise ValueError(f"feature_fn: returns {phi.size} features, but the estimator "
                             f"has {self.coef_.size} weights")
        return float(phi @ self.coef_)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.learned_reward(obs)  # fail at reset, not mid-episode, on a bad feature_fn
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        info["original_reward"] = reward
        return obs, self.learned_reward(obs), terminated, truncated, info
