"""DM-IRL on a continuous-observation Gymnasium task (CartPole-v1), end to end.

A synthetic judge scores random episodes by a hidden reward that is linear in
radial-basis features of the observation (with multiplicative noise:
docs/design.md, "Scores and noise"); DM-IRL learns the weights from the scores
and the episodes' psi alone; then a policy is planned on the learned reward and
another on the true reward, with the same short model-based tabular method (a
discretisation of the observations, a transition model counted from random
play, dmirl.solve), and both are run in the real environment. Numbers are
quoted in docs/gym.md.

    python examples/gym_cartpole.py [--seed 0] [--episodes 60] [--eta 0.5]

Needs the ``gym`` extra (pip install 'dmirl[gym]').
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import scipy.sparse as sp

import dmirl
from dmirl.integrations.gym import LearnedRewardWrapper, collect

GAMMA = 0.95
# RBF centres over (pole angle, pole angular velocity): a 3 x 3 grid
CENTRES = np.array([(a, b) for a in (-0.12, 0.0, 0.12) for b in (-1.0, 0.0, 1.0)])
WIDTHS = np.array([0.08, 0.8])


def rbf(obs) -> np.ndarray:
    """phi(obs): (9,) Gaussian bumps on (theta, theta_dot)."""
    z = (np.asarray(obs, dtype=float)[[2, 3]] - CENTRES) / WIDTHS
    return np.exp(-0.5 * (z ** 2).sum(axis=1))


# hidden reward: highest for an upright, still pole
W_TRUE = np.exp(-0.5 * ((CENTRES / np.array([0.12, 1.0])) ** 2).sum(axis=1))

# discretisation for planning: x, x_dot, theta, theta_dot
EDGES = [np.linspace(-1.5, 1.5, 3)[1:-1], np.array([-0.5, 0.5]),
         np.linspace(-0.21, 0.21, 9)[1:-1], np.linspace(-2.0, 2.0, 9)[1:-1]]
SHAPE = tuple(len(e) + 1 for e in EDGES)
N_BINS = int(np.prod(SHAPE))


def bin_of(obs) -> int:
    idx = [int(np.searchsorted(e, o)) for e, o in zip(EDGES, np.asarray(obs)[:4])]
    return int(np.ravel_multi_index(idx, SHAPE))


def planning_mdp(eps) -> dmirl.TabularMDP:
    """Counted transition model over the bins plus an end state; Phi = mean phi per bin."""
    S = N_BINS + 1
    bins = np.array([bin_of(o) for o in eps.observations])
    counts = np.zeros((2, S, S))
    for i in range(len(eps)):
        a0, a1 = eps.offsets[i], eps.offsets[i + 1]
        b = bins[a0:a1]
        acts = eps.episode(i)["actions"]
        nxt = b[1:].copy()
        if eps.terminated[i]:
            nxt[-1] = N_BINS  # the pole fell: the episode ends
        np.add.at(counts, (acts, b[:-1], nxt), 1.0)
    counts[:, N_BINS, N_BINS] = 1.0
    seen = counts.sum(axis=2) > 0
    for a in range(2):  # unseen (bin, action): stay (no evidence either way)
        counts[a][~seen[a], np.flatnonzero(~seen[a])] = 1.0
    P = [sp.csr_matrix(c / c.sum(axis=1, keepdims=True)) for c in counts]
    Phi = np.zeros((S, len(CENTRES)))
    np.add.at(Phi, bins, eps.features)
    n = np.bincount(bins, minlength=S)[:, None]
    Phi = np.where(n > 0, Phi / np.maximum(n, 1), 0.0)
    return dmirl.TabularMDP(P, Phi, GAMMA)


def evaluate(env, policy, n, rng):
    eps = collect(env, policy, n=n, feature_fn=rbf, gamma=GAMMA, rng=rng)
    true_return = eps.psi @ W_TRUE
    return float(np.mean(eps.lengths - 1)), float(true_return.mean())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=60, help="scored episodes")
    ap.add_argument("--eta", type=float, default=0.5,
                    help="judge noise level (docs/design.md, 'Scores and noise')")
    ap.add_argument("--model-episodes", type=int, default=400,
                    help="random episodes counted into the planning model")
    ap.add_argument("--eval-episodes", type=int, default=50)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    env = gym.make("CartPole-v1")

    # 1. episodes -> 2. scores (a synthetic judge with a hidden linear reward)
    eps = collect(env, "random", n=args.episodes, feature_fn=rbf, gamma=GAMMA, rng=rng)
    v_true = eps.psi @ W_TRUE
    scores = dmirl.multiplicative_noise(v_true, args.eta, rng=rng) if args.eta else v_true
    # 3. learned reward
    est = dmirl.DMIRL(method="l2").fit(eps.psi, scores)
    cos = float(est.coef_ @ W_TRUE / np.linalg.norm(est.coef_) / np.linalg.norm(W_TRUE))
    # the features overlap, so compare the rewards themselves on the observations seen
    corr = float(np.corrcoef(eps.features @ est.coef_, eps.features @ W_TRUE)[0, 1])
    print(f"{args.episodes} scored episodes, eta = {args.eta}: cos(w_hat, w_true) = {cos:.3f}, "
          f"corr(R_hat, R_true) over the observations = {corr:.3f}")

    # 4. plan on the learned and on the true reward, same model, same method
    model = planning_mdp(collect(env, "random", n=args.model_episodes, feature_fn=rbf,
                                 gamma=GAMMA, rng=rng))
    _, pol_true = dmirl.solve(model, model.features @ W_TRUE)
    _, pol_hat = dmirl.solve(model, model.features @ est.coef_)
    agree = float(np.mean(pol_true[:N_BINS] == pol_hat[:N_BINS]))
    print(f"planning model: {N_BINS} bins + end state; policies agree on {agree:.0%} of bins")

    rows = [("random", "random"), ("planned on the true reward", lambda o: pol_true[bin_of(o)]),
            ("planned on the learned reward", lambda o: pol_hat[bin_of(o)])]
    print(f"\n{'policy':32s} {'steps (env reward)':>18s} {'true discounted return':>23s}")
    for name, pol in rows:
        steps, ret = evaluate(env, pol, args.eval_episodes, rng)
        print(f"{name:32s} {steps:18.1f} {ret:23.3f}")

    # 5. the wrapped environment: train any agent (e.g. SB3) on the learned reward
    wrapped = LearnedRewardWrapper(env, rbf, est)
    obs, _ = wrapped.reset(seed=args.seed)
    obs, r, term, trunc, info = wrapped.step(int(pol_hat[bin_of(obs)]))
    print(f"\nwrapped step: learned reward {r:.3f}, original reward {info['original_reward']}")


if __name__ == "__main__":
    main()
