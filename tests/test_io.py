import numpy as np
import pytest
import scipy.sparse as sp

from dmirl import io as dio


def _write(path, text):
    path.write_text(text)
    return path


def test_trajectory_csv_any_row_order_keeps_first_appearance_order(tmp_path):
    p = _write(tmp_path / "t.csv", "trajectory_id,t,state\nb,1,5\na,0,1\nb,0,4\na,1,2\n")
    ts, ids = dio.read_trajectories(p, n_states=6)
    assert ids == ["b", "a"]
    assert [list(t) for t in ts] == [[4, 5], [1, 2]]


@pytest.mark.parametrize("body, match", [
    ("x,0,1\nx,2,3\n", "without gaps or repeats within each trajectory; they do not "
                       "for trajectory_id x"),
    ("x,0,1\nx,0,3\n", "trajectory_id x"),
    ("x,0,1\ny,0,9\n", r"1 state is out of range \[0, 6\) \(line 3; trajectory_id y\)"),
    ("x,0,one\n", "column state has non-numeric values"),
    ("x,0,1.5\n", "column state must hold integers"),
])
def test_trajectory_csv_errors_name_the_problem(tmp_path, body, match):
    p = _write(tmp_path / "t.csv", "trajectory_id,t,state\n" + body)
    with pytest.raises(ValueError, match=match):
        dio.read_trajectories(p, n_states=6)


def test_trajectory_csv_missing_column(tmp_path):
    p = _write(tmp_path / "t.csv", "id,t,state\n1,0,0\n")
    with pytest.raises(ValueError, match="missing column"):
        dio.read_trajectories(p)


def test_trajectory_npz_flat_and_padded(tmp_path):
    np.savez(tmp_path / "a.npz", states=np.array([[0, 1], [2, 3]]))
    np.savez(tmp_path / "b.npz", states=np.array([0, 1, 2]), offsets=np.array([0, 1, 3]),
             ids=np.array(["p", "q"]))
    ts, ids = dio.read_trajectories(tmp_path / "a.npz")
    assert ids == ["0", "1"] and [list(t) for t in ts] == [[0, 1], [2, 3]]
    ts, ids = dio.read_trajectories(tmp_path / "b.npz")
    assert ids == ["p", "q"] and [list(t) for t in ts] == [[0], [1, 2]]


def test_scores_align_repeat_and_report_unscored(tmp_path):
    p = _write(tmp_path / "s.csv", "trajectory_id,score\nb,1.5\nb,2.5\n")
    rows, v, unscored = dio.read_scores(p, ["a", "b"])
    np.testing.assert_array_equal(rows, [1, 1])
    np.testing.assert_allclose(v, [1.5, 2.5])
    assert unscored == ["a"]


def test_scores_errors(tmp_path):
    with pytest.raises(ValueError, match=r"do not appear in the trajectories \(line 2: zz\)"):
        dio.read_scores(_write(tmp_path / "s.csv", "trajectory_id,score\nzz,1\n"), ["a"])
    with pytest.raises(ValueError, match="NaN or infinite"):
        dio.read_scores(_write(tmp_path / "s2.csv", "trajectory_id,score\na,nan\n"), ["a"])


def test_features_all_formats_agree(tmp_path):
    Phi = np.arange(12.0).reshape(4, 3)
    np.save(tmp_path / "f.npy", Phi)
    np.savez(tmp_path / "f.npz", features=Phi)
    sp.save_npz(tmp_path / "s.npz", sp.csr_matrix(Phi))
    _write(tmp_path / "f.csv", "a,b,c\n" + "\n".join(",".join(map(str, r)) for r in Phi))
    _write(tmp_path / "g.csv", "state,a,b,c\n" + "\n".join(
        f"{i}," + ",".join(map(str, Phi[i])) for i in (2, 0, 3, 1)))
    for name in ("f.npy", "f.npz", "f.csv", "g.csv"):
        np.testing.assert_allclose(dio.read_features(tmp_path / name), Phi)
    np.testing.assert_allclose(dio.read_features(tmp_path / "s.npz").toarray(), Phi)


