"""
Pilot a judge study with simulated participants
===============================================

Before paying anyone, run the whole study once with synthetic judges: make the study
(``dmirl judge init``), serve it (``dmirl judge serve``, here on a loopback port), let
synthetic judges take it through the server's HTTP API exactly as browsers do
(``dmirl judge simulate``: open the invitation, consent, answer the practice walk,
score their share), export the scores, and fit. The synthetic judge is the paper's
(multiplicative noise ``eta``) with a per-judge affine bias (docs/judge.md,
"Simulated participants"). Needs the ``judge`` extra.
"""

import csv
import logging
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import matplotlib.pyplot as plt
import numpy as np

import dmirl
import dmirl.terrain as T
from dmirl.cli import main

logging.getLogger("httpx").setLevel(logging.WARNING)  # no line per request
tmp = Path(tempfile.mkdtemp(prefix="dmirl-pilot-"))
db = tmp / "study.sqlite"
# 40 random walks of 20 cells on yell-road, each to be scored by k = 2 judges (a
# share of 14 walks per judge), one practice walk, no minimum viewing time
# (synthetic judges need none)
main(["judge", "init", "--terrain", "yell-road", "--trajectories", "40", "-k", "2",
      "--length", "20", "--judges", "0", "--tasks-per-judge", "14", "--practice", "1",
      "--min-view", "0", "--seed", "0", "--db", str(db)])

# %%
# Serve it, and let seven synthetic judges take it
# ------------------------------------------------

with socket.socket() as s:          # a free loopback port
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
server = subprocess.Popen([sys.executable, "-m", "dmirl", "judge", "serve", "--db", str(db),
                           "--port", str(port)], stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL)
base = f"http://127.0.0.1:{port}"
try:
    for _ in range(300):            # up within a minute (the page asks for a login: 401)
        try:
            if httpx.get(base + "/", timeout=2).status_code == 401:
                break
        except httpx.HTTPError:
            time.sleep(0.2)
    main(["judge", "simulate", "--db", str(db), "--url", base, "--judges", "7",
          "--noise", "0.3", "--bias", "0.1", "--seed", "1"])
finally:
    server.terminate()
    server.wait(30)

# %%
# Export, fit, and compare with the truth
# ---------------------------------------
# The export gives one row per score and each walk's discounted feature sums psi;
# ``dmirl learn --trajectories trajs.csv --scores scores.csv --features phi.npy``
# takes the same files. Here the fit is in Python.

main(["judge", "export", "--db", str(db), "--out", str(tmp / "scores.csv"),
      "--psi", str(tmp / "psi.npy")])
with open(tmp / "scores.csv", newline="") as fh:
    rows = [r for r in csv.DictReader(fh) if r["gold_reference"] == ""]
v = np.array([float(r["score"]) for r in rows])
psi = np.load(tmp / "psi.npy")              # (n_scores, 5), row by row with the scores
print(f"{len(v)} scores of {len({r['trajectory_id'] for r in rows})} walks "
      f"by {len({r['judge'] for r in rows})} judges")

terrain = T.load("yell-road")
mdp = terrain.mdp
est = dmirl.DMIRL(method="l2").fit(psi, v)
R_hat = est.reward(mdp.features)
f = dmirl.learning_score(mdp, terrain.cell_reward, R_hat)
print(f"learning score f = {f:.3f}")

fig, axes = plt.subplots(1, 2, figsize=(9, 3.2), layout="constrained")
for ax, R, title in [(axes[0], terrain.cell_reward, "true cell reward"),
                     (axes[1], R_hat, f"learned from the pilot's scores (f = {f:.2f})")]:
    im = ax.imshow(R.reshape(terrain.height, terrain.width), cmap="viridis")
    ax.set_title(title)
    ax.set_axis_off()
    fig.colorbar(im, ax=ax, shrink=0.8)
plt.show()
