"""
Bring your own map
==================

Any RGB image becomes a terrain: cut into ``cell x cell`` pixel cells, with a label
map (one class per pixel: road, grass, dirt, shrub, tree) that gives the hidden cell
reward, the small feature pool (cell means of colour-mixture posteriors fitted to the
labelled pixels) and the learner's grid MDP (docs/terrain.md). Here the image is
drawn in a few lines of numpy; ``dmirl.terrain.from_files("map.png", labels=
"labels.png")`` does the same from files, and ``dmirl terrain build`` from the
command line.
"""

import matplotlib.pyplot as plt
import numpy as np

import dmirl
import dmirl.terrain as T

H, W, CELL = 300, 450, 25                     # 12 x 18 cells
rng = np.random.default_rng(0)
yy, xx = np.mgrid[0:H, 0:W]
labels = np.full((H, W), 1)                   # grass; then trees, shrubs, logs and
centre = 150 + 60 * np.sin(xx / 70.0)         # a winding road
for cy, cx in rng.uniform((0, 0), (H, W), size=(14, 2)):
    labels[(yy - cy) ** 2 + (xx - cx) ** 2 < 28**2] = 4    # tree crowns
for cy, cx in rng.uniform((0, 0), (H, W), size=(25, 2)):
    labels[(yy - cy) ** 2 + (xx - cx) ** 2 < 12**2] = 3    # shrubs
for cy, cx in rng.uniform((0, 0), (H - 8, W - 40), size=(8, 2)).astype(int):
    labels[cy:cy + 8, cx:cx + 40] = 2                     # fallen logs (dirt)
labels[np.abs(yy - centre) < 18] = 0                      # the road stays clear
colours = np.array([(120, 120, 125), (110, 170, 70), (150, 110, 60),
                    (150, 150, 80), (25, 70, 30)], dtype=float)
image = colours[labels] + rng.normal(0, 12, size=(H, W, 3))
image = np.clip(image, 0, 255).astype(np.uint8)

terrain = T.build(image, labels=labels, cell=CELL, name="my-map")
print(terrain.height, terrain.width, terrain.features("small").shape)

# %%
# The same pipeline as on the shipped terrains
# --------------------------------------------

mdp = terrain.mdp
trajs = dmirl.rollout(mdp, "random", n=30, length=40, rng=1)
v = dmirl.SyntheticJudge(terrain.cell_reward, gamma=mdp.gamma, eta=0.5).score(trajs, rng=2)
M = dmirl.discounted_feature_sums(trajs, mdp.features, gamma=mdp.gamma)
est = dmirl.DMIRL().fit(M, v)
R_hat = est.reward(mdp.features)
f = dmirl.learning_score(mdp, terrain.cell_reward, R_hat)
print(f"learning score f = {f:.3f}")

# %%

fig, axes = plt.subplots(1, 3, figsize=(12, 2.9), layout="constrained")
axes[0].imshow(terrain.image)
axes[0].set_title("my-map")
axes[1].imshow(terrain.cell_reward.reshape(terrain.height, terrain.width), cmap="viridis")
axes[1].set_title("true cell reward (from the labels)")
axes[2].imshow(R_hat.reshape(terrain.height, terrain.width), cmap="viridis")
axes[2].set_title(f"learned reward, f = {f:.2f}")
for ax in axes:
    ax.set_axis_off()
plt.show()
