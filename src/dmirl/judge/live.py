"""The admin page's live fit: scores so far -> reward, policy, f, bounds, a PNG.

Pure functions (no app state, no pyplot: figures are drawn on their own Agg
canvas, so a background thread may call them while the server runs). The app
keeps a fit counter and calls :func:`fit_live` after new scores arrive.

API
---
:func:`fit_live` (mdp, trajectories, scores, ...) -> :class:`LiveResult`
    Fit DM-IRL (``dmirl.DMIRL``, method selectable) to the consensus scores
    of the scored trajectories (NaN = not scored yet), then, as long as the
    ``time_budget`` allows: the learned reward ``Phi @ w_hat`` and its optimal
    policy (``dmirl.solve``), f with its floor and roof when the study has a
    true reward (``dmirl.evaluation``), the bound report
    (``dmirl.bounds.BoundReport.from_fit``) and a PNG.
:func:`render_reward_png` (reward, grid_shape, image=None, policy=None) -> bytes
    The learned reward as a heatmap alpha-blended over the aerial image, with
    the policy's arrows.
:func:`study_reference` (mdp, true_reward) -> (floor, roof)
    f of the uniform-random policy and of the best linear-in-features reward:
    fixed for a study, so compute them once and pass ``reference=``.
:func:`terrain_inputs` (terrain, features="small") -> dict
    The keyword arguments of :func:`fit_live` for a ``dmirl.terrain.Terrain``.
:func:`refit_summary` (study, trajectory, values) -> dict
    The app's adapter: one row per score (``study.psi[trajectory]``), the
    study's image, floor and roof cached per study; returns ``summary``
    (strict JSON), ``png`` and ``model``.

Edge cases are results, not exceptions: with 0 or 1 scores there is no fit
(``status="waiting"`` and a message saying how many more are needed); a
rank-deficient ``M`` and all-equal scores fit anyway, with the warning text in
``LiveResult.warnings``. Bad *arguments* (shapes, non-finite scores) raise
``ValueError``.

Time: the budget is checked between stages (fit and policy always run, then
f, bounds and the picture each run only if time is left; a stage that has
started finishes). Skipped stages are listed in ``LiveResult.skipped``.
"""

from __future__ import annotations

import io
import time
import warnings
import weakref
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from .._validation import as_float_array, check_finite
from ..bounds import BoundReport
from ..estimators import DMIRL, DMIRLCV, recommend, recommended_estimator
from ..evaluation import learning_score, linear_ceiling_reward, policy_score, random_policy
from ..linalg import RowDesign, chunked_matmul, repeated_rows
from ..mdp import GRID_ACTIONS, TabularMDP, grid_next_states, solve
from ..trajectories import as_trajectory_set, discounted_feature_sums

__all__ = ["LiveResult", "fit_live", "refit_summary", "render_reward_png",
           "study_reference", "terrain_inputs"]

_METHODS = ("auto", "l2", "linf", "lasso", "ridge", "enet")

#: Minimum number of scored trajectories before a fit is attempted.
MIN_SCORES = 2

# image-coordinate (dx, dy) of GRID_ACTIONS, y pointing down
_ARROWS = {"up": (0.0, -1.0), "right": (1.0, 0.0), "down": (0.0, 1.0), "left": (-1.0, 0.0)}


