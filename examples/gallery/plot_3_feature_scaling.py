"""
The large pool: 63,056 features, LASSO and feature scaling
===========================================================

The paper's second feature set has about 63,000 features per cell (Gabor filters,
colour histograms, GIST; docs/features.md), far more than the 30 scored walks. LASSO
DM-IRL picks a few of them. How the columns are scaled before the penalty decides
which: unscaled, the penalty favours the features with large raw values; divided by
each feature's maximum over the states (``feature_scale="max"``, the scaling the
Fig. 1d configuration uses) every feature competes on the same footing.
"""

import matplotlib.pyplot as plt
import numpy as np

import dmirl
import dmirl.terrain as T
from dmirl.terrain.expanded import describe_feature

terrain = T.load("yell-road")
mdp = terrain.mdp
X = terrain.features("expanded")        # (1350, 63056) float32, cached on disk
print(X.shape, X.dtype)

trajs = dmirl.rollout(mdp, "random", n=30, length=50, rng=1)
v = dmirl.SyntheticJudge(terrain.cell_reward, gamma=mdp.gamma, eta=0.25).score(trajs, rng=2)
M = dmirl.discounted_feature_sums(trajs, X, gamma=mdp.gamma)    # (30, 63056)

# %%
# One fit per scaling
# -------------------
# The learned reward ``X @ coef_`` is planned on the learner's grid and scored by f.

# ``"std"`` (each feature's standard deviation over the states) is a fitted
# :class:`~dmirl.FeatureScaler`; ``"none"`` and ``"max"`` are named directly.
scalings = {"none": "none", "max": "max", "std": dmirl.FeatureScaler("std").fit(X)}
scores, fits = {}, {}
for scale, feature_scale in scalings.items():
    est = dmirl.DMIRL(method="lasso", alpha=1e-3, feature_scale=feature_scale, max_iter=50)
    est.fit(M, v)
    R_hat = est.reward(X)
    scores[scale] = dmirl.learning_score(mdp, terrain.cell_reward, R_hat)
    fits[scale] = (est, R_hat)
    print(f"feature_scale={scale!r:7}: {np.count_nonzero(est.coef_):3d} features, "
          f"f = {scores[scale]:.3f}")

# %%
# Which features did the max-scaled fit pick?

est, R_hat = fits["max"]
top = np.argsort(-np.abs(est.coef_))[:5]
for j in top:
    print(f"{est.coef_[j]:+10.3g}  {describe_feature(j)}")

# %%
# The learned rewards side by side

fig, axes = plt.subplots(1, 4, figsize=(13, 2.6), layout="constrained")
h, w = terrain.height, terrain.width
axes[0].imshow(terrain.cell_reward.reshape(h, w), cmap="viridis")
axes[0].set_title("true reward")
for ax, scale in zip(axes[1:], ["none", "max", "std"]):
    ax.imshow(fits[scale][1].reshape(h, w), cmap="viridis")
    ax.set_title(f"{scale}: f = {scores[scale]:.2f}")
for ax in axes:
    ax.set_axis_off()
plt.show()
