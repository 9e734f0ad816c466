"""What the judge app's live loop is worth: f against the number of scores, per arm.

    python benchmarks/bench_loop.py                       # 10 seeds, every task
    python benchmarks/bench_loop.py --seeds 2 --tasks terrain-small,frozenlake

One synthetic judge (the project's judge model, :func:`dmirl.judge.simulate.synthetic_value`:
multiplicative noise ``eta``, no bias, put on the scale's nearest value) scores 30
items through the HTTP API of a real ``dmirl judge serve`` (SQLite, 127.0.0.1), one
server per arm and seed, each on its own copy of the same study (the same pool of
random items, the same map from true score to scale: the pool's lowest true score
to the scale's bottom, its highest to the top, as ``judge simulate`` does):

* ``random``: the app's default order, uniformly random over the fixed pool;
* ``active``: ``--strategy dmirl.active:DOptimal`` over the fixed pool (greedy
  D-optimal design on psi; the other rules of :mod:`dmirl.active` need a
  ``CandidatePool`` with the MDP and a ``BayesianDMIRL``, which the app's
  strategy hook does not hand them, so they fall back to random order there);
* ``loop``: ``--loop every=5,add=5,source=learned`` with the strategy
  :class:`NewestFirst` (the loop's newest items first, so that a judge scores what
  the loop made; the pool's random items in id order, which is a random order as
  they are i.i.d.). The judge waits after every 5th score until the loop's round
  for it is in the database, as a person would (a person takes longer per item
  than a refit);
* ``proposed``: the same with ``source=proposed``: the loop's walks follow
  :func:`dmirl.proposals.propose_policies`' policies, aimed at the feature directions
  the scored walks cover least, instead of the learned reward's policy.

After the run the study is exported (:func:`dmirl.judge.export.export_study`, what
``dmirl judge export --out --psi`` writes) and, for each
budget n (5, 10, 20, 30), the first n scores are fitted with ``dmirl learn``'s
defaults (:func:`dmirl.estimators.recommended_estimator`) and scored with f
(:func:`dmirl.learning_score`) against the true reward: the terrain's cell reward,
or the toy-text environment's reward on entering a state.

Tasks: ``terrain-small`` (yell-road, the 5 named features, 60 random walks of 50
states), ``terrain-expanded`` (the same walks, the expanded pool through its exact
Gram factor, :func:`dmirl.experiments.protocols.active_selection.scaled_gram_factor`,
1,350 columns), ``frozenlake`` (FrozenLake 8x8 slippery, 40 random episodes of at
most 100 steps, one-hot features). (CliffWalking's random episodes differ, but its
reward is no state reward, -100 for a step into the cliff, which lands on the start,
so a study of it has no true reward over the states and no f; Taxi's depends on the
action.)

Output: a table of the mean f per arm and budget with t 95% intervals over seeds,
and per task the paired difference "loop at 10 minus random at 30" with its paired
t 95% interval; ``loop.csv`` (one row per task, arm, seed, budget), ``loop.json``
(the table, the paired differences, every run, timings, load) and ``loop.png`` in
``--out``, rewritten after every seed (so a run stopped early leaves the seeds done).
``--combine DIR...`` merges the runs of processes that ran different tasks.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BUDGETS = (5, 10, 20, 30)
ARMS = ("random", "active", "loop", "proposed")
LOOP_ARMS = {"loop": "learned", "proposed": "proposed"}  # arm: the loop's source
TASKS = ("terrain-small", "terrain-expanded", "frozenlake")
LOOP_EVERY, LOOP_ADD = 5, 5


# ---------------------------------------------------------------------------
# statistics (pure; tests/benchmarks/test_bench_loop.py)


def t_interval(x, level: float = 0.95) -> tuple[float, float, float]:
    """Mean of ``x`` (n,) and its Student-t interval ``(mean, lo, hi)``; NaNs dropped.

    One value (or none) has no interval: ``lo = hi = nan``.
    """
    from scipy import stats

    x = np.asarray(x, dtype=np.float64).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    m = float(x.mean())
    if x.size < 2:
        return m, float("nan"), float("nan")
    half = float(stats.t.ppf(0.5 + level / 2, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size))
    return m, m - half, m + half


def paired_interval(a, b, level: float = 0.95) -> tuple[float, float, float]:
    """Mean of the paired differences ``a - b`` (seed by seed) and its t interval.

    Parameters
    ----------
    a, b : (n,) arrays
        One value per seed each; a pair with a NaN is dropped.
    """
    a, b = np.asarray(a, dtype=np.float64).ravel(), np.asarray(b, dtype=np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"paired_interval: a and b need one value per seed each, got "
                         f"{a.shape} and {b.shape}")
    return t_interval(a - b, level)


# ---------------------------------------------------------------------------
# the loop arm's strategy (loaded by the server: --strategy bench_loop:NewestFirst)


class NewestFirst:
    """The unscored candidates with the highest trajectory id first.

    The app hands a strategy the claimable trajectories in id order, followed by
    the scored ones (:meth:`dmirl.judge.assignment.Assigner._order`), so the last
    unscored rows are the newest items: the ones the live loop just added.
    """

    def select(self, pool, scored, model, b, rng):
        n = np.asarray(pool).shape[0]
        free = np.setdiff1d(np.arange(n), np.asarray(scored, dtype=np.int64))
        return free[::-1][: int(b)]


# ---------------------------------------------------------------------------
# studies


def _python_env():
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    paths = [str(ROOT / "src"), str(ROOT / "benchmarks")]
    if env.get("PYTHONPATH"):
        paths.append(env["PYTHONPATH"])
    env["PYTHONPATH"] = os.pathsep.join(paths)
    return env


def _dmirl(*args, log=None):
    out = open(log, "ab") if log else subprocess.DEVNULL
    try:
        subprocess.run([sys.executable, "-m", "dmirl", *args], check=True, stdout=out,
                       stderr=out, env=_python_env())
    finally:
        if log:
            out.close()


_COMMON = ("-k", "1", "--judges", "1", "--min-view", "0", "--tasks-per-judge", "30",
           "--gold-rate", "0")


def make_study(task: str, db: Path, seed: int, gram=None, log=None) -> None:
    """The base study of ``task`` for ``seed`` at ``db`` (the arms copy it)."""
    if task in ("terrain-small", "terrain-expanded"):
        _dmirl("judge", "init", "--terrain", "yell-road", "--trajectories", "60", "--length",
               "50", "--seed", str(seed), *_COMMON, "--db", str(db), log=log)
        if task == "terrain-expanded":
            _expanded(db, gram)
    elif task == "frozenlake":
        _dmirl("judge", "init", "--env", "FrozenLake-v1", "--env-kwargs",
               '{"map_name": "8x8", "is_slippery": true}', "--episodes", "40",
               "--max-steps", "100", "--seed", str(seed), *_COMMON, "--db", str(db), log=log)
    else:
        raise ValueError(f"--tasks: unknown task {task!r} (one of {', '.join(TASKS)})")


def _expanded(db: Path, gram) -> None:
    """Replace the small study at ``db`` by the same walks on the expanded pool."""
    from dmirl.judge.storage import Storage
    from dmirl.judge.study import Study, new_study

    small = db.with_suffix(".small.sqlite")
    db.rename(small)
    st = Storage(str(small))
    s = Study(st)
    cfg = s.config
    out = Storage(str(db), create=True)
    new_study(out, image=s.image_array(), features=gram, height=s.height, width=s.width,
              cell=s.cell, gamma=s.gamma, scale=s.scale, k=1, true_reward=s.true_reward,
              terrain_name=cfg.get("terrain_name"), tasks_per_judge=30, min_view=0.0,
              gold_rate=0.0)
    out.add_trajectories(list(s.ext_ids), [list(q) for q in s.sequences])
    out.add_judge("judge-1")
    st.close()
    out.close()
    small.unlink()


# ---------------------------------------------------------------------------
# one arm: a server, a judge, an export


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Server:
    def __init__(self, db, args, log):
        import httpx

        self.port = _free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.out = open(log, "ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "dmirl", "judge", "serve", "--db", str(db), "--port",
             str(self.port), "--access-log", "off", *args],
            stdout=self.out, stderr=self.out, env=_python_env())
        t0 = time.time()
        while time.time() - t0 < 120:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}; see {log}")
            try:
                if httpx.get(self.base + "/", timeout=2).status_code == 401:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        self.stop()
        raise RuntimeError(f"server did not come up; see {log}")

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self.out.close()


def _arm_args(arm: str, seed: int) -> list:
    args = ["--seed", str(seed)]
    if arm == "active":
        args += ["--strategy", "dmirl.active:DOptimal"]
    elif arm in LOOP_ARMS:
        args += ["--loop", f"every={LOOP_EVERY},add={LOOP_ADD},source={LOOP_ARMS[arm]}",
                 "--strategy", "bench_loop:NewestFirst"]
    return args


def run_judge(st, base, budget, v_range, eta, rng, loop: bool, timeout=1200.0) -> dict:
    """One synthetic judge scores ``budget`` items through the server at ``base``."""
    from dmirl.judge.client import JudgeClient
    from dmirl.judge.loop import ROUNDS_KEY
    from dmirl.judge.protocol_store import ProtocolRecords
    from dmirl.judge.simulate import synthetic_value, true_item_scores
    from dmirl.judge.study import Study

    study = Study(st)
    v, _ = true_item_scores(study, st)
    rec = ProtocolRecords(st)
    jid, token = st.add_judge("bench-judge")
    c = JudgeClient(base, token, timeout=60.0).login()
    c.post("/api/consent", {"agree": True})
    n, waited, clipped = 0, 0.0, 0
    t_end = time.time() + timeout
    try:
        while n < budget and time.time() < t_end:
            if loop and n and n % LOOP_EVERY == 0:
                t0 = time.time()  # a person is slower than a refit: wait for the round
                while int(st.state(ROUNDS_KEY, "0") or 0) < n // LOOP_EVERY \
                        and time.time() < t_end:
                    time.sleep(0.2)
                waited += time.time() - t0
            status, d = c.next()
            if status != 200:
                raise RuntimeError(f"next: {status} {d}")
            state = d.get("state")
            if state == "empty":
                time.sleep(0.2)
                continue
            if state in ("done", "failed", "closed", "paused", "full") or "task" not in d:
                break
            task_id = d["task"]["task_id"]
            tid = rec.claim_for_task(jid, task_id)[0]
            if tid >= v.size:  # an item the loop added
                study.reload_trajectories()
                v, _ = true_item_scores(study, st)
            clipped += bool(v[tid] > v_range[1] or v[tid] < v_range[0])
            value = synthetic_value(v[tid], v_range=v_range, scale=study.scale, eta=eta,
                                    slope=1.0, offset=0.0, bins=None, rng=rng)
            status, ack, _, _ = c.score(task_id, value)
            if status != 200:
                raise RuntimeError(f"score: {status} {ack}")
            n += 1
    finally:
        c.close()
    return {"n_scores": n, "waited_s": waited, "clipped": clipped}


def learning_curve(study, psi, values, budgets) -> list:
    """f of ``dmirl learn``'s default fit on the first n scores, for each n of ``budgets``.

    Parameters
    ----------
    psi : (r, k) array
        psi of the scored items, in the scores' order (``export --psi``).
    values : (r,) array
    """
    from dmirl import learning_score
    from dmirl.estimators import recommended_estimator

    mdp, R = study.mdp, study.true_reward
    out = []
    for n in budgets:
        if n > len(values):
            out.append(float("nan"))
            continue
        est = recommended_estimator(mdp.features, n)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # few scores for many features: expected
            est.fit(psi[:n], values[:n])
            out.append(float(learning_score(mdp, R, est.reward(mdp.features))))
    return out


def run_arm(task, arm, base_db, work: Path, seed, budgets, eta) -> dict:
    from dmirl.judge.export import export_study
    from dmirl.judge.simulate import true_item_scores
    from dmirl.judge.storage import Storage
    from dmirl.judge.study import Study

    db = work / f"{task}-{seed}-{arm}.sqlite"
    shutil.copy(base_db, db)
    log = work / f"{task}-{seed}-{arm}.log"
    st = Storage(str(db))
    study0 = Study(st)
    v0, _ = true_item_scores(study0, st)
    v_range = (float(v0.min()), float(v0.max()))
    t0 = time.time()
    server = _Server(db, _arm_args(arm, seed), log)
    try:
        got = run_judge(st, server.base, max(budgets), v_range, eta,
                        np.random.default_rng([seed, 7]), loop=(arm in LOOP_ARMS))
    finally:
        server.stop()
    t_run = time.time() - t0
    scores, psi = work / f"{task}-{seed}-{arm}.csv", work / f"{task}-{seed}-{arm}.psi.npy"
    export_study(st, scores, psi=psi)  # what dmirl judge export --out --psi writes
    with open(scores) as fh:
        rows = list(csv.DictReader(fh))
    values = np.array([float(r["score"]) for r in rows])
    origins = [r["origin"] for r in rows]
    P = np.load(psi)
    study = Study(st)
    f = learning_curve(study, P, values, budgets)
    st.close()
    return {"task": task, "arm": arm, "seed": seed, "f": f, "n_scores": got["n_scores"],
            "loop_items_scored": int(sum(o != "random" for o in origins)),
            "n_items": len(study.sequences), "clipped": got["clipped"],
            "n_distinct_scores": int(np.unique(values).size),
            "waited_s": round(got["waited_s"], 2), "run_s": round(t_run, 2)}


# ---------------------------------------------------------------------------
# tables and figure


def summarise(results, budgets) -> dict:
    """Per task: mean f and t interval per arm and budget, and the paired differences."""
    out = {}
    for task in dict.fromkeys(r["task"] for r in results):
        rs = [r for r in results if r["task"] == task]
        seeds = sorted({r["seed"] for r in rs})
        f = {arm: np.array([[np.nan] * len(budgets) if not [r for r in rs if r["arm"] == arm
                                                              and r["seed"] == s]
                            else next(r["f"] for r in rs if r["arm"] == arm
                                      and r["seed"] == s) for s in seeds])
             for arm in ARMS if any(r["arm"] == arm for r in rs)}
        table = {arm: {str(n): t_interval(F[:, j]) for j, n in enumerate(budgets)}
                 for arm, F in f.items()}
        paired = {}
        j = {n: i for i, n in enumerate(budgets)}
        for arm in ("loop", "proposed", "active"):
            if arm in f and "random" in f and 10 in j and 30 in j:
                paired[f"{arm}@10 - random@30"] = paired_interval(f[arm][:, j[10]],
                                                                 f["random"][:, j[30]])
        for n in (10, 30):  # the same budget: does the arm's order beat random's?
            for arm in ("loop", "proposed", "active"):
                if arm in f and "random" in f and n in j:
                    paired[f"{arm}@{n} - random@{n}"] = paired_interval(f[arm][:, j[n]],
                                                                       f["random"][:, j[n]])
        out[task] = {"seeds": seeds, "table": table, "paired": paired}
    return out


def _fmt(m, lo, hi) -> str:
    if not np.isfinite(lo):
        return f"{m:.3f}"
    return f"{m:.3f} [{lo:.3f}, {hi:.3f}]"


def markdown(summary, budgets) -> str:
    lines = []
    for task, s in summary.items():
        lines += [f"**{task}** ({len(s['seeds'])} seeds): mean f [t 95% interval]", "",
                  "| arm | " + " | ".join(f"{n} scores" for n in budgets) + " |",
                  "|---|" + "---|" * len(budgets)]
        for arm, row in s["table"].items():
            lines.append(f"| {arm} | " + " | ".join(_fmt(*row[str(n)]) for n in budgets) + " |")
        lines.append("")
        for name, (m, lo, hi) in s["paired"].items():
            lines.append(f"- {name}: {_fmt(m, lo, hi)} (paired over seeds)")
        lines.append("")
    return "\n".join(lines)


def figure(summary, budgets, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(summary)
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.6 * len(tasks), 3.2), squeeze=False)
    colors = {"random": "0.45", "active": "tab:blue", "loop": "tab:red",
              "proposed": "tab:orange"}
    for ax, task in zip(axes[0], tasks):
        for arm, row in summary[task]["table"].items():
            m = np.array([row[str(n)][0] for n in budgets])
            lo = np.array([row[str(n)][1] for n in budgets])
            hi = np.array([row[str(n)][2] for n in budgets])
            ax.plot(budgets, m, "o-", color=colors[arm], label=arm)
            ax.fill_between(budgets, lo, hi, color=colors[arm], alpha=0.15)
        means = [row[str(n)][0] for row in summary[task]["table"].values() for n in budgets]
        ax.set_ylim(max(-0.02, np.nanmin(means) - 0.15), 1.02)  # f is in [0, 1]
        ax.set_title(f"{task} ({len(summary[task]['seeds'])} seeds)", fontsize=9)
        ax.set_xlabel("scores")
        ax.set_xticks(budgets)
    axes[0][0].set_ylabel("f, mean and t 95% interval")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0,
                    help="seeds first-seed, ..., first-seed + seeds - 1 (to split a run)")
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--arms", default=",".join(ARMS))
    ap.add_argument("--budgets", default=",".join(map(str, BUDGETS)))
    ap.add_argument("--eta", type=float, default=0.25, help="multiplicative noise of the judge")
    ap.add_argument("--out", default=str(ROOT / "docs" / "results_loop"))
    ap.add_argument("--work", default=None, help="keep the studies and logs here")
    ap.add_argument("--combine", nargs="+", metavar="DIR",
                    help="run nothing: merge the loop.json of these runs (e.g. the tasks "
                         "run in two processes) into --out")
    args = ap.parse_args(argv)
    if args.combine:
        return combine([Path(d) for d in args.combine], Path(args.out))
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    arms = [a.strip() for a in args.arms.split(",") if a.strip()]
    budgets = [int(b) for b in args.budgets.split(",")]
    bad = [t for t in tasks if t not in TASKS] + [a for a in arms if a not in ARMS]
    if bad:
        ap.error(f"unknown tasks/arms {bad}")
    if max(budgets) > 30:
        ap.error("--budgets: at most 30 (the studies' share per judge)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(args.work or tempfile.mkdtemp(prefix="bench-loop-"))
    work.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()
    print(f"load average before: {load0}; work dir {work}", flush=True)
    gram = None
    if "terrain-expanded" in tasks:
        from dmirl.experiments.protocols.active_selection import scaled_gram_factor
        from dmirl.terrain import load

        gram = scaled_gram_factor(load("yell-road").features("expanded"))
    results, t_start, timing = [], time.time(), {}
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        for task in tasks:
            t0 = time.time()
            base = work / f"{task}-{seed}.sqlite"
            make_study(task, base, seed, gram, log=work / f"{task}-{seed}-init.log")
            timing.setdefault(f"{task} init", []).append(time.time() - t0)
            for arm in arms:
                t1 = time.time()
                r = run_arm(task, arm, base, work, seed, budgets, args.eta)
                timing.setdefault(f"{task} {arm}", []).append(time.time() - t1)
                results.append(r)
                print(f"seed {seed} {task:16s} {arm:6s} f = "
                      + " ".join(f"{x:.3f}" for x in r["f"])
                      + f"  (loop items scored {r['loop_items_scored']}, distinct scores "
                        f"{r['n_distinct_scores']}, clipped {r['clipped']}, waited "
                        f"{r['waited_s']:.1f} s, {time.time() - t1:.0f} s)", flush=True)
        summary = summarise(results, budgets)  # written after every seed: a partial run
        _write(out, results, summary, budgets, args, load0, timing, time.time() - t_start)
    print()
    print(markdown(summary, budgets))
    print(f"total {time.time() - t_start:.0f} s; load average after: {os.getloadavg()}")


def combine(dirs, out: Path) -> None:
    """Merge the runs of several ``loop.json`` files into ``out`` (a task, arm and seed
    that two of them ran is taken from the first)."""
    infos = [json.loads((d / "loop.json").read_text()) for d in dirs]
    budgets = infos[0]["budgets"]
    results, seen = [], set()
    for r in (r for info in infos for r in info["runs"]):
        if (r["task"], r["arm"], r["seed"]) not in seen:  # a seed two runs both did
            seen.add((r["task"], r["arm"], r["seed"]))
            results.append(r)
    summary = summarise(results, budgets)
    out.mkdir(parents=True, exist_ok=True)
    timing: dict = {}
    for info in infos:
        for k, v in info["timing_median_s"].items():
            timing.setdefault(k, []).append(v)
    args = argparse.Namespace(seeds=max(len(s["seeds"]) for s in summary.values()),
                              tasks=",".join(summary), eta=infos[0]["eta"])
    _write(out, results, summary, budgets, args, tuple(infos[0]["load_before"]), timing,
           max(info["total_s"] for info in infos))
    print(markdown(summary, budgets))


def _write(out, results, summary, budgets, args, load0, timing, total):
    with open(out / "loop.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["task", "arm", "seed", "scores", "f", "loop_items_scored",
                    "n_distinct_scores", "clipped"])
        for r in results:
            for n, f in zip(budgets, r["f"]):
                w.writerow([r["task"], r["arm"], r["seed"], n, f"{f:.6f}",
                            r["loop_items_scored"], r["n_distinct_scores"], r["clipped"]])
    info = {"command": "python benchmarks/bench_loop.py " + " ".join(
        f"--{k} {v}" for k, v in (("seeds", args.seeds), ("tasks", args.tasks),
                                  ("eta", args.eta))),
            "budgets": budgets, "eta": args.eta, "loop": f"every={LOOP_EVERY},add={LOOP_ADD},"
            "source=learned (arm loop) or source=proposed (arm proposed)", "summary": summary, "runs": results,
            "timing_median_s": {k: float(np.median(v)) for k, v in timing.items()},
            "total_s": round(total, 1), "load_before": load0, "load_after": os.getloadavg()}
    (out / "loop.json").write_text(json.dumps(info, indent=1))
    figure(summary, budgets, out / "loop.png")


if __name__ == "__main__":
    main()
