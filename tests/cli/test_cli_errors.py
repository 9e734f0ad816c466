"""Every bad input through the CLI: exit code 2, one line naming the file or the option
and the problem, no traceback, --out untouched; an internal error: exit code 1 and its traceback."""

import zipfile

import numpy as np
import pytest
from PIL import Image

from dmirl.cli import main
from dmirl.terrain import labels as L
from dmirl.terrain import procedural as P


@pytest.fixture
def prior_out(learn_inputs, tmp_path, tree):
    """An --out holding a previous successful run, and a check that it is unchanged."""
    d, argv = learn_inputs
    out = tmp_path / "out"
    assert main(argv + ["--grid", "4x5", "--out", str(out)]) == 0
    before = tree.snapshot(out)

    def unchanged():
        assert tree.snapshot(out) == before
        assert tree.leftovers(tmp_path) == []
    return out, unchanged


def _learn_argv(d, out, **files):
    paths = {"trajectories": d / "traj.csv", "scores": d / "scores.csv",
             "features": d / "phi.npy"} | files
    argv = ["learn", "--gamma", "0.9", "--out", out]
    for k, v in paths.items():
        argv += [f"--{k}", v]
    return argv


# ------------------------------------------------ a directory where a file is expected


@pytest.mark.parametrize("which", ["trajectories", "scores", "features", "transitions"])
def test_learn_directory_as_input_file(learn_inputs, prior_out, fails, which):
    d, _ = learn_inputs
    out, unchanged = prior_out
    folder = d / f"{which}_dir.csv"
    folder.mkdir()
    line = fails(_learn_argv(d, out, **{which: folder}), str(folder), "is a directory")
    assert "Errno" not in line
    unchanged()


@pytest.fixture(scope="module")
def terrain_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("terrain")
    img, lab = P.generate(4, 6, 10, rng=0)
    Image.fromarray(img).save(d / "img.png")
    L.write_label_png(d / "lab.png", lab)
    np.savetxt(d / "r.csv", np.arange(24.0).reshape(4, 6), delimiter=",")
    (d / "folder.png").mkdir()
    return d, img, lab


@pytest.mark.parametrize("which", ["image", "labels", "cell-reward"])
def test_terrain_build_directory_as_input_file(terrain_files, tmp_path, fails, which):
    d, _, _ = terrain_files
    folder = d / "folder.png"
    img = folder if which == "image" else d / "img.png"
    src = ["--cell-reward", d / "r.csv"] if which == "image" else [f"--{which}", folder]
    fails(["terrain", "build", img, "--cell", "10", *src, "--out", tmp_path / "o"],
          str(folder), "is a directory")
    assert not (tmp_path / "o").exists()


def test_hardness_reduce_directory_as_cnf(tmp_path, fails):
    fails(["hardness", "reduce", tmp_path], str(tmp_path), "is a directory")


# ---------------------------------------------------------------- --out in the way


def test_learn_out_names_a_file(learn_inputs, fails):
    d, argv = learn_inputs
    target = d / "scores.csv"
    before = target.read_bytes()
    fails(argv + ["--out", target], "--out", str(target), "is a file, not a directory")
    assert target.read_bytes() == before


def test_learn_out_below_a_file(learn_inputs, fails):
    d, argv = learn_inputs
    fails(argv + ["--out", d / "scores.csv" / "out"], "--out", f"{d / 'scores.csv'} is a file")


def test_terrain_build_out_below_a_file(terrain_files, fails):
    d, _, _ = terrain_files
    fails(["terrain", "build", d / "img.png", "--cell", "10", "--cell-reward", d / "r.csv",
           "--out", d / "r.csv" / "x"], "--out", "is a file, not a directory")


def test_reproduce_out_names_a_file(tmp_path, fails):
    f = tmp_path / "f"
    f.write_text("x")
    fails(["reproduce", "fig1c", "--quick", "--out", f], "--out", "is a file")


# ------------------------------------------------------ non-image files as images


@pytest.mark.parametrize("content, problem", [
    (b"", "the file is empty"),
    (b"trajectory_id,t,state\n", "not an image file Pillow can read"),
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00", "truncated or corrupt image"),
])
@pytest.mark.parametrize("role", ["image", "labels"])
def test_terrain_build_non_image_file(terrain_files, tmp_path, fails, content, problem, role):
    d, _, _ = terrain_files
    bad = tmp_path / "bad.png"
    bad.write_bytes(content)
    img = bad if role == "image" else d / "img.png"
    src = ["--cell-reward", d / "r.csv"] if role == "image" else ["--labels", bad]
    line = fails(["terrain", "build", img, "--cell", "10", *src, "--out", tmp_path / "o"],
                 str(bad), problem)
    assert "UnidentifiedImageError" not in line and "cannot identify" not in line


