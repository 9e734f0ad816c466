"""
Bounds on a fit: how far can the learned policy be trusted?
===========================================================

After a fit, DM-IRL says something about the policy it learned without knowing the
true reward: Theorem 1 bounds the error of the learned reward's estimate of the
learned policy's value, Theorem 2 the policy's suboptimality, both as
``alpha (delta + eps)``, where ``eps`` is the fit's residual, ``delta`` the judge's
noise and ``alpha`` how expensive it is to write the policy's feature expectation
as a combination of the scored walks (docs/design.md, "Bounds"; docs/theory.md).
On a synthetic world the true errors are known, so we can check the bounds hold.
"""

import matplotlib.pyplot as plt
import numpy as np

import dmirl
from dmirl.bounds import BoundReport

rng = np.random.default_rng(0)
Phi = rng.dirichlet(np.full(5, 0.3), size=20 * 20)     # (400, 5) class probabilities
w_true = np.array([10.0, 1.0, 0.0, -5.0, -10.0])
mdp = dmirl.grid_mdp(20, 20, Phi, gamma=0.9)

# %%
# One fit and its report
# ----------------------
# ``delta`` is given here (the largest score error, known in a synthetic study);
# with repeated scores of the same walks it is estimated instead.

trajs = dmirl.rollout(mdp, "random", n=15, length=30, rng=1)
judge = dmirl.SyntheticJudge(Phi @ w_true, gamma=mdp.gamma, eta=0.5)
v = judge.score(trajs, rng=2)
delta = float(np.abs(judge.true_scores(trajs) - v).max())
M = dmirl.discounted_feature_sums(trajs, Phi, gamma=mdp.gamma)
est = dmirl.DMIRL(method="l2").fit(M, v)
report = BoundReport.from_fit(est, M, v, mdp, delta=delta, true_weights=w_true)
print(report.to_text())

# %%
# Bound against true error, over many fits
# ----------------------------------------
# More scored walks shrink alpha, so the bounds tighten; every true error stays
# under its bound.

rows = []
for r in (6, 10, 15, 25, 40):
    for trial in range(8):
        t = dmirl.rollout(mdp, "random", n=r, length=30, rng=100 * r + trial)
        vs = judge.score(t, rng=trial)
        d = float(np.abs(judge.true_scores(t) - vs).max())
        Mt = dmirl.discounted_feature_sums(t, Phi, gamma=mdp.gamma)
        fit = dmirl.DMIRL(method="l2", warn_rank=False).fit(Mt, vs)
        rep = BoundReport.from_fit(fit, Mt, vs, mdp, delta=d, true_weights=w_true)
        rows.append((r, rep.suboptimality_bound, rep.true_suboptimality))
rows = np.array(rows, dtype=float)
ok = np.isfinite(rows[:, 1])
print(f"{int(ok.sum())} of {len(rows)} fits with a finite bound; "
      f"violations: {int(np.sum(rows[ok, 2] > rows[ok, 1] + 1e-9))}")

fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
sc = ax.scatter(rows[ok, 2], rows[ok, 1], c=rows[ok, 0], cmap="viridis", s=18)
lim = [max(1e-3, rows[ok, 1:].min()), rows[ok, 1:].max()]
ax.plot(lim, lim, "k--", lw=1, label="bound = true error")
ax.set_xscale("symlog", linthresh=1e-2)
ax.set_yscale("log")
ax.set_xlabel("true suboptimality of the learned policy")
ax.set_ylabel("Theorem 2 bound")
ax.legend(loc="lower right")
fig.colorbar(sc, ax=ax, label="scored walks r")
plt.show()
