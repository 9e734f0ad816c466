"""``dmirl compare``: a door onto the method-comparison protocol (stand-in terrain, quick runs)."""

import csv
import json

import pytest

from dmirl._outdir import MARKER, read_marker
from dmirl.cli import main


@pytest.fixture
def stand_in(install_stand_in):
    return install_stand_in()


def test_quick_compare_writes_table_plots_and_csv(stand_in, tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main(["compare", "--quick", "--trials", "1", "--terrain", "yell-meadow",
                 "--out", str(out)])
    assert code == 0
    with open(out / "compare.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    methods = {r["method"] for r in rows}
    assert methods == {"DM-IRL l2", "DM-IRL lasso", "MaxEnt IRL", "MaxEnt top 25%",
                       "Bradley-Terry", "ordinal"}
    assert {r["protocol"] for r in rows} == {"noise", "bins", "transfer"}
    assert {r["trial"] for r in rows} == {"0"}
    for name in ("noise.png", "bins.png", "transfer.png", "compare.md"):
        assert (out / name).stat().st_size > 0
    meta = json.loads((out / "compare.json").read_text())
    assert set(meta["method_fits"]) == methods and meta["info"]["load_average_before"]
    text = capsys.readouterr().out
    assert "runs in" in text and "ms per fit" in text and "best:" in text
    assert set(stand_in) == {"yell-meadow"}
    # a second run replaces the previous compare output
    assert main(["compare", "--quick", "--trials", "1", "--protocol", "bins",
                 "--method", "Bradley-Terry", "--out", str(out)]) == 0
    with open(out / "compare.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {(r["protocol"], r["method"]) for r in rows} == {("bins", "Bradley-Terry")}
    assert not (out / "noise.png").exists()


def test_refuses_a_directory_that_is_not_a_compare_output(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["compare", "--quick", "--out", str(tmp_path)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (tmp_path / "notes.txt").read_text() == "mine"


_SMALL = ["compare", "--quick", "--trials", "1", "--protocol", "bins", "--method",
          "Bradley-Terry"]


@pytest.fixture
def no_work(monkeypatch):
    """Any comparison run fails the test: --out must be refused before the work."""
    import dmirl.experiments.protocols.method_comparison as C

    def run_compare(*a, **k):
        raise AssertionError("the comparison ran before --out was checked")

    monkeypatch.setattr(C, "run_compare", run_compare)


def test_foreign_directory_is_refused_before_any_work_unless_forced(stand_in, tmp_path, tree,
                                                                    fails, monkeypatch):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    before = tree.snapshot(tmp_path)
    with monkeypatch.context() as m:
        m.setattr("dmirl.experiments.protocols.method_comparison.run_compare",
                  lambda *a, **k: pytest.fail("the comparison ran before --out was checked"))
        fails([*_SMALL, "--out", out], "--out", "not empty", "notes.txt", "--force")
    assert tree.snapshot(tmp_path) == before
    for flag in ("--force", "--overwrite"):
        (out / "notes.txt").write_text("mine")
        assert main([*_SMALL, "--out", str(out), flag]) == 0
        assert sorted(p.name for p in out.iterdir()) == sorted(
            [MARKER, "bins.png", "compare.csv", "compare.json", "compare.md"])
        assert read_marker(out)["command"] == "compare"
    assert tree.leftovers(tmp_path) == []


def test_other_commands_directories_and_the_current_one_are_refused(tmp_path, no_work, fails,
                                                                    monkeypatch, learn_inputs):
    _, argv = learn_inputs
    learned = tmp_path / "learned"
    assert main(argv + ["--out", str(learned)]) == 0
    fails([*_SMALL, "--out", learned], "--out", "written by 'dmirl learn'", "--force")
    (tmp_path / "file").write_text("x")
    fails([*_SMALL, "--out", tmp_path / "file"], "--out", "is a file")
    fails([*_SMALL, "--out", tmp_path / "file" / "sub"], "--out", "is a file")
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.chdir(empty)
    fails([*_SMALL, "--out", ".", "--force"], "--out", "current directory")
    assert list(empty.iterdir()) == []


@pytest.mark.parametrize("error", [ValueError("injected failure"),
                                   OSError(28, "No space left on device", "bins.png")])
def test_failure_while_writing_leaves_out_byte_for_byte(stand_in, tmp_path, tree, fails,
                                                       monkeypatch, error):
    import dmirl.experiments.protocols.method_comparison as C

    out = tmp_path / "cmp"
    assert main([*_SMALL, "--out", str(out)]) == 0
    before = tree.snapshot(tmp_path)

    def boom(*a, **k):
        raise error

    monkeypatch.setattr(C, "plot_protocol", boom)
    line = fails([*_SMALL, "--out", out], "injected" if isinstance(error, ValueError)
                 else "No space left on device")
    if isinstance(error, OSError):
        assert "--out" in line and "nothing was changed" in line
    fails([*_SMALL, "--out", tmp_path / "new" / "cmp"])  # a new nested --out: not made
    assert tree.snapshot(tmp_path) == before and tree.leftovers(tmp_path) == []


@pytest.mark.parametrize("args,msg", [
    (["--trials", "0"], "--trials"),
    (["--protocol", "fig9"], "unknown"),
    (["--method", "SVM"], "unknown"),
    (["--config", "nope"], "unknown comparison"),
])
def test_bad_options_are_usage_errors(tmp_path, capsys, args, msg):
    assert main(["compare", *args, "--out", str(tmp_path / "o")]) == 2
    assert msg in capsys.readouterr().err
