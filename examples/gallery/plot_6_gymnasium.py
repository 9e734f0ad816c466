"""
Gymnasium episodes to a learned-reward environment
==================================================

Any Gymnasium environment works: episodes are collected with a feature map of your
own (here Gaussian bumps on CartPole's pole angle and angular velocity), a judge
scores each episode (here a synthetic one, by a hidden reward linear in those
features, with multiplicative noise), DM-IRL learns the weights from the episodes'
discounted feature sums ``psi`` and the scores alone, and
:class:`~dmirl.integrations.gym.LearnedRewardWrapper` gives back the environment
with the learned reward, ready for any RL library (docs/gym.md). Needs the ``gym``
extra.
"""

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np

import dmirl
from dmirl.integrations.gym import LearnedRewardWrapper, collect

GAMMA = 0.95
CENTRES = np.array([(a, b) for a in (-0.12, 0.0, 0.12) for b in (-1.0, 0.0, 1.0)])
WIDTHS = np.array([0.08, 0.8])


def phi(obs):
    """(9,) Gaussian bumps on (pole angle, pole angular velocity)."""
    z = (np.asarray(obs, dtype=float)[[2, 3]] - CENTRES) / WIDTHS
    return np.exp(-0.5 * (z**2).sum(axis=1))


# the judge's hidden reward: highest for an upright, still pole
w_true = np.array([0.1, 0.3, 0.1, 0.4, 1.0, 0.4, 0.1, 0.3, 0.1])

env = gym.make("CartPole-v1")
episodes = collect(env, "random", n=60, feature_fn=phi, gamma=GAMMA, rng=0)
print(len(episodes), "episodes, psi:", episodes.psi.shape)

# %%
# Scores, a fit, a wrapped environment
# ------------------------------------

rng = np.random.default_rng(1)
true_scores = episodes.psi @ w_true
scores = dmirl.multiplicative_noise(true_scores, 0.5, rng)
est = dmirl.DMIRL(method="l2").fit(episodes.psi, scores)
print("learned weights:", est.coef_.round(2))

train_env = LearnedRewardWrapper(env, phi, est)     # reward = phi(obs) @ est.coef_
obs, _ = train_env.reset(seed=0)
obs, reward, *_ = train_env.step(train_env.action_space.sample())
print(f"a step of the wrapped env: reward {reward:.3f} = phi(obs) @ coef_ "
      f"{phi(obs) @ est.coef_:.3f}")
# e.g. stable_baselines3.PPO("MlpPolicy", train_env).learn(10_000)

# %%
# True and learned reward over the pole's angle (angular velocity 0)

theta = np.linspace(-0.25, 0.25, 201)
obs_grid = np.zeros((theta.size, 4))
obs_grid[:, 2] = theta
F = np.array([phi(o) for o in obs_grid])
fig, axes = plt.subplots(1, 2, figsize=(10, 3.4), layout="constrained")
axes[0].plot(theta, F @ w_true, label="true")
axes[0].plot(theta, F @ est.coef_, "--", label="learned")
axes[0].set_xlabel("pole angle (rad)")
axes[0].set_ylabel("reward")
axes[0].legend()
axes[1].scatter(true_scores, scores, s=10, label="judge's scores")
axes[1].scatter(true_scores, est.predict(episodes.psi), s=10, label="fitted")
axes[1].set_xlabel("true score psi . w")
axes[1].legend()
plt.show()
