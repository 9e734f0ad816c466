"""Every command that writes --out writes all of it or none of it (issue 9)."""

import json

import numpy as np
import pytest
from PIL import Image

from dmirl import io as dio
from dmirl._outdir import MARKER
from dmirl.cli import core as cli_core
from dmirl.cli import main
from dmirl.terrain import labels as L
from dmirl.terrain import procedural as P

# --------------------------------------------------------------------------- learn


def test_learn_rerun_replaces_the_directory_whole_no_stale_policy(tree, learn_inputs, tmp_path,
                                                                   capsys):
    d, argv = learn_inputs
    out = tmp_path / "out"
    assert main(argv + ["--grid", "4x5", "--out", str(out)]) == 0
    assert (out / "policy.csv").exists()
    # the case: a second run without a grid left the first run's policy.csv behind
    assert main(argv + ["--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [MARKER, "weights.csv", "reward.csv", "report.json", "report.txt"])
    assert json.loads((out / MARKER).read_text())["command"] == "learn"
    assert tree.leftovers(tmp_path) == []


@pytest.mark.parametrize("extra, names", [
    (["--bounds", "--grid", "4x5", "--delta", "-1"], ["--delta", "-1"]),
    (["--bounds", "--grid", "4x5", "--delta", "nan"], ["--delta", "nan"]),
    (["--gamma", "1"], ["--gamma", "[0, 1)"]),
    (["--grid", "3x3"], ["--grid", "9 cells"]),
])
def test_learn_failed_validation_leaves_out_untouched(tree, learn_inputs, tmp_path, fails, extra,
                                                      names):
    d, argv = learn_inputs
    out = tmp_path / "out"
    assert main(argv + ["--grid", "4x5", "--out", str(out)]) == 0
    before = tree.snapshot(out)
    fails(argv + extra + ["--out", out], *names)
    assert tree.snapshot(out) == before and tree.leftovers(tmp_path) == []


def _fail(*args, **kwargs):
    raise ValueError("injected failure")


def _fail_os(*args, **kwargs):
    raise OSError(28, "No space left on device", "weights.csv")


@pytest.mark.parametrize("stage", ["read", "fit", "bounds", "policy", "write-first",
                                   "write-last"])
def test_learn_failure_at_each_stage_leaves_out_byte_for_byte(tree, learn_inputs, tmp_path,
                                                              monkeypatch, fails, stage):
    d, argv = learn_inputs
    out = tmp_path / "out"
    assert main(argv + ["--grid", "4x5", "--out", str(out)]) == 0
    # the old run's files differ from what the new run would write (another method)
    before = tree.snapshot(out)
    if stage == "read":
        (d / "scores.csv").write_text("trajectory_id,score\nT0,abc\n")
    elif stage == "fit":
        monkeypatch.setattr(cli_core.DMIRL, "fit", _fail)
    elif stage == "bounds":
        from dmirl.bounds import BoundReport
        monkeypatch.setattr(BoundReport, "from_fit", classmethod(_fail))
    elif stage == "policy":
        monkeypatch.setattr(cli_core, "solve", _fail)
    elif stage == "write-first":
        monkeypatch.setattr(dio, "write_csv_columns", _fail_os)
    else:  # the last file: everything else is already in the temporary directory
        monkeypatch.setattr(dio, "write_json", _fail_os)
    line = fails(argv + ["--method", "linf", "--grid", "4x5", "--bounds", "--delta", "0",
                         "--out", out])
    assert ("injected" in line) or ("nothing was changed (weights.csv: No space" in line) \
        or ("scores.csv" in line)
    assert tree.snapshot(out) == before
    assert tree.leftovers(tmp_path) == []


def test_learn_failure_into_a_new_nested_out_creates_nothing(learn_inputs, tmp_path,
                                                            monkeypatch, fails):
    d, argv = learn_inputs
    monkeypatch.setattr(dio, "write_json", _fail_os)
    fails(argv + ["--out", tmp_path / "a" / "b" / "out"])
    assert not (tmp_path / "a").exists()


def test_learn_refuses_a_foreign_non_empty_directory_unless_forced(tree, learn_inputs, tmp_path,
                                                                  fails, capsys):
    d, argv = learn_inputs
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    before = tree.snapshot(out)
    line = fails(argv + ["--out", out], "--out", str(out), "thesis.tex", "--force")
    assert "not written by dmirl" in line
    assert tree.snapshot(out) == before
    # written by another dmirl command: refused too, naming it
    other = tmp_path / "terr"
    other.mkdir()
    (other / "cell_reward.csv").write_text("x")
    (other / MARKER).write_text(json.dumps({"command": "terrain build"}))
    fails(argv + ["--out", other], "written by 'dmirl terrain build'")
    # --force replaces it whole
    assert main(argv + ["--out", str(out), "--force"]) == 0
    assert not (out / "thesis.tex").exists() and (out / "weights.csv").exists()
    capsys.readouterr()
    # an empty directory is fine without --force
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(argv + ["--out", str(empty)]) == 0


def test_learn_wrote_line_lists_every_file_written(learn_inputs, tmp_path, capsys):
    d, argv = learn_inputs
    for extra in ([], ["--grid", "4x5"]):
        out = tmp_path / f"o{len(extra)}"
        assert main(argv + extra + ["--out", str(out)]) == 0
        wrote = [ln for ln in capsys.readouterr().out.splitlines() if "wrote" in ln][0]
        listed = wrote.split("wrote ")[1].split(" to ")[0].split(", ")
        assert sorted(listed) == sorted(p.name for p in out.iterdir() if p.name != MARKER)
        assert (out / "report.txt").read_text().rstrip().endswith(wrote.strip())


# ------------------------------------------------------------------- terrain build


@pytest.fixture(scope="module")
def terrain_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("terrain")
    img, lab = P.generate(4, 6, 10, rng=0)
    Image.fromarray(img).save(d / "img.png")
    L.write_label_png(d / "lab.png", lab)
    np.savetxt(d / "r.csv", np.arange(24.0).reshape(4, 6), delimiter=",")
    return d


def test_terrain_build_rerun_leaves_no_stale_feature_file(terrain_files, tmp_path, capsys):
    d = terrain_files
    out = tmp_path / "t"
    base = ["terrain", "build", str(d / "img.png"), "--cell", "10", "--out", str(out)]
    assert main(base + ["--labels", str(d / "lab.png")]) == 0
    assert (out / "features_small.npy").exists()
    capsys.readouterr()
    assert main(base + ["--cell-reward", str(d / "r.csv")]) == 0
    # the new terrain has no colour model: the old features must not stay beside it
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [MARKER, "cell_reward.csv", "terrain.json"])
    printed = capsys.readouterr().out
    assert "features_small.npy" not in printed and "--features FILE --grid 4x6" in printed


def test_terrain_build_failure_while_writing_leaves_out_untouched(tree, terrain_files, tmp_path,
                                                                 monkeypatch, fails):
    import dmirl.terrain as T

    d = terrain_files
    out = tmp_path / "t"
    base = ["terrain", "build", str(d / "img.png"), "--cell", "10", "--out", str(out)]
    assert main(base + ["--cell-reward", str(d / "r.csv")]) == 0
    before = tree.snapshot(out)
    real_save = T.save

    def save_then_fail(t, out_dir, **kw):
        real_save(t, out_dir, **kw)  # every file written into the temporary directory ...
        raise OSError(28, "No space left on device", str(out_dir))  # ... then the disk fills

    monkeypatch.setattr(T, "save", save_then_fail)
    fails(base + ["--labels", d / "lab.png"], "No space left")
    assert tree.snapshot(out) == before and tree.leftovers(tmp_path) == []
    # a bad input (validation) leaves it untouched too
    monkeypatch.undo()
    fails(base + ["--labels", d / "r.csv"], "r.csv")
    assert tree.snapshot(out) == before


def test_terrain_build_refuses_a_learn_directory(tree, terrain_files, learn_inputs, tmp_path, fails):
    d, argv = learn_inputs
    out = tmp_path / "o"
    assert main(argv + ["--out", str(out)]) == 0
    before = tree.snapshot(out)
    fails(["terrain", "build", terrain_files / "img.png", "--cell", "10", "--cell-reward",
           terrain_files / "r.csv", "--out", out], "written by 'dmirl learn'", "--force")
    assert tree.snapshot(out) == before


# -------------------------------------------------------------------- terrain show


def test_terrain_show_failure_keeps_the_old_picture(tree, terrain_files, tmp_path, monkeypatch,
                                                    fails):
    import dmirl.terrain.show as S

    d = terrain_files
    png = tmp_path / "p.png"
    png.write_bytes(b"old picture")

    def half_then_fail(t, path, **kw):
        path.write_bytes(b"half a picture")
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(S, "show", half_then_fail)
    fails(["terrain", "show", d / "img.png", "--labels", d / "lab.png", "--cell", "10",
           "--no-expanded", "--out", png], "No space left")
    assert png.read_bytes() == b"old picture" and tree.leftovers(tmp_path) == []


def test_terrain_show_creates_missing_directories(terrain_files, tmp_path):
    d = terrain_files
    png = tmp_path / "no" / "dir" / "x.png"
    assert main(["terrain", "show", str(d / "img.png"), "--labels", str(d / "lab.png"),
                 "--cell", "10", "--no-expanded", "--out", str(png)]) == 0
    assert Image.open(png).format == "PNG"
    assert oct(png.stat().st_mode & 0o777) != oct(0o600)  # not mkstemp's private mode


@pytest.mark.parametrize("bad, names", [
    ("{file}/x.png", ["is a file, not a directory"]),
    ("{dir}", ["is a directory"]),
    ("{dir}/x.txt", ["cannot write a picture of type .txt"]),
])
def test_terrain_show_checks_out_before_any_work(tmp_path, monkeypatch, fails, bad, names):
    import dmirl.terrain as T

    (tmp_path / "f").write_text("x")
    calls = []
    monkeypatch.setattr(T, "load", lambda *a, **k: calls.append(a))
    out = bad.format(file=tmp_path / "f", dir=tmp_path)
    fails(["terrain", "show", "yell-road", "--out", out], "--out", *names)
    assert calls == []  # refused before loading the terrain (seconds of work)


# ------------------------------------------------------------------------ reproduce


def _stand_in_run(monkeypatch):
    """`dmirl reproduce` with the experiment runner replaced by a fast fake result."""
    import dmirl.experiments as E

    class Result:
        def __init__(self, cfg):
            self.config, self.rows, self.baselines, self.wall_time = cfg, [1], {"floor": 0.5}, 0.1

    def write_outputs(result, out_dir, command=None):
        (out_dir / f"{result.config.figure}.csv").write_text("new\n")
        (out_dir / f"{result.config.figure}.md").write_text("new\n")
        return {}

    monkeypatch.setattr(E, "run", lambda cfg, **kw: Result(cfg))
    monkeypatch.setattr(E, "write_outputs", write_outputs)
    import dmirl.experiments.protocols.figures as F
    monkeypatch.setattr(F, "target_rows", lambda result: [])


def test_reproduce_keeps_other_figures_and_replaces_its_own(tmp_path, monkeypatch, capsys):
    _stand_in_run(monkeypatch)
    out = tmp_path / "results"
    assert main(["reproduce", "fig1b", "--quick", "--out", str(out), "--no-progress"]) == 0
    (out / "fig1b.png").write_text("stale")  # as if an older run had plotted it
    assert main(["reproduce", "fig1c", "--quick", "--out", str(out), "--no-progress"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([MARKER, "fig1b.csv", "fig1b.md", "fig1b.png", "fig1c.csv",
                            "fig1c.md"])
    assert main(["reproduce", "fig1b", "--quick", "--out", str(out), "--no-progress"]) == 0
    assert not (out / "fig1b.png").exists()  # fig1b rewritten whole: its stale plot is gone
    assert (out / "fig1c.csv").exists()


def test_reproduce_failure_in_a_later_figure_writes_nothing(tree, tmp_path, monkeypatch, fails):
    import dmirl.experiments as E

    _stand_in_run(monkeypatch)
    out = tmp_path / "results"
    assert main(["reproduce", "fig1b", "--quick", "--out", str(out), "--no-progress"]) == 0
    before = tree.snapshot(out)
    real_run = E.run

    def run(cfg, **kw):
        if cfg.figure == "fig2c":
            raise ValueError("injected failure in fig2c")
        return real_run(cfg, **kw)

    monkeypatch.setattr(E, "run", run)
    fails(["reproduce", "all", "--quick", "--out", out, "--no-progress"], "injected")
    assert tree.snapshot(out) == before and tree.leftovers(tmp_path) == []


def test_reproduce_refuses_a_foreign_directory(tmp_path, fails):
    out = tmp_path / "results"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    fails(["reproduce", "fig1c", "--quick", "--out", out], "--out", "notes.txt", "--force")
    assert (out / "notes.txt").read_text() == "mine"


def test_shipped_results_directory_is_marked_as_reproduce_output():
    from pathlib import Path

    from dmirl._outdir import read_marker

    results = Path(__file__).resolve().parents[2] / "docs" / "results"
    marker = read_marker(results)
    assert marker["command"] == "reproduce"
    figure_files = {p.name for p in results.iterdir() if p.is_file() and p.name != MARKER}
    assert figure_files <= set(marker["files"])


def test_reproduce_keeps_a_subdirectory_beside_the_figures(tmp_path, monkeypatch, tree):
    # docs/results holds compare/ (written by dmirl compare) beside the figures
    _stand_in_run(monkeypatch)
    out = tmp_path / "results"
    assert main(["reproduce", "fig1b", "--quick", "--out", str(out), "--no-progress"]) == 0
    (out / "compare").mkdir()
    (out / "compare" / "compare.csv").write_text("kept")
    before = tree.snapshot(out / "compare")
    assert main(["reproduce", "fig1b", "--quick", "--out", str(out), "--no-progress"]) == 0
    assert tree.snapshot(out / "compare") == before
