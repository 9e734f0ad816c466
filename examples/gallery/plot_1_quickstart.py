"""
Quick start: a reward and a policy from scored walks
====================================================

The main job of dmirl on the embedded terrain ``yell-road`` (a NEON aerial photograph
of a road through conifers, 45 x 30 cells): a synthetic judge scores 30 random walks
with the hidden cell reward, DM-IRL regresses the scores on the walks' discounted
feature sums (the paper's Eq. 3), and the optimal policy of the learned reward is
planned and scored by the learning score f (docs/design.md, "The learning score").
"""

import matplotlib.pyplot as plt
import numpy as np

import dmirl
import dmirl.terrain as T

terrain = T.load("yell-road")          # shipped with the package, no network
mdp = terrain.mdp                      # 4-connected grid, Phi = the 5 small features
Phi = mdp.features                     # (1350, 5)
print(terrain.height, terrain.width, Phi.shape)

# %%
# A judge scores walks
# --------------------
# Random walks of 50 cells from uniform starts; the synthetic judge's score is the
# walk's true discounted return with multiplicative noise of level eta.

trajs = dmirl.rollout(mdp, "random", n=30, length=50, rng=1)
judge = dmirl.SyntheticJudge(terrain.cell_reward, gamma=mdp.gamma, eta=0.5)
v = judge.score(trajs, rng=2)
M = dmirl.discounted_feature_sums(trajs, Phi, gamma=mdp.gamma)   # (30, 5)
print(M.shape, v[:5].round(1))

# %%
# Learn the reward, plan with it
# ------------------------------

est = dmirl.DMIRL(method="l2").fit(M, v)
R_hat = est.reward(Phi)                 # (1350,) learned reward per cell
values, policy = dmirl.solve(mdp, R_hat)
f = dmirl.learning_score(mdp, terrain.cell_reward, R_hat)
print("weights:", est.coef_.round(2))
print(f"learning score f = {f:.3f}")

# %%
# Where the two policies walk
# ---------------------------
# Walks of the learned reward's optimal policy (right) and of the true reward's
# (middle) from the same five starts (dots). Near the road both join it; far from it
# (the discount is 0.95, so a reward 30 cells away counts a fifth) both settle on
# the nearest good cells instead.

_, policy_true = dmirl.solve(mdp, terrain.cell_reward)
starts = np.array([44, 400, 640, 1030, 1349])
h, w = terrain.height, terrain.width
fig, axes = plt.subplots(1, 3, figsize=(12, 3.2), layout="constrained")
axes[0].imshow(terrain.image)
axes[0].set_title("yell-road")
for ax, R, pol, title in [(axes[1], terrain.cell_reward, policy_true, "true reward and policy"),
                          (axes[2], R_hat, policy, f"learned reward and policy (f = {f:.2f})")]:
    im = ax.imshow(R.reshape(h, w), cmap="viridis")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, shrink=0.8)
    walks = dmirl.rollout(mdp, pol, n=len(starts), length=90, rng=0, start_states=starts)
    for i in range(walks.n_trajectories):
        s = walks.states[walks.offsets[i]:walks.offsets[i + 1]]
        ax.plot(s % w, s // w, "w-", lw=1.5)
        ax.plot(s[0] % w, s[0] // w, "o", color="w", mec="k", ms=6)
for ax in axes:
    ax.set_axis_off()
plt.show()
