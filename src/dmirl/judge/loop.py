"""The live loop of ``dmirl judge serve --loop``: refit, then add new items to the pool.

After every ``M`` new scores the process holding the refit lease (the one that
just refitted, :class:`~dmirl.judge.results.Refitter`) adds ``K`` new items to
the pool, so the learner creates trajectories for the judges to score (the
paper's motivation for its hardness section; docs/design.md, "The judge app"):

* ``source=learned``: walks of the policy optimal for the learned reward
  ``R_hat = Phi @ w_hat`` (:func:`dmirl.solve`), epsilon-greedy: in every
  state a uniformly random action with probability ``epsilon`` (default
  :data:`EPSILON`), else the optimal one, so that the walks do not all repeat
  one path;
* ``source=proposed``: one walk of each of :func:`dmirl.proposals.propose_policies`'
  targeted policies, aimed at the directions the scored trajectories cover
  least;
* ``source=both``: half of each (the extra one learned).

The walks start from the MDP's start distribution and have the length of the
study's ordinary items (the median). They are seeded by the serve seed and the
fit number, so the same scores give the same items. Each added item records
its origin (``learned`` or ``proposed``) and the number of the fit it came
from (``fit_id``, the fit number the results page shows; :mod:`dmirl.judge.export`
writes both), and gets ``k`` slots like every ordinary item.

The count of scores is read from the database (the effective scores of the
snapshot the fit used), and the number of rounds done is kept in
``dmirl_state`` (:data:`ROUNDS_KEY`), so with ``--workers N`` the rounds happen
once, in whichever process holds the lease. When the scores jump past several
multiples of ``M`` between two fits, the round adds ``K`` items per multiple
passed. Every process reloads the pool when the number of items in the database
changed (:meth:`LiveLoop.sync`, on every poll of its refit thread).

Episode studies of toy-text environments (Discrete observations, a model that
:func:`~dmirl.integrations.gym.mdp_from_gymnasium` reads: FrozenLake, Taxi,
CliffWalking) get episodes instead of walks: the same policies over the
model's states (observation minus the space's start) are run in the
environment itself, recorded with their frames and returns
(:func:`dmirl.integrations.gym.record`), one episode per item, capped at the
study's ``--max-steps`` (100 when it has none). Box observations (CartPole,
MuJoCo) have no state set to put a policy on, so ``--loop`` refuses them
(:func:`check_loop_study`), as it refuses a Discrete study whose model cannot
be read.

API
---
:func:`parse_loop` (text) -> :class:`LoopSpec`
:func:`loop_policies` (study, model, M, spec, n, rng) -> list of (origin, P)
:func:`loop_items` (study, model, M, spec, n, rng) -> list of (origin, states)
:func:`add_loop_episodes` (storage, study, policies, rng, fit_no, tag) -> int
:class:`LiveLoop` (storage, study, spec, assigner=None, seed=None)
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import sqlalchemy as sa

from ..mdp import solve
from ..trajectories import rollout
from .schema import trajectories_table

__all__ = ["EPSILON", "ROUNDS_KEY", "SPEC_KEY", "SOURCES", "LoopSpec", "LiveLoop", "add_loop_episodes",
           "check_loop_study", "loop_items", "loop_policies", "parse_loop"]

log = logging.getLogger("dmirl.judge")

#: Default exploration of the learned policy's walks (probability of a random action).
EPSILON = 0.1
#: Where the new items come from.
SOURCES = ("learned", "proposed", "both")
#: The ``dmirl_state`` key holding the number of loop rounds done.
ROUNDS_KEY = "loop_rounds"
#: The ``dmirl_state`` key holding the loop's spec (:meth:`LoopSpec.to_text`) the
#: server runs with, empty when it runs none: a client can tell a finished study
#: from one waiting for its next round.
SPEC_KEY = "loop_spec"

_USAGE = "expected every=M,add=K[,source=learned|proposed|both][,epsilon=E]"


@dataclass(frozen=True)
class LoopSpec:
    """What ``--loop`` asked for.

    Attributes
    ----------
    every : int
        Scores between rounds (M >= 1).
    add : int
        Items added per round (K >= 1).
    source : {"learned", "proposed", "both"}
    epsilon : float in [0, 1]
        Exploration of the learned policy's walks.
    """

    every: int
    add: int
    source: str = "learned"
    epsilon: float = EPSILON

    def to_text(self) -> str:
        return f"every={self.every},add={self.add},source={self.source},epsilon={self.epsilon:g}"


def _whole(key, value) -> int:
    try:
        n = int(value)
    except ValueError:
        n = 0
    if str(n) != value.strip() or n < 1:
        raise ValueError(f"--loop: {key}={value}: expected a whole number of at least 1")
    return n


def parse_loop(text: str) -> LoopSpec:
    """Parse ``every=M,add=K[,source=...][,epsilon=E]``; ValueError naming the bad part."""
    if isinstance(text, LoopSpec):
        return text
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    if not parts:
        raise ValueError(f"--loop: {_USAGE}, got {text!r}")
    got = {}
    for part in parts:
        key, eq, value = part.partition("=")
        key, value = key.strip(), value.strip()
        if not eq or not key or not value:
            raise ValueError(f"--loop: {part!r} is not key=value ({_USAGE})")
        if key not in ("every", "add", "source", "epsilon"):
            raise ValueError(f"--loop: unknown part {part!r} (the parts are every, add, "
                             "source and epsilon)")
        if key in got:
            raise ValueError(f"--loop: {key} is given twice")
        got[key] = value
    missing = [k for k in ("every", "add") if k not in got]
    if missing:
        raise ValueError(f"--loop: {' and '.join(missing)} missing ({_USAGE})")
    source = got.get("source", "learned")
    if source not in SOURCES:
        raise ValueError(f"--loop: source={source}: expected one of {', '.join(SOURCES)}")
    eps = EPSILON
    if "epsilon" in got:
        try:
            eps = float(got["epsilon"])
        except ValueError:
            eps = math.nan
        if not 0.0 <= eps <= 1.0:
            raise ValueError(f"--loop: epsilon={got['epsilon']}: expected a number in [0, 1]")
    return LoopSpec(_whole("every", got["every"]), _whole("add", got["add"]), source, eps)


def check_loop_study(config: dict) -> None:
    """ValueError when the study (its configuration) cannot grow by the loop: an episode
    study whose observations are not Discrete (no state set for a policy)."""
    if config.get("kind", "terrain") == "episodes" and config.get("observations") != "discrete":
        raise ValueError(
            f"--loop: {config.get('env_id')} has Box observations, and the loop needs a "
            "Discrete state space with a readable model (toy text: FrozenLake, Taxi, "
            "CliffWalking) to run the learned reward's policy; serve without --loop")


def _item_length(study) -> int:
    lengths = [len(s) for s, g in zip(study.sequences, study.gold_scores) if g is None]
    return max(1, int(np.median(lengths))) if lengths else 12


def loop_policies(study, model, M, spec: LoopSpec, n: int, rng) -> list:
    """The policies of ``n`` new items: a list of ``(origin, P)``, ``P (S, A)`` stochastic.

    Parameters
    ----------
    study : Study
        Its ``mdp`` (the learner's, features ``Phi (S, k)``) makes the policies.
    model : fitted DMIRL or None
        The latest fit; the ``learned`` items need it (None: no learned items).
    M : (m, k) array
        psi of the scored trajectories (rows of the design matrix), for
        :func:`~dmirl.proposals.propose_policies`.
    spec : LoopSpec
    n : int
    rng : Generator
    """
    mdp = study.mdp
    n_learned = {"learned": n, "proposed": 0, "both": (n + 1) // 2}[spec.source]
    learned = None
    if model is not None:
        _, pol = solve(mdp, model.reward(mdp.features))
        A = mdp.n_actions
        learned = np.full((mdp.n_states, A), spec.epsilon / A)
        learned[np.arange(mdp.n_states), np.asarray(pol, dtype=np.int64)] += 1.0 - spec.epsilon
    out = [("learned", learned)] * n_learned if learned is not None else []
    n_proposed = n - n_learned
    if n_proposed:
        from ..active import propose_policies

        try:
            policies, _ = propose_policies(mdp, np.asarray(M, dtype=np.float64), n_proposed,
                                           rng=rng)
            out += [("proposed", np.asarray(p, dtype=np.float64)) for p in policies]
        except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
            # the occupancy LP can fail on a large MDP: the round still adds its items
            log.warning("loop: propose_policies failed (%s); learned walks instead", exc)
            if learned is not None:
                out += [("learned", learned)] * n_proposed
    return out


def loop_items(study, model, M, spec: LoopSpec, n: int, rng) -> list:
    """``n`` new terrain walks (arguments as for :func:`loop_policies`).

    Returns
    -------
    list of ``(origin, states)`` with ``states`` an ``(length,)`` int array.
    """
    length = _item_length(study)
    return [(origin, np.asarray(rollout(study.mdp, P, 1, length, rng=rng)[0], dtype=np.int64))
            for origin, P in loop_policies(study, model, M, spec, n, rng)]


def add_loop_episodes(storage, study, policies, rng, fit_no: int, tag: str) -> int:
    """Run and record one episode per ``(origin, P)`` of ``policies`` in a toy-text
    episode study's environment (frames, returns) and add them; the number added.

    The state of observation ``o`` is ``o - start`` (the Discrete space's start), the
    row of ``P`` the action is drawn from.
    """
    from ..integrations.gym import record
    from .episode_store import EpisodeRecords
    from .episode_study import episode_rows, make_env

    cfg = study.config
    s0, Phi = int(cfg.get("start_state") or 0), study.Phi
    env = make_env(cfg["env_id"], cfg.get("env_kwargs"))
    records = EpisodeRecords(storage)
    added = 0
    try:
        for j, (origin, P) in enumerate(policies):

            def act(obs, P=P):
                return int(rng.choice(P.shape[1], p=P[int(np.asarray(obs).ravel()[0]) - s0]))

            def phi(obs):
                return Phi[int(np.asarray(obs).ravel()[0]) - s0]

            episodes, frames = record(env, act, 1, feature_fn=phi, gamma=study.gamma,
                                      rng=int(rng.integers(2**31)),
                                      max_steps=cfg.get("max_steps") or 100)
            states, rows = episode_rows(episodes, frames, 0, 1, s0)
            added += records.add_items(storage, [f"{origin}-{tag}-{j}"], states, rows,
                                       origin=origin, fit_id=int(fit_no))
    finally:
        env.close()
    return added


def round_due(storage, n_scores: int) -> bool:
    """Whether the served loop (:data:`SPEC_KEY`) owes a round at ``n_scores`` effective
    scores; False when the server runs no loop."""
    text = storage.state(SPEC_KEY, "") or ""
    if not text:
        return False
    done = int(storage.state(ROUNDS_KEY, "0") or 0)
    return int(n_scores) // parse_loop(text).every > done


def _n_items(storage) -> int:
    with storage.reader.connect() as conn:
        return int(conn.execute(sa.select(sa.func.count()).select_from(
            trajectories_table)).scalar())


class LiveLoop:
    """The loop of one server process (hooks of its :class:`~dmirl.judge.results.Refitter`).

    Parameters
    ----------
    storage : Storage
    study : Study
    spec : LoopSpec or str
    assigner : Assigner, optional
        Gets the reloaded pool's psi and quota on :meth:`sync`.
    seed : int, optional
        Joins the fit number in the seed of the new walks.
    """

    def __init__(self, storage, study, spec, assigner=None, seed=None):
        self.storage, self.study, self.assigner = storage, study, assigner
        self.spec = parse_loop(spec)
        self.seed = 0 if seed is None else int(seed)
        check_loop_study(study.config)
        if study.kind == "episodes" and study.mdp.n_actions == 1:
            raise ValueError(f"--loop: {study.config['env_id']}'s model cannot be read "
                             "(dmirl.integrations.gym.mdp_from_gymnasium), so there is no "
                             "policy to run for the learned reward; serve without --loop")

    def n_items(self) -> int:
        """Items in the database (ordinary and gold)."""
        return _n_items(self.storage)

    def sync(self) -> bool:
        """Reload the pool if the database has items this process has not loaded."""
        if self.n_items() == len(self.study.sequences):
            return False
        self.study.reload_trajectories()
        if self.assigner is not None:
            self.assigner.psi = np.asarray(self.study.psi, dtype=np.float64)
            if not self.study.config.get("tasks_per_judge"):
                # the share grows with the pool (never shrinks under a judge)
                self.assigner.quota = max(self.assigner.quota, self.study.quota())
        return True

    def after_fit(self, snap, fit_no: int, model) -> int:
        """After fit ``fit_no`` on ``snap`` (called under the refit lease): add the items
        the rounds due ask for; the number added."""
        self.sync()
        due = int(snap.value.size) // self.spec.every
        done = int(self.storage.state(ROUNDS_KEY, "0") or 0)
        if due <= done:
            return 0
        if model is None and self.spec.source != "proposed":
            return 0  # no fit yet (too few scores): the round waits for one
        n = self.spec.add * (due - done)
        ids = np.asarray(snap.trajectory, dtype=np.int64)
        M = self.study.psi[np.unique(ids)] if ids.size else np.zeros((0, self.study.Phi.shape[1]))
        rng = np.random.default_rng([self.seed, int(fit_no)])
        if self.study.kind == "episodes":
            pols = loop_policies(self.study, model, M, self.spec, n, rng)
            n_added = add_loop_episodes(self.storage, self.study, pols, rng, fit_no,
                                        f"f{fit_no}-r{due}")
            self.storage.set_state(ROUNDS_KEY, str(due))
            self.sync()
            return n_added
        items = loop_items(self.study, model, M, self.spec, n, rng)
        for origin in ("learned", "proposed"):
            seqs = [s for o, s in items if o == origin]
            if seqs:
                self.storage.add_trajectories(
                    [f"{origin}-f{fit_no}-r{due}-{i}" for i in range(len(seqs))], seqs,
                    origin=origin, fit_id=int(fit_no))
        self.storage.set_state(ROUNDS_KEY, str(due))
        self.sync()
        log.info("loop: fit #%d on %d scores added %d items (%s)", fit_no, snap.value.size,
                 len(items), self.spec.source)
        return len(items)