def test_terrain_show_non_image_name(tmp_path, fails):
    bad = tmp_path / "x.png"
    bad.write_text("not a picture")
    lab = tmp_path / "l.png"
    lab.write_text("not a picture")
    fails(["terrain", "show", bad, "--labels", lab, "--out", tmp_path / "p.png"], str(bad),
          "not an image file")
    assert not (tmp_path / "p.png").exists()


# ------------------------------------------------------------------------- CNF files


def test_hardness_reduce_binary_file(tmp_path, fails):
    f = tmp_path / "f.cnf"
    f.write_bytes(b"p cnf 3 1\n\xff\xfe\x00\x01 0\n")
    line = fails(["hardness", "reduce", f], str(f), "not a UTF-8 text file", "offset 10")
    assert "codec can't decode" not in line


@pytest.mark.parametrize("text", ["", "c a comment, no formula\n"])
def test_hardness_reduce_empty_formula_is_an_error(tmp_path, fails, text):
    f = tmp_path / "e.cnf"
    f.write_text(text)
    line = fails(["hardness", "reduce", f], str(f))
    assert "empty" in line or "no clauses" in line


def test_hardness_reduce_refuses_a_negative_time_limit(tmp_path, fails):
    f = tmp_path / "a.cnf"
    f.write_text("p cnf 3 1\n1 2 3 0\n")
    for bad in ("-1", "0", "nan"):
        fails(["hardness", "reduce", f, "--time-limit", bad], "--time-limit", "> 0")


def test_hardness_warning_prints_one_line_without_source(tmp_path, capsys):
    f = tmp_path / "b.cnf"
    f.write_text("p cnf 3 2\n1 2 3 0\n")  # announces 2 clauses, holds 1: a warning
    assert main(["hardness", "reduce", str(f)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"dmirl hardness reduce: warning: {f}: the header announces 2 clauses, "
                   "the file holds 1"]


@pytest.mark.parametrize("gamma", ["0", "1", "1.5", "-0.1"])
@pytest.mark.parametrize("cmd", ["reduce", "check"])
def test_hardness_gamma_has_one_message(tmp_path, fails, gamma, cmd):
    f = tmp_path / "a.cnf"
    f.write_text("p cnf 3 1\n1 2 3 0\n")
    args = [f] if cmd == "reduce" else ["--n-vars", "3", "--n-clauses", "2"]
    fails(["hardness", cmd, *args, "--gamma", gamma], "--gamma: must lie in (0, 1)")


@pytest.mark.parametrize("argv, option", [
    (["--n-vars", "0", "--n-clauses", "3"], "--n-vars"),
    (["--n-vars", "3", "--n-clauses", "0"], "--n-clauses"),
    (["--n-vars", "3", "--n-clauses", "3", "--count", "0"], "--count"),
    (["--n-vars", "3", "--n-clauses", "3", "--seed", "-1"], "--seed"),
])
def test_hardness_check_names_the_option_typed(fails, argv, option):
    line = fails(["hardness", "check", *argv], f"{option}: must be")
    assert "n_vars" not in line and "n_clauses" not in line


# -------------------------------------------------------------- corrupt .npy / .npz


def _corrupt_files(d):
    out = {}
    (d / "text.npy").write_text("1,2,3\n")
    out["text.npy"] = "not a .npy file"
    np.save(d / "obj.npy", np.array([{"a": 1}, None], dtype=object), allow_pickle=True)
    out["obj.npy"] = "object array"
    np.save(d / "trunc.npy", np.ones((50, 3)))
    (d / "trunc.npy").write_bytes((d / "trunc.npy").read_bytes()[:200])
    out["trunc.npy"] = "truncated or corrupt"
    (d / "empty.npy").write_bytes(b"")
    out["empty.npy"] = "the file is empty"
    (d / "text.npz").write_text("hello")
    out["text.npz"] = "not an .npz file"
    np.savez(d / "obj.npz", features=np.array([None, 1], dtype=object))
    out["obj.npz"] = "object array"
    np.savez(d / "damaged.npz", features=np.ones((20, 3)))
    raw = bytearray((d / "damaged.npz").read_bytes())
    raw[60:90] = b"\x00" * 30
    (d / "damaged.npz").write_bytes(bytes(raw))
    out["damaged.npz"] = "corrupt"
    with zipfile.ZipFile(d / "notnpy.npz", "w") as z:
        z.writestr("features.npy", "plain text, not an array")
    out["notnpy.npz"] = "corrupt"
    return out


def test_learn_corrupt_feature_files(learn_inputs, prior_out, fails, tmp_path):
    d, _ = learn_inputs
    out, unchanged = prior_out
    bad_dir = tmp_path / "bad"
    bad_dir.mkdir()
    for name, problem in _corrupt_files(bad_dir).items():
        line = fails(_learn_argv(d, out, features=bad_dir / name), str(bad_dir / name),
                     problem)
        assert "allow_pickle" not in line and "pickle.load" not in line, line
    unchanged()


def test_learn_corrupt_trajectory_and_transition_npz(learn_inputs, prior_out, fails, tmp_path):
    d, _ = learn_inputs
    out, unchanged = prior_out
    np.savez(tmp_path / "t.npz", states=np.array([[0, "x"]], dtype=object))
    fails(_learn_argv(d, out, trajectories=tmp_path / "t.npz"), str(tmp_path / "t.npz"),
          "object array")
    (tmp_path / "p.npz").write_text("junk")
    fails(_learn_argv(d, out, transitions=tmp_path / "p.npz"), str(tmp_path / "p.npz"),
          "not an .npz file")
    unchanged()


def test_feature_file_is_named_once(learn_inputs, prior_out, fails):
    d, _ = learn_inputs
    out, unchanged = prior_out
    np.save(d / "phi_1d.npy", np.ones(20))
    line = fails(_learn_argv(d, out, features=d / "phi_1d.npy"), "expected a 2-D array")
    assert line.count("phi_1d.npy") == 1, line
    unchanged()


# --------------------------------------------------------- BOM and CSV line numbers


def test_utf8_byte_order_mark_is_accepted(learn_inputs, tmp_path, capsys):
    d, argv = learn_inputs
    for name in ("traj.csv", "scores.csv"):
        p = d / name
        p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())  # Excel's "CSV UTF-8"
    Phi = np.load(d / "phi.npy")
    (d / "phi.csv").write_bytes(b"\xef\xbb\xbfa,b,c\n" + "\n".join(
        ",".join(repr(float(x)) for x in row) for row in Phi).encode())
    out = tmp_path / "o"
    assert main(argv[:-4] + ["--gamma", "0.9", "--features", str(d / "phi.csv"),
                             "--out", str(out)]) == 0
    w_csv = np.loadtxt(out / "weights.csv", delimiter=",", skiprows=1)[:, 1]
    capsys.readouterr()
    assert main(argv + ["--out", str(tmp_path / "o2")]) == 0
    w_npy = np.loadtxt(tmp_path / "o2" / "weights.csv", delimiter=",", skiprows=1)[:, 1]
    np.testing.assert_allclose(w_csv, w_npy, rtol=1e-12)