@dataclass(frozen=True, eq=False)
class LiveResult:
    """One live fit of the results page.

    Attributes
    ----------
    fit_number : int or None
        The caller's counter, echoed (the page shows "fit #n").
    status : {"ok", "waiting"}
        ``"waiting"``: fewer than :data:`MIN_SCORES` scored trajectories, no fit.
    message : str
        One line for the page ("fit #3: 12 scores, l2 ..." or why there is none).
    method : str
    n_scores : int
        Scored trajectories used (finite entries of ``scores``).
    n_trajectories : int
        Trajectories passed (scored or not).
    coef : (k,) ndarray or None
        ``w_hat``.
    reward : (S,) ndarray or None
        ``R_hat = Phi @ w_hat``.
    policy : (S,) int ndarray or None
        Optimal policy of the learner's MDP for ``R_hat``.
    f, floor, roof : float or None
        Learning score and its floor (random policy) and roof (best linear
        reward), when a true reward was given and time allowed.
    bounds : BoundReport or None
    warnings : tuple of str
        Warnings raised during the fit (rank deficiency, all-equal scores,
        solver convergence), as text.
    skipped : tuple of str
        Stages left out for lack of time (``"score"``, ``"bounds"``, ``"render"``).
    timings : dict
        Seconds per stage run, and ``"total"``.
    png : bytes or None
        The picture (see :func:`render_reward_png`).
    estimator : DMIRL, DMIRLCV or None
        The fitted estimator.
    """

    fit_number: int
    status: str
    message: str
    method: str
    n_scores: int
    n_trajectories: int
    coef: np.ndarray | None = None
    reward: np.ndarray | None = None
    policy: np.ndarray | None = None
    f: float | None = None
    floor: float | None = None
    roof: float | None = None
    bounds: BoundReport | None = None
    warnings: tuple = ()
    skipped: tuple = ()
    timings: dict = field(default_factory=dict)
    png: bytes | None = field(default=None, repr=False)
    estimator: DMIRL | DMIRLCV | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """Strict-JSON fields for the page (arrays as lists; the PNG left out)."""
        def lst(a):
            return None if a is None else np.asarray(a).tolist()
        return {
            "fit_number": self.fit_number, "status": self.status, "message": self.message,
            "method": self.method, "n_scores": self.n_scores,
            "n_trajectories": self.n_trajectories, "coef": lst(self.coef),
            "reward": lst(self.reward), "policy": lst(self.policy), "f": self.f,
            "floor": self.floor, "roof": self.roof,
            "bounds": None if self.bounds is None else self.bounds.to_dict(),
            "bounds_text": None if self.bounds is None else self.bounds.to_text(),
            "warnings": list(self.warnings), "skipped": list(self.skipped),
            "timings": dict(self.timings),
        }


def _check_grid(grid_shape, n_states):
    if grid_shape is None:
        return None
    try:
        h, w = (int(x) for x in grid_shape)
    except (TypeError, ValueError):
        raise ValueError(f"grid_shape: expected (height, width), got {grid_shape!r}") from None
    if h < 1 or w < 1 or (n_states is not None and h * w != n_states):
        raise ValueError(f"grid_shape: {h} x {w} = {h * w} cells, but the MDP has "
                         f"{n_states} states")
    return h, w


def _is_grid(mdp: TabularMDP, grid) -> bool:
    """Whether the MDP's dynamics are :func:`dmirl.grid_mdp`'s (arrows then mean moves)."""
    if grid is None or not mdp.is_deterministic or mdp.n_actions != 4:
        return False
    return bool(np.array_equal(mdp.next_state, grid_next_states(*grid)))


def study_reference(mdp: TabularMDP, true_reward, features=None):
    """The floor and roof of f for a study, computed once.

    f of the uniform-random policy and of the best linear-in-features reward
    (docs/design.md, "The learning score").

    Parameters
    ----------
    mdp : TabularMDP
    true_reward : (S,) array
    features : (S, k) array, optional
        The learner's features (default ``mdp.features``).

    Returns
    -------
    floor : float
        f of the uniform-random policy.
    roof : float
        f of the least-squares best linear-in-features reward.
    """
    Phi = mdp.features if features is None else features
    floor = policy_score(mdp, random_policy(mdp), true_reward)
    roof = learning_score(mdp, true_reward, linear_ceiling_reward(true_reward, Phi))
    return float(floor), float(roof)


def terrain_inputs(terrain, features: str = "small", cache_dir=None) -> dict:
    """Keyword arguments of :func:`fit_live` for a ``dmirl.terrain.Terrain``.

    Returns
    -------
    dict with ``mdp`` (the learner's grid MDP with the chosen feature pool),
    ``grid_shape``, ``image`` and ``true_reward`` (the terrain's cell rewards).
    """
    mdp = terrain.mdp
    if features != "small":
        mdp = mdp.with_features(terrain.features(features, cache_dir=cache_dir))
    return {"mdp": mdp, "grid_shape": (terrain.height, terrain.width),
            "image": np.asarray(terrain.image), "true_reward": np.asarray(terrain.cell_reward)}


