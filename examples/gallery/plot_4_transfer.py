"""
Transfer: learn on the left half, act on the right half
=======================================================

The paper's transfer experiment (Fig. 2c): walks are demonstrated and scored on the
left half of the terrain only, by three demonstrators with dynamics of their own
(one gets stuck in trees, one escapes them with probability 0.5, one slips in a
random direction half the time), each following the true optimal policy with
probability 0.75. LASSO DM-IRL on the expanded pool learns a reward from those
scores, and the reward's policy is planned and scored on the right half, which no
demonstration visited, with the learner's own deterministic grid (docs/design.md,
"Experiments").
"""

import matplotlib.pyplot as plt
import numpy as np

import dmirl
import dmirl.terrain as T
from dmirl.terrain import dynamics

terrain = T.load("yell-road")
left, right = terrain.split_halves()            # 22 and 23 columns
X_left, X_right = left.features("expanded"), right.features("expanded")
gamma = terrain.gamma
print(left.width, right.width, X_left.shape)

# %%
# Three demonstrators on the left half
# ------------------------------------

mdps = dynamics.transfer_demonstrators(left, gamma=gamma)
_, optimal = dmirl.solve(left.mdp, left.cell_reward)
policy = dynamics.noisy_policy(optimal, n_actions=left.mdp.n_actions, p_follow=0.75)
rng = np.random.default_rng(0)
sets = [dmirl.rollout(m, policy, n=10, length=50, rng=rng) for m in mdps]
M = np.vstack([dmirl.discounted_feature_sums(t, X_left, gamma=gamma) for t in sets])
judge = dmirl.SyntheticJudge(left.cell_reward, gamma=gamma, eta=0.25)
v = np.concatenate([judge.score(t, rng=rng) for t in sets])
print(M.shape, v.shape)

# %%
# Learn on the left, score on the right
# -------------------------------------
# Features are divided by their maximum over the training (left) states, the
# scaling of the Fig. 2c configuration; the weights apply to the right half's
# features unchanged, since both halves share the whole terrain's feature map.

scale = dmirl.feature_scale(X_left, "max")
est = dmirl.DMIRL(method="lasso", alpha=1e-3, feature_scale=scale, max_iter=50).fit(M, v)
R_left, R_right = est.reward(X_left), est.reward(X_right)
f_left = dmirl.learning_score(left.mdp, left.cell_reward, R_left)
f_right = dmirl.learning_score(right.mdp, right.cell_reward, R_right)
print(f"{np.count_nonzero(est.coef_)} features; f on the left = {f_left:.3f}, "
      f"on the right (transfer) = {f_right:.3f}")

# %%
# The learned reward over the whole terrain
# -----------------------------------------

h = terrain.height
R_all = np.hstack([R_left.reshape(h, left.width), R_right.reshape(h, right.width)])
fig, axes = plt.subplots(1, 2, figsize=(11, 3.4), layout="constrained")
axes[0].imshow(terrain.cell_reward.reshape(h, terrain.width), cmap="viridis")
axes[0].set_title("true reward")
axes[1].imshow(R_all, cmap="viridis")
axes[1].set_title(f"learned on the left (f = {f_left:.2f}), applied right (f = {f_right:.2f})")
for ax in axes:
    ax.axvline(left.width - 0.5, color="w", lw=2, ls="--")
    ax.set_axis_off()
plt.show()