def test_cell_reward_csv_with_bom(terrain_files, tmp_path):
    d, _, _ = terrain_files
    grid = np.arange(24.0).reshape(4, 6)
    (tmp_path / "r.csv").write_bytes(b"\xef\xbb\xbf" + "\n".join(
        ",".join(str(x) for x in row) for row in grid).encode())
    assert main(["terrain", "build", str(d / "img.png"), "--cell", "10", "--cell-reward",
                 str(tmp_path / "r.csv"), "--out", str(tmp_path / "o")]) == 0
    rows = np.genfromtxt(tmp_path / "o" / "cell_reward.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(rows["reward"], grid.ravel())


@pytest.mark.parametrize("body, line_no", [
    ("trajectory_id,score\nT0,1\nT1,oops\n", 3),          # header = line 1
    ("trajectory_id,score\n\nT0,1\n\nT1,oops\n", 5),      # blank lines still count
    ('trajectory_id,score\n"T\n0",1\nT1,oops\n', 4),       # a quoted field over two lines
])
def test_csv_errors_give_file_line_numbers(learn_inputs, prior_out, fails, body, line_no):
    d, _ = learn_inputs
    out, unchanged = prior_out
    (d / "s.csv").write_text(body)
    fails(_learn_argv(d, out, scores=d / "s.csv"), "s.csv", f"(line {line_no}: 'oops')")
    unchanged()


def test_trajectory_range_error_gives_line_numbers(learn_inputs, prior_out, fails):
    d, _ = learn_inputs
    out, unchanged = prior_out
    (d / "t.csv").write_text("trajectory_id,t,state\na,0,1\na,1,99\nb,0,-3\n")
    fails(_learn_argv(d, out, trajectories=d / "t.csv"), "t.csv",
          "2 states are out of range [0, 20) (lines 3, 4; trajectory_id a, b)")
    unchanged()


def test_binary_csv_is_named(learn_inputs, prior_out, fails):
    d, _ = learn_inputs
    out, unchanged = prior_out
    (d / "s.csv").write_bytes("trajectory_id,score\nT0,1\n".encode("utf-16"))
    fails(_learn_argv(d, out, scores=d / "s.csv"), "s.csv", "not a UTF-8 text file")
    unchanged()


# --------------------------------------------------------------- option messages


@pytest.mark.parametrize("extra, expected", [
    (["--gamma", "1"], "--gamma: must lie in [0, 1), got 1.0"),
    (["--gamma", "-0.5"], "--gamma: must lie in [0, 1), got -0.5"),
    (["--method", "lasso", "--alpha", "0"], "--alpha: must be a finite number > 0, got 0.0"),
    (["--method", "lasso", "--alpha", "-1"], "--alpha: must be a finite number > 0"),
    (["--alpha", "0.1"], "--alpha: only used with --method ridge, lasso or enet"),
    (["--delta", "0.1"], "--delta: only used with --bounds"),
    (["--bounds"], "--bounds: needs the learner's MDP"),
    (["--grid", "4by5"], "--grid: expected HEIGHTxWIDTH"),
    (["--grid", "0x5"], "--grid: height and width must be >= 1"),
])
def test_learn_option_errors_name_the_option(prior_out, learn_inputs, fails, extra, expected):
    d, argv = learn_inputs
    out, unchanged = prior_out
    fails(argv + extra + ["--out", out], expected)
    unchanged()


def test_alpha_message_and_check_agree(learn_inputs, tmp_path, capsys):
    d, argv = learn_inputs
    # the message says "> 0": the smallest positive alpha is accepted, 0 is not
    assert main(argv + ["--method", "lasso", "--alpha", "1e-12", "--out",
                        str(tmp_path / "a")]) == 0
    capsys.readouterr()
    assert main(argv + ["--method", "lasso", "--alpha", "0", "--out",
                        str(tmp_path / "b")]) == 2
    assert "> 0" in capsys.readouterr().err


def test_learn_gamma_zero_is_accepted_as_the_message_says(learn_inputs, tmp_path):
    d, argv = learn_inputs
    argv = [a if a != "0.9" else "0" for a in argv]
    assert main(argv + ["--out", str(tmp_path / "g0")]) == 0


def test_demo_unknown_terrain_lists_the_terrains(fails):
    from dmirl.terrain import available

    fails(["demo", "--terrain", "mars"], "--terrain", "'mars'", *available(), "grid")


@pytest.mark.parametrize("extra, option", [
    (["--trajectories", "0"], "--trajectories"), (["--length", "0"], "--length"),
    (["--gamma", "1"], "--gamma"), (["--eta", "-1"], "--eta"), (["--seed", "-1"], "--seed"),
])
def test_demo_option_errors(fails, extra, option):
    fails(["demo", "--terrain", "grid", *extra], option)


def test_terrain_build_option_errors(terrain_files, tmp_path, fails):
    d, _, _ = terrain_files
    base = ["terrain", "build", d / "img.png", "--cell-reward", d / "r.csv",
            "--out", tmp_path / "o"]
    fails(base + ["--cell", "0"], "--cell: must be an integer > 0")
    fails(base + ["--cell", "10", "--gamma", "1"], "--gamma: must lie in [0, 1)")
    fails(base + ["--cell", "7"], str(d / "img.png"), "not a multiple of cell=7")


def test_terrain_show_labels_with_shipped_name_is_an_error(tmp_path, fails):
    fails(["terrain", "show", "yell-road", "--labels", tmp_path / "x.png", "--out",
           tmp_path / "p.png"], "--labels: only used when NAME is an image file")


def test_missing_input_file_is_named(learn_inputs, prior_out, fails):
    d, _ = learn_inputs
    out, unchanged = prior_out
    fails(_learn_argv(d, out, scores=d / "nope.csv"), f"{d / 'nope.csv'}: no such file")
    unchanged()


# ------------------------------------------------- user errors against internal errors


@pytest.mark.parametrize("error", [TypeError("unsupported operand"), KeyError("coef"),
                                   IndexError("index 7 is out of bounds")])
def test_an_internal_error_exits_1_with_its_traceback(learn_inputs, tmp_path, monkeypatch,
                                                     capsys, error):
    import dmirl.cli.core as cli_core

    def broken_fit(*args, **kwargs):
        raise error

    d, argv = learn_inputs
    monkeypatch.setattr(cli_core.DMIRL, "fit", broken_fit)
    assert main(argv + ["--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and "broken_fit" in err
    assert f"{type(error).__name__}: " in err
    assert err.strip().splitlines()[-1] == (
        "dmirl learn: internal error: a bug in dmirl, not in the input; the traceback "
        "above shows where")
    assert not (tmp_path / "o").exists()


def test_a_bad_input_exits_2_with_one_line_naming_it(learn_inputs, tmp_path, fails):
    d, argv = learn_inputs
    (d / "scores.csv").write_text("trajectory_id,score\nT0,1.5\nT1,not-a-number\n")
    line = fails(argv + ["--out", tmp_path / "o"], "scores.csv", "'not-a-number'")
    assert line.startswith("dmirl learn: error: ")
    assert not (tmp_path / "o").exists()