def fit_live(mdp: TabularMDP, trajectories, scores, *, grid_shape=None, image=None,
             true_reward=None, method: str = "auto", alpha: float = 1e-3,
             fit_number: int = 1, time_budget: float = 10.0, delta=None,
             reference=None, render: bool = True, psi=None,
             design: RowDesign | None = None,
             scale_cache: dict[tuple[str, int], np.ndarray] | None = None) -> LiveResult:
    """Fit DM-IRL to the scores so far and report everything the admin page shows.

    Parameters
    ----------
    mdp : TabularMDP
        The learner's MDP; its ``features`` are ``Phi`` (S, k) and its
        ``gamma`` discounts the feature sums ``psi`` (docs/design.md, "Conventions").
    trajectories : TrajectorySet, (r, T) int array, list of 1-D int arrays, or None
        The study's trajectories (scored or not); None when ``psi`` is given.
    scores : (r,) array
        One consensus score per trajectory (see :mod:`dmirl.ratings.calibration`),
        NaN for trajectories not scored yet.
    grid_shape : (height, width), optional
        Needed for the picture; ``height * width == S``, states row-major.
    image : (H, W, 3) or (H, W) array, optional
        Aerial image under the heatmap (cropped to whole cells).
    true_reward : (S,) array, optional
        Ground truth; enables f, floor and roof.
    method : {"auto", "l2", "linf", "lasso", "ridge", "enet"}
        ``"auto"``: the defaults of ``dmirl learn``
        (:func:`dmirl.estimators.recommended_estimator`): with more features
        than scores ridge with alpha by leave-one-out, otherwise least
        squares, on features divided by their standard deviation over the
        states (Phi-max for a named ``"lasso"``).
    alpha : float
        Penalty of a named ``"lasso"``, ``"ridge"`` or ``"enet"``.
    fit_number : int or None
        Echoed in the result.
    time_budget : float
        Seconds; optional stages are skipped once it is spent.
    delta : float, optional
        Judge-noise level for the bound report (else estimated from repeated
        scores or left unknown, see :meth:`BoundReport.from_fit`).
    reference : (floor, roof), optional
        Precomputed :func:`study_reference`; computed here when omitted.
    render : bool
        Draw the PNG.
    psi : (r, k) array, optional
        Precomputed discounted feature sums of the r trajectories (rows of
        ``M``), instead of computing them from ``trajectories``. Rows may
        repeat (one row per score of a trajectory scored several times): the
        bound report then estimates the judges' noise from the repeats.
    design : dmirl.linalg.RowDesign, optional
        ``RowDesign(psi)`` when the caller knows the repeated rows (e.g. from
        trajectory ids, :meth:`~dmirl.linalg.RowDesign.with_repeats`); used when
        every row is scored, made here otherwise. The fit and the bound report share
        it: its Gram matrices are made once per refit.
    scale_cache : dict, optional
        A memo of the feature scales measured over ``mdp.features``
        (:func:`~dmirl.estimators.recommended_estimator`'s ``scale_cache``), kept by
        the caller across the refits of one study.

    Returns
    -------
    LiveResult
    """
    t0 = time.perf_counter()
    if not isinstance(mdp, TabularMDP):
        raise TypeError(f"mdp: expected a dmirl.TabularMDP, got {type(mdp).__name__}")
    S = mdp.n_states
    if psi is not None:
        if design is not None and design.shape == np.shape(psi):
            # every row of psi is one of the design's distinct rows: check those
            M_all = as_float_array(psi, "psi", ndim=2, finite=False)
            check_finite(design.distinct, "psi")
        else:
            M_all = as_float_array(psi, "psi", ndim=2)
        if M_all.shape[1] != mdp.n_features:
            raise ValueError(f"psi: has {M_all.shape[1]} columns, but the MDP has "
                             f"{mdp.n_features} features")
        n_traj = M_all.shape[0]
    else:
        traj = as_trajectory_set(trajectories, n_states=S)
        n_traj = len(traj)
    try:
        v_all = np.asarray(scores, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError("scores: expected numbers (NaN for unscored trajectories)") from None
    if v_all.shape != (n_traj,):
        raise ValueError(f"scores: expected one score per trajectory, shape ({n_traj},), "
                         f"got {v_all.shape}")
    if np.isinf(v_all).any():
        raise ValueError("scores: contains infinite values (use NaN for unscored)")
    if method not in _METHODS:
        raise ValueError(f"method: must be one of {_METHODS}, got {method!r}")
    grid = _check_grid(grid_shape, S)
    if true_reward is not None:
        true_reward = np.asarray(true_reward, dtype=np.float64)
        if true_reward.shape != (S,) or not np.isfinite(true_reward).all():
            raise ValueError(f"true_reward: expected {S} finite values, got shape "
                             f"{true_reward.shape}")
    budget = float(time_budget)
    scored = np.flatnonzero(np.isfinite(v_all))
    n = int(scored.size)
    timings, skipped = {}, []

    def left():
        return budget - (time.perf_counter() - t0)

    if n < MIN_SCORES:
        need = MIN_SCORES - n
        msg = (f"no fit yet: {n} score{'s' if n != 1 else ''} so far, "
               f"{need} more needed")
        png = None
        if render and grid is not None:
            png = render_reward_png(None, grid, image=image, title=msg)
        timings["total"] = time.perf_counter() - t0
        return LiveResult(fit_number, "waiting", msg, method, n, n_traj,
                          timings=timings, png=png)

    v = v_all[scored]
    t = time.perf_counter()
    if psi is not None:
        M = M_all if n == n_traj else M_all[scored]  # no copy when every row is scored
    else:
        M = discounted_feature_sums(traj.subset(scored), mdp.features, mdp.gamma)
    if design is None or psi is None or n != n_traj or design.shape != M.shape:
        design = RowDesign(M)  # the repeated rows and Gram matrices, once per refit
    # the same defaults as dmirl learn (dmirl.estimators.recommended): the feature scale
    # from Phi's states; with more features than scores, ridge with alpha by leave-one-out
    rec = recommend(mdp.n_features, n, method)
    est = recommended_estimator(mdp.features, n, method,
                                alpha=alpha if rec.method in ("lasso", "ridge", "enet")
                                and not rec.cv else None, scale_cache=scale_cache)
    method = rec.method
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est.fit(M, v, design=design)
    notes = [str(w.message) for w in caught]
    if np.ptp(v) <= 1e-12 * max(1.0, float(np.abs(v).max())):
        notes.append(f"all {n} scores are equal ({v[0]:.6g}): they carry no information "
                     "about which states are better; the learned reward is not meaningful yet")
    timings["fit"] = time.perf_counter() - t

    t = time.perf_counter()
    # Phi was checked when the MDP was made; a float32 pool is read in blocks, never
    # upcast whole (est.reward would check and upcast 63,056 columns again)
    reward = chunked_matmul(mdp.features, est.coef_) if not sp.issparse(mdp.features) \
        else est.reward(mdp.features)
    _, policy = solve(mdp, reward)
    timings["policy"] = time.perf_counter() - t

    f = floor = roof = None
    if true_reward is not None:
        if left() > 0:
            t = time.perf_counter()
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")  # e.g. ScoreRangeWarning: f outside [0, 1]
                f = learning_score(mdp, true_reward, reward)
                floor, roof = reference if reference is not None else \
                    study_reference(mdp, true_reward)
            notes.extend(str(w.message) for w in caught)
            floor, roof = float(floor), float(roof)
            timings["score"] = time.perf_counter() - t
        else:
            skipped.append("score")

    bounds = None
    if left() > 0:
        t = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            bounds = BoundReport.from_fit(est, M, v, mdp, delta=delta, design=design,
                                          policy=policy)
        notes.extend(str(w.message) for w in caught)
        timings["bounds"] = time.perf_counter() - t
    else:
        skipped.append("bounds")

    msg = (f"fit #{fit_number}" if fit_number is not None else "fit") + f": {n} scores, {method}"
    if rec.cv:
        msg += f" (alpha {est.alpha_:.3g} by leave-one-out)"
    if f is not None:
        msg += f", f = {f:.3f} (floor {floor:.3f}, roof {roof:.3f})"
    png = None
    if render and grid is not None:
        if left() > 0:
            t = time.perf_counter()
            arrows = policy if _is_grid(mdp, grid) else None
            png = render_reward_png(reward, grid, image=image, policy=arrows, title=msg)
            timings["render"] = time.perf_counter() - t
        else:
            skipped.append("render")
    timings["total"] = time.perf_counter() - t0
    return LiveResult(fit_number, "ok", msg, method, n, n_traj, est.coef_.copy(),
                      reward, policy, None if f is None else float(f), floor, roof, bounds,
                      tuple(dict.fromkeys(notes)), tuple(skipped), timings, png, est)


def render_reward_png(reward, grid_shape, *, image=None, policy=None, blend: float = 0.55,
                      title: str | None = None, dpi: int = 100, cmap: str = "RdYlGn") -> bytes:
    """The learned reward over the aerial image, with the policy's arrows, as PNG bytes.

    Parameters
    ----------
    reward : (S,) array or None
        Cell rewards, row-major over ``grid_shape``; None draws the image alone
        (no fit yet).
    grid_shape : (height, width)
    image : (H, W, 3) or (H, W) array, optional
        Cropped to ``height * (H // height)`` x ``width * (W // width)`` pixels
        (whole cells); without it the heatmap is drawn opaque on the grid.
    policy : (S,) int array, optional
        Actions in :data:`dmirl.mdp.GRID_ACTIONS` order (up, right, down,
        left), drawn as one arrow per cell.
    blend : float in [0, 1]
        Opacity of the heatmap over the image.
    title : str, optional
    dpi : int
    cmap : str
        A matplotlib colour map (high reward at its top end).

    Returns
    -------
    bytes
        A PNG.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h, w = _check_grid(grid_shape, None)
    if image is not None:
        img = np.asarray(image)
        if img.ndim not in (2, 3) or img.shape[0] < h or img.shape[1] < w:
            raise ValueError(f"image: expected an (H, W[, 3]) array of at least {h} x {w} "
                             f"pixels, got shape {img.shape}")
        ch, cw = img.shape[0] // h, img.shape[1] // w
        img = img[:h * ch, :w * cw]
    else:
        img, ch, cw = None, 1, 1
    H, W = h * ch, w * cw
    extent = (0, W, H, 0)
    width_in = 7.0
    # the axes' share of the width (the colour bar takes the rest), so that the image
    # fills the height too
    share = 0.87 if reward is not None else 0.99
    fig = Figure(figsize=(width_in, width_in * share * H / W + (0.45 if title else 0.1)),
                 dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.set_axis_off()
    if img is not None:
        ax.imshow(img, extent=extent, interpolation="nearest",
                  cmap="gray" if img.ndim == 2 else None)
    if reward is not None:
        R = np.asarray(reward, dtype=np.float64)
        if R.shape != (h * w,) or not np.isfinite(R).all():
            raise ValueError(f"reward: expected {h * w} finite values for a {h} x {w} grid, "
                             f"got shape {R.shape}")
        R = R.reshape(h, w)
        lo, hi = float(R.min()), float(R.max())
        if hi <= lo:
            lo, hi = lo - 1.0, hi + 1.0
        im = ax.imshow(R, extent=extent, interpolation="nearest", cmap=cmap, vmin=lo,
                       vmax=hi, alpha=blend if img is not None else 1.0)
        cb = fig.colorbar(im, ax=ax, fraction=0.03, pad=0.01)
        cb.set_label("learned reward", fontsize=8)
        cb.ax.tick_params(labelsize=7)
    if policy is not None:
        pol = np.asarray(policy, dtype=np.int64).ravel()
        if pol.shape != (h * w,) or pol.min() < 0 or pol.max() >= len(GRID_ACTIONS):
            raise ValueError(f"policy: expected {h * w} actions in 0..3, got shape {pol.shape}")
        d = np.array([_ARROWS[a] for a in GRID_ACTIONS])[pol]
        rows, cols = np.divmod(np.arange(h * w), w)
        x, y = (cols + 0.5) * cw, (rows + 0.5) * ch
        L = 0.35 * min(ch, cw)
        ax.quiver(x - 0.5 * L * d[:, 0], y - 0.5 * L * d[:, 1], L * d[:, 0], L * d[:, 1],
                  angles="xy", scale_units="xy", scale=1.0, color="black", width=0.0025,
                  headwidth=4, headlength=4, headaxislength=3.5)
    ax.set_xlim(0, W)
    ax.set_ylim(H, 0)
    if title:
        ax.set_title(title, fontsize=9)
    # Fixed margins (room on the right for the colour bar's labels, on top for the
    # title) instead of tight_layout and bbox_inches="tight": those lay the figure
    # out and draw it once more, the aerial image included, to measure it.
    fig_h = fig.get_figheight()
    fig.subplots_adjust(left=0.005, right=0.915 if reward is not None else 0.995,
                        bottom=0.05 / fig_h, top=1.0 - (0.4 if title else 0.05) / fig_h)
    buf = io.BytesIO()
    # zlib's fastest level: the aerial image compresses only a little better at the
    # default level, at several times the encoding time
    fig.savefig(buf, format="png", dpi=dpi, pil_kwargs={"compress_level": 1})
    return buf.getvalue()


_STUDY_CACHE: weakref.WeakKeyDictionary[Any, dict[str, Any]] = weakref.WeakKeyDictionary()  # study -> {"image": array, "reference": (f, f)}


def _study_cache(study) -> dict:
    try:
        return _STUDY_CACHE.setdefault(study, {})
    except TypeError:  # not weak-referenceable: no caching
        return {}


def _design_from_ids(M: np.ndarray, trajectory: np.ndarray, psi: np.ndarray) -> RowDesign:
    """``RowDesign(M)`` for ``M = psi[trajectory] (m, k)``, its groups read off the ids.

    Scores of one trajectory are identical rows; two different trajectories may still
    have identical ``psi`` rows (the same walk twice), so the rows of the distinct ids
    are grouped too (:func:`dmirl.linalg.repeated_rows` on ``q`` rows, not ``m``), and
    the groups are exactly those :func:`~dmirl.linalg.repeated_rows` finds for ``M``:
    in order of first occurrence.
    """
    _, first, inverse = np.unique(trajectory, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")  # distinct ids by first occurrence
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    first, inverse = first[order], rank[inverse.ravel()]
    same = repeated_rows(psi[trajectory[first]])
    if same is not None:  # ids with identical rows: one group each
        first, inverse = first[same[0]], same[1][inverse]
    if first.size == trajectory.size:
        return RowDesign.with_repeats(M, None)
    return RowDesign.with_repeats(M, (first, inverse,
                                      np.bincount(inverse, minlength=first.size)))


def refit_summary(study, trajectory, values, *, method: str = "auto", alpha: float = 1e-3,
                  fit_number=None, time_budget: float = 10.0, delta=None) -> dict:
    """One refit for the judge app, from one row per (calibrated) score.

    Parameters
    ----------
    study : object
        With ``mdp`` (the learner's TabularMDP), ``psi`` ((r, k) discounted
        feature sums of the study's trajectories, by trajectory id),
        ``height``, ``width``, ``true_reward`` ((S,) or None) and
        ``image_png`` (PNG bytes or None). Its image and f's floor and roof
        are computed once and cached (weakly) per study object.
    trajectory : (m,) int array
        Trajectory id of every score.
    values : (m,) array
        The scores (calibrated or raw), in the same order.
    method, alpha, fit_number, time_budget, delta
        As for :func:`fit_live`.

    Returns
    -------
    dict with
        ``summary``: strict-JSON page data -- ``fitted``, ``status``,
        ``message``, ``note``, ``method``, ``fit_number``, ``n_scores``,
        ``n_trajectories`` (distinct scored), ``weights``, ``residual_inf``,
        ``rank``, ``reward_min``/``reward_max``, ``f``/``floor``/``roof``,
        ``bounds`` (dict) and ``bounds_text``, ``warnings``, ``skipped``,
        ``timings``; ``png``: bytes or None; ``model``: the fitted DMIRL or None.
    """
    t = np.asarray(trajectory)
    if t.ndim != 1 or (t.size and not np.issubdtype(t.dtype, np.integer)):
        raise ValueError("trajectory: expected a 1-D int array of trajectory ids")
    psi = np.asarray(study.psi, dtype=np.float64)
    if t.size and (t.min() < 0 or t.max() >= psi.shape[0]):
        raise ValueError(f"trajectory: ids must lie in [0, {psi.shape[0]})")
    v = np.asarray(values, dtype=np.float64)
    if v.shape != t.shape:
        raise ValueError(f"values: expected shape {t.shape} (one per score), got {v.shape}")
    cache = _study_cache(study)
    if "image" not in cache:
        png = getattr(study, "image_png", None)
        img = None
        if png:
            from PIL import Image
            img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
        cache["image"] = img
    mdp = study.mdp  # first: an episode study's MDP may extend its true reward
    true_reward = getattr(study, "true_reward", None)
    if true_reward is not None and "reference" not in cache:
        cache["reference"] = study_reference(mdp, true_reward)
    grid = getattr(study, "grid_shape", (study.height, study.width))
    cells = None if grid is None else int(grid[0]) * int(grid[1])
    M = psi[t] if t.size else np.zeros((0, psi.shape[1]))
    design = _design_from_ids(M, t, psi) if t.size else None
    res = fit_live(mdp, None, v, psi=M, design=design,
                   grid_shape=grid if cells == mdp.n_states else None, image=cache["image"],
                   true_reward=true_reward, method=method, alpha=alpha,
                   fit_number=fit_number, time_budget=time_budget, delta=delta,
                   reference=cache.get("reference"),
                   scale_cache=cache.setdefault("scales", {}))
    d = res.to_dict()
    fitted = res.status == "ok"
    png = res.png
    if png is None and cells is not None and cells < mdp.n_states and res.reward is not None:
        # a toy-text grid whose model has an end state beyond the cells: draw the cells
        png = render_reward_png(res.reward[:cells], grid, image=cache["image"],
                                title=res.message)
    est = res.estimator
    summary = {
        "fitted": fitted, "status": res.status, "message": res.message,
        "note": res.message if not fitted else "; ".join(res.warnings),
        "method": res.method, "fit_number": fit_number, "n_scores": res.n_scores,
        "n_trajectories": int(np.unique(t).size),
        "weights": d["coef"], "residual_inf": None if est is None else float(est.residual_),
        "rank": None if est is None else int(est.rank_),
        "reward_min": None if res.reward is None else float(res.reward.min()),
        "reward_max": None if res.reward is None else float(res.reward.max()),
        "f": res.f, "floor": res.floor, "roof": res.roof,
        "bounds": d["bounds"], "bounds_text": d["bounds_text"],
        "warnings": d["warnings"], "skipped": d["skipped"], "timings": d["timings"],
    }
    if fitted and t.size:  # predicted against given scores (the latest 2000), any study
        assert est is not None  # a fit with status "ok" carries its estimator
        last = slice(max(0, t.size - 2000), None)
        ids, where = np.unique(t[last], return_inverse=True)  # each trajectory once
        summary["predicted"] = [float(x) for x in est.predict(psi[ids])[where.ravel()]]
        summary["given"] = [float(x) for x in v[last]]
    return {"summary": summary, "png": png, "model": est}
