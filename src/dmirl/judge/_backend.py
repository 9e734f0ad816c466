"""Wiring of the results page to the analysis modules.

The results page calls three things: :mod:`dmirl.judge.calibration` (raw /
z-score / gold-calibrated scores), :mod:`dmirl.judge.agreement` (Krippendorff's
alpha, ICC, per-judge bias and scale) and :mod:`dmirl.judge.live` (the refit:
DM-IRL weights, reward heatmap and policy arrows over the image, f, floor and
roof, the bound report). This module adapts the app's :class:`Snapshot` to their
array interfaces. Where one of them is not installed it says so on the page
(``note``) and uses the small local fallback below (raw scores, no agreement
statistics, an l2 fit drawn with Pillow).
"""

from __future__ import annotations

import io

import numpy as np

_ARROW = {0: (0, -1), 1: (1, 0), 2: (0, 1), 3: (-1, 0)}  # action -> (dx, dy): up right down left


def _module(name):
    import importlib

    try:
        return importlib.import_module(f"dmirl.judge.{name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"dmirl.judge.{name}":
            return None
        raise


# ------------------------------------------------------------------ calibration
def calibrate(snap, mode, scale):
    """Scores mapped by calibration ``mode``; returns ``(values (m,), note)``."""
    if mode == "raw" or snap.value.size == 0:
        return snap.value.copy(), "raw scores"
    cal = _module("calibration")
    if cal is None:
        return snap.value.copy(), (f"{mode} calibration needs dmirl.judge.calibration "
                                   "(not installed): raw scores used")
    return cal.calibrate_scores(snap.judge, snap.value, mode, gold_reference=snap.gold_reference,
                                scale=(scale.lo, scale.hi))


# -------------------------------------------------------------------- agreement
def agreement(snap) -> dict:
    ag = _module("agreement")
    if ag is None:
        return {"note": "agreement statistics need dmirl.judge.agreement (not installed)",
                "judges": []}
    rows = list(zip(snap.judge.tolist(), snap.trajectory.tolist(), snap.value.tolist()))
    return ag.agreement_summary(rows)


# ------------------------------------------------------------------------ refit
def refit(study, trajectory, values) -> dict:
    live = _module("live")
    if live is not None:
        return live.refit_summary(study, trajectory, values)
    return _fallback_refit(study, trajectory, values)


def _fallback_refit(study, trajectory, values) -> dict:
    from .. import DMIRL, learning_score, linear_ceiling_reward, policy_score, random_policy, solve

    if values.size < 2:
        return {"summary": {"fitted": False, "note": "waiting for at least 2 scores"},
                "png": image_only_png(study), "model": None}
    M = study.psi[trajectory]
    est = DMIRL(method="l2").fit(M, values)
    R = est.reward(study.Phi)
    _, policy = solve(study.mdp, R)
    summary = {"fitted": True, "method": "l2", "weights": est.coef_.tolist(),
               "residual_inf": float(est.residual_), "rank": int(est.rank_),
               "reward_min": float(R.min()), "reward_max": float(R.max()),
               "note": "fallback fit (dmirl.judge.live not installed): no bound report"}
    if study.true_reward is not None:
        mdp, Rt = study.mdp, study.true_reward
        summary.update(f=float(learning_score(mdp, Rt, R)),
                       floor=float(policy_score(mdp, Rt, random_policy(mdp))),
                       roof=float(learning_score(mdp, Rt, linear_ceiling_reward(Rt, study.Phi))))
    return {"summary": summary, "png": reward_png(study, R, policy), "model": est}


def _image(study):
    from PIL import Image

    return Image.open(io.BytesIO(study.image_png)).convert("RGB")


def image_only_png(study) -> bytes:
    buf = io.BytesIO()
    _image(study).save(buf, format="PNG")
    return buf.getvalue()


def reward_png(study, reward, policy=None) -> bytes:
    """The reward as a heatmap over the image, with the policy's arrows (PNG bytes)."""
    from matplotlib import colormaps
    from PIL import Image, ImageDraw

    H, W, c = study.height, study.width, study.cell
    R = np.asarray(reward, dtype=np.float64).reshape(H, W)
    lo, hi = float(R.min()), float(R.max())
    z = (R - lo) / (hi - lo) if hi > lo else np.full_like(R, 0.5)
    rgb = (colormaps["RdYlGn"](z)[..., :3] * 255).astype(np.uint8)
    heat = np.repeat(np.repeat(rgb, c, axis=0), c, axis=1)
    base = np.asarray(_image(study), dtype=np.float64)
    img = Image.fromarray((0.4 * base + 0.6 * heat).astype(np.uint8))
    if policy is not None:
        d = ImageDraw.Draw(img)
        pol = np.asarray(policy).reshape(H, W)
        rows, cols = np.mgrid[0:H, 0:W]
        for a, (dx, dy) in _ARROW.items():
            sel = pol == a
            for r, col in zip(rows[sel], cols[sel]):
                x, y = (col + 0.5) * c, (r + 0.5) * c
                x1, y1 = x + dx * c * 0.35, y + dy * c * 0.35
                d.line([(x - dx * c * 0.25, y - dy * c * 0.25), (x1, y1)], fill=(20, 20, 20),
                       width=2)
                px, py = -dy, dx
                d.polygon([(x1 + dx * 4, y1 + dy * 4), (x1 + px * 4, y1 + py * 4),
                           (x1 - px * 4, y1 - py * 4)], fill=(20, 20, 20))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()