def test_features_errors(tmp_path):
    np.save(tmp_path / "n.npy", np.array([[1.0, np.nan]]))
    with pytest.raises(ValueError, match="not finite"):
        dio.read_features(tmp_path / "n.npy")
    with pytest.raises(ValueError, match="unknown feature file type"):
        dio.read_features(_write(tmp_path / "f.txt", "1"))
    with pytest.raises(FileNotFoundError):
        dio.read_features(tmp_path / "missing.npy")


# ------------------------------------------------------------------- issue 9 cases


def test_byte_order_mark_is_not_part_of_the_first_column(tmp_path):
    p = tmp_path / "t.csv"
    p.write_bytes(b"\xef\xbb\xbftrajectory_id,t,state\na,0,1\na,1,2\n")
    ts, ids = dio.read_trajectories(p, n_states=3)
    assert ids == ["a"] and list(ts[0]) == [1, 2]
    s = tmp_path / "s.csv"
    s.write_bytes(b"\xef\xbb\xbftrajectory_id,score\na,2.5\n")
    np.testing.assert_allclose(dio.read_scores(s, ["a"])[1], [2.5])
    f = tmp_path / "f.csv"
    f.write_bytes(b"\xef\xbb\xbf1,2\n3,4\n")  # no header: the first row is data
    np.testing.assert_allclose(dio.read_features(f), [[1, 2], [3, 4]])


def test_error_line_numbers_are_file_lines(tmp_path):
    p = _write(tmp_path / "t.csv", "trajectory_id,t,state\n\na,0,1\n\na,1,x\n")
    with pytest.raises(ValueError, match=r"column state has non-numeric values \(line 5: 'x'\)"):
        dio.read_trajectories(p)
    p = _write(tmp_path / "s.csv", "trajectory_id,score\na,1\na,1,2\n")
    with pytest.raises(ValueError, match=r"s.csv, line 3: 3 fields, expected 2"):
        dio.read_scores(p, ["a"])
    p = _write(tmp_path / "f.csv", "a,b\n1,2\n3,y\n")
    with pytest.raises(ValueError, match=r"non-numeric values below the header \(line 3\)"):
        dio.read_features(p)


@pytest.mark.parametrize("reader", [
    lambda p: dio.read_trajectories(p),
    lambda p: dio.read_scores(p, ["a"]),
    dio.read_features,
    dio.read_transitions,
])
def test_directories_and_empty_files_are_named(tmp_path, reader):
    d = tmp_path / "x.npz"
    d.mkdir()
    with pytest.raises(ValueError, match=f"{d}: is a directory, not a file"):
        reader(d)
    e = tmp_path / "e.csv"
    e.write_text("")
    with pytest.raises(ValueError, match=f"{e}: the file is empty"):
        reader(e)


def test_object_arrays_are_refused_without_suggesting_allow_pickle(tmp_path):
    np.save(tmp_path / "o.npy", np.array([None, 1], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match="o.npy: holds an object array") as exc:
        dio.read_features(tmp_path / "o.npy")
    assert "allow_pickle" not in str(exc.value)
    np.savez(tmp_path / "t.npz", states=np.array([[0, None]], dtype=object))
    with pytest.raises(ValueError, match="t.npz: array 'states' is an object array"):
        dio.read_trajectories(tmp_path / "t.npz")


def test_feature_file_error_names_the_path_once(tmp_path):
    np.save(tmp_path / "phi_1d.npy", np.ones(3))
    with pytest.raises(ValueError) as exc:
        dio.read_features(tmp_path / "phi_1d.npy")
    assert str(exc.value).count("phi_1d.npy") == 1


@pytest.mark.parametrize("bad", ["(", "[", "{", "'"])
def test_npy_with_a_damaged_header_is_a_format_error(tmp_path, bad):
    # numpy parses the header with the tokenizer: an unbalanced bracket or quote
    # surfaces as TokenError or SyntaxError, which must become a message naming the file
    path = tmp_path / "phi.npy"
    np.save(path, np.ones((3, 2)))
    raw = bytearray(path.read_bytes())
    at = raw.index(b"(3") + 1
    raw[at] = ord(bad)
    path.write_bytes(bytes(raw))
    with pytest.raises(dio.FormatError, match="phi.npy: a truncated or corrupt .npy file"):
        dio.read_features(path)
