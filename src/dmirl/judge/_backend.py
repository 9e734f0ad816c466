"""Wiring of the results page to the analysis modules.

The results page calls three things: :mod:`dmirl.judge.calibration` (raw /
z-score / gold-calibrated scores and the per-trajectory consensus),
:mod:`dmirl.judge.agreement` (Krippendorff's alpha, ICC, per-judge bias and
scale) and :mod:`dmirl.judge.live` (the refit: DM-IRL weights, reward heatmap
and policy arrows over the image, f, floor and roof, the bound report). This
module adapts the app's :class:`~dmirl.judge.results.Snapshot` to their
interfaces (rows ``(judge, trajectory, value)``). ``_fallback_refit`` is a
plain l2 fit drawn with Pillow, kept for the image shown before any fit.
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
def _rows(snap):
    return list(zip(snap.judge.tolist(), snap.trajectory.tolist(), snap.value.tolist()))


def _gold_map(snap):
    sel = np.isfinite(snap.gold_reference)
    return {int(t): float(g) for t, g in zip(snap.trajectory[sel], snap.gold_reference[sel])}


def calibration(snap, mode):
    """:func:`dmirl.judge.calibration.calibrate` on a snapshot, with a note for the page.

    Returns ``(Calibration or None, note)``; None when there are no scores.
    """
    from .calibration import calibrate

    if snap.value.size == 0:
        return None, "no scores yet"
    gold = _gold_map(snap)
    if mode == "gold" and not gold:
        return calibrate(_rows(snap), "raw"), "no gold items scored yet: raw scores used"
    cal = calibrate(_rows(snap), mode, gold=gold or None)
    rules = sorted(set(cal.rule))
    return cal, f"{mode} calibration ({'; '.join(rules)})"


def calibrate(snap, mode, scale=None):
    """Per-score calibrated values ``(m,)`` (the export) and a note."""
    cal, note = calibration(snap, mode)
    if cal is None:
        return snap.value.copy(), note
    return np.asarray(cal.values, dtype=np.float64), note


# -------------------------------------------------------------------- agreement
def agreement(snap) -> dict:
    from .agreement import agreement_summary, ratings_from_rows

    if snap.value.size == 0:
        return {"judges": [], "alpha": None, "alpha_note": "no scores yet", "icc": None,
                "icc_note": ""}
    return agreement_summary(ratings_from_rows(_rows(snap), duplicates="mean"))


# ------------------------------------------------------------------------ refit
def refit(study, cal, fit_number, time_budget=10.0) -> dict:
    """:func:`dmirl.judge.live.fit_live` on the consensus scores of ``cal``."""
    from .live import fit_live, study_reference

    n = len(study.sequences)
    v = np.full(n, np.nan) if cal is None else cal.scores_for(list(range(n)))
    if study.true_reward is not None and getattr(study, "_reference", None) is None:
        study._reference = study_reference(study.mdp, study.true_reward)
    res = fit_live(study.mdp, [np.asarray(s, dtype=np.int64) for s in study.sequences], v,
                   grid_shape=(study.height, study.width), image=study.image_array(),
                   true_reward=study.true_reward, method=study.config.get("method", "l2"),
                   fit_number=fit_number, time_budget=time_budget,
                   reference=getattr(study, "_reference", None))
    d = res.to_dict()
    d.pop("reward", None)
    d.pop("policy", None)
    model = None
    if res.coef is not None:
        from ..estimators import DMIRL

        model = DMIRL(method=res.method)
        model.coef_ = np.asarray(res.coef)
    return {"summary": d, "png": res.png, "model": model}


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
    _image(study).save(buf, format="PNG", compress_level=1)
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
    img.save(buf, format="PNG", compress_level=1)  # speed over size: it is redrawn often
    return buf.getvalue()
