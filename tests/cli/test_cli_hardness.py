"""Tests of the ``dmirl hardness`` door (parsing and printing only)."""

import re

import pycosat
import pytest

from dmirl.cli import main


def _write(path, clauses, n_vars):
    lines = [f"p cnf {n_vars} {len(clauses)}"] + [" ".join(map(str, c)) + " 0"
                                                  for c in clauses]
    path.write_text("c test formula\n" + "\n".join(lines) + "\n")


def test_reduce_satisfiable_prints_a_satisfying_assignment(tmp_path, capsys):
    clauses = [[1, -2, -4], [-2, -3, 4], [2, 3, 1]]
    f = tmp_path / "sat.cnf"
    _write(f, clauses, 4)
    assert main(["hardness", "reduce", str(f)]) == 0
    out = capsys.readouterr().out
    assert "SATISFIABLE" in out and "UNSATISFIABLE" not in out
    assert "MDP: 26 states" in out
    lits = [int(x) for x in out.split("assignment: ")[1].splitlines()[0].split()[:-1]]
    assert all(any(l in lits for l in c) for c in clauses)
    assert "randomised policy with mu = 0: found" in out


def test_reduce_unsatisfiable(tmp_path, capsys):
    # all 8 clauses on 3 variables: unsatisfiable
    clauses = [[a * 1, b * 2, c * 3] for a in (1, -1) for b in (1, -1) for c in (1, -1)]
    assert pycosat.solve(clauses) == "UNSAT"
    f = tmp_path / "unsat.cnf"
    _write(f, clauses, 3)
    assert main(["hardness", "reduce", str(f), "--gamma", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "none exists" in out and "UNSATISFIABLE" in out
    assert "randomised policy with mu = 0: found" in out


def test_reduce_reads_a_file_with_a_byte_order_mark(tmp_path, capsys):
    clauses = [[1, -2, -4], [-2, -3, 4], [2, 3, 1]]
    plain, bom = tmp_path / "plain.cnf", tmp_path / "bom.cnf"
    _write(plain, clauses, 4)
    bom.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    untimed = lambda text: re.sub(r"\d+\.\d+ s\b", "T s", text)  # noqa: E731
    assert main(["hardness", "reduce", str(plain)]) == 0
    expected = untimed(capsys.readouterr().out)
    assert main(["hardness", "reduce", str(bom)]) == 0
    got = capsys.readouterr()
    assert got.err == ""
    assert untimed(got.out.replace(str(bom), str(plain))) == expected
    assert "SATISFIABLE" in got.out and "assignment: " in got.out


def test_reduce_reports_bad_files(tmp_path, capsys):
    f = tmp_path / "bad.cnf"
    f.write_text("p cnf 2 1\n1 q 0\n")
    assert main(["hardness", "reduce", str(f)]) == 2
    assert "expected an integer literal" in capsys.readouterr().err
    assert main(["hardness", "reduce", str(tmp_path / "missing.cnf")]) == 2


@pytest.mark.parametrize("backend", ["auto", "dpll"])
def test_check_reports_zero_disagreements(capsys, backend):
    rc = main(["hardness", "check", "--n-vars", "6", "--n-clauses", "26", "--count", "8",
               "--backend", backend])
    out = capsys.readouterr().out
    assert rc == 0
    assert "8 random 3-SAT formulas" in out and "disagreements: 0" in out


def test_hardness_without_subcommand_prints_help(capsys):
    assert main(["hardness"]) == 1
    assert "reduce" in capsys.readouterr().out
