"""``dmirl hardness``: the 3-SAT reduction (docs/design.md, "Hardness") from the command line.

``dmirl hardness reduce FILE.cnf`` builds the MDP of a DIMACS formula, looks
for a deterministic policy with mu = 0 (exact search) and a randomised one
(LP), and reports the verdict and the assignment read off the policy.
``dmirl hardness check --n-vars N --n-clauses M --count K`` runs that
equivalence on K random formulas against an independent SAT solver. The
algorithms live in :mod:`dmirl.hardness`; this module parses and prints.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..hardness import (
    assignment_from_policy,
    check_reduction,
    cnf_to_mdp,
    random_3sat,
    read_dimacs,
    target_policy,
)

__all__ = ["register"]


def register(sub) -> None:
    hard = sub.add_parser(
        "hardness", help="the 3-SAT reduction: targeted feature expectations",
        description="Finding a deterministic policy with a given feature expectation is "
                    "NP-hard (reduction from 3-SAT); a randomised one is an LP. "
                    "See docs/theory.md.")
    hsub = hard.add_subparsers(dest="hardness_command", metavar="SUBCOMMAND")
    hard.set_defaults(func=lambda args: (hard.print_help(), 1)[1])

    red = hsub.add_parser(
        "reduce", help="build the MDP of a DIMACS CNF file and search mu = 0",
        description="Build the reduction MDP of FILE.cnf, search a deterministic policy "
                    "with mu = 0 (exact MILP) and a randomised one (occupancy LP), and "
                    "report satisfiability and the assignment read off the policy.")
    red.add_argument("file", type=Path, metavar="FILE.cnf", help="DIMACS CNF formula")
    red.add_argument("--gamma", type=float, default=0.9,
                     help="discount of the reduction MDP, in (0, 1) (default 0.9)")
    red.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                     help="give up the exact search after this many seconds, > 0 (exit "
                          "code 3)")
    red.set_defaults(func=_reduce)

    chk = hsub.add_parser(
        "check", help="compare the reduction with a SAT solver on random formulas",
        description="Generate K random 3-SAT formulas and check, for each, that a "
                    "deterministic policy with mu = 0 exists iff a SAT solver says "
                    "satisfiable, that the read-off assignment satisfies the formula, "
                    "and that the randomised LP always reaches mu = 0.")
    chk.add_argument("--n-vars", type=int, required=True, metavar="N",
                     help="variables per formula, >= 3")
    chk.add_argument("--n-clauses", type=int, required=True, metavar="M",
                     help="clauses per formula, >= 1 (about 4.26 N is the hardest ratio)")
    chk.add_argument("--count", type=int, default=20, metavar="K",
                     help="number of random formulas, >= 1 (default 20)")
    chk.add_argument("--gamma", type=float, default=0.9,
                     help="discount of the reduction MDP, in (0, 1) (default 0.9)")
    chk.add_argument("--seed", type=int, default=0,
                     help="seed of the random formulas, >= 0 (default 0)")
    chk.add_argument("--backend", choices=("auto", "pycosat", "pysat", "dpll"),
                     default="auto", help="independent SAT solver (default: pycosat if "
                                          "installed, else python-sat, else built-in DPLL)")
    chk.set_defaults(func=_check)


def _format_assignment(a: np.ndarray) -> str:
    return " ".join(str(i + 1) if x else str(-(i + 1)) for i, x in enumerate(a)) + " 0"


def _check_gamma(gamma) -> None:
    from ._common import check_open_unit

    check_open_unit(gamma, "--gamma", closed_low=False, why=" for the reduction")


def _read_formula(path: Path):
    """``(clauses, n_vars)`` of a DIMACS file, with one-line errors naming the file."""
    from .. import io as dio

    dio.read_text(path)  # a missing, directory, empty or binary file: named, one line
    clauses, n_vars = read_dimacs(path)
    if not clauses:
        raise dio.FormatError(f"{path}: the formula has no clauses (an empty formula is "
                              "trivially satisfiable: nothing to reduce)")
    return clauses, n_vars


def _reduce(args) -> int:
    from ._common import Stages, check_positive

    _check_gamma(args.gamma)
    if args.time_limit is not None:
        check_positive(args.time_limit, "--time-limit")
    with Stages("hardness reduce", ("read", "build MDP", "exact search (MILP)",
                                    "randomised search (LP)")) as stages:
        stages.next("read")
        clauses, n_vars = _read_formula(args.file)
        stages.next("build MDP")
        mdp, target = cnf_to_mdp(clauses, args.gamma, n_vars)
        print(f"{args.file}: {n_vars} variables, {len(clauses)} clauses")
        print(f"  MDP: {mdp.n_states} states, {mdp.n_actions} actions, "
              f"{mdp.n_features} features, gamma {mdp.gamma:g}; target mu = 0")
        stages.next("exact search (MILP)")
        t0 = time.perf_counter()
        try:
            det = target_policy(mdp, target, deterministic=True, time_limit=args.time_limit)
        except TimeoutError:
            print(f"  deterministic policy with mu = 0: undecided, the exact search hit "
                  f"--time-limit {args.time_limit:g} s")
            return 3
        t1 = time.perf_counter()
        stages.next("randomised search (LP)")
        rnd = target_policy(mdp, target)
        t2 = time.perf_counter()
    if det is None:
        print(f"  deterministic policy with mu = 0: none exists (exact search, "
              f"{t1 - t0:.3f} s) -> UNSATISFIABLE")
    else:
        a = assignment_from_policy(clauses, det, n_vars)
        print(f"  deterministic policy with mu = 0: found ({t1 - t0:.3f} s) -> "
              f"SATISFIABLE")
        print(f"  assignment: {_format_assignment(a)}")
    print(f"  randomised policy with mu = 0: {'found' if rnd is not None else 'none'} "
          f"(LP, {t2 - t1:.3f} s)")
    return 0


def _check(args) -> int:
    from . import UsageError

    if args.n_vars < 3:
        raise UsageError(f"--n-vars: must be an integer >= 3 (3-SAT clauses have three "
                         f"distinct variables), got {args.n_vars}")
    if args.n_clauses < 1:
        raise UsageError(f"--n-clauses: must be an integer >= 1, got {args.n_clauses}")
    if args.count < 1:
        raise UsageError(f"--count: must be an integer >= 1, got {args.count}")
    if args.seed < 0:
        raise UsageError(f"--seed: must be an integer >= 0, got {args.seed}")
    _check_gamma(args.gamma)
    rng = np.random.default_rng(args.seed)
    n_sat = n_bad = 0
    t_det = t_rnd = 0.0
    for i in range(args.count):
        clauses = random_3sat(args.n_vars, args.n_clauses, rng)
        res = check_reduction(clauses, args.gamma, args.n_vars, backend=args.backend)
        n_sat += res.satisfiable
        t_det += res.time_deterministic
        t_rnd += res.time_randomised
        if not res.agrees:
            n_bad += 1
            print(f"  formula {i}: DISAGREEMENT (solver says "
                  f"{'sat' if res.satisfiable else 'unsat'}, policy search "
                  f"{'found' if res.deterministic_found else 'none'}, assignment ok "
                  f"{res.assignment_ok}, randomised {res.randomised_found})")
    print(f"{args.count} random 3-SAT formulas, {args.n_vars} variables, "
          f"{args.n_clauses} clauses (ratio {args.n_clauses / args.n_vars:.2f}), "
          f"gamma {args.gamma:g}")
    print(f"  satisfiable: {n_sat}, unsatisfiable: {args.count - n_sat}")
    print(f"  agreements: {args.count - n_bad}, disagreements: {n_bad}")
    print(f"  time: exact deterministic search {t_det:.3f} s, randomised LP {t_rnd:.3f} s")
    return 0 if n_bad == 0 else 1
