"""dmirl._outdir: directories and files written all at once, or not at all."""

import json
import os

import pytest

from dmirl._outdir import MARKER, OutputDir, OutputError, OutputFile, read_marker


def _tree(root):
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(root.rglob("*"))}


def test_new_directory_appears_only_on_success(tmp_path):
    out = OutputDir(tmp_path / "a" / "b", "learn")
    assert not (tmp_path / "a").exists()  # checking creates nothing
    with out.writing() as tmp:
        assert tmp.parent == tmp_path / "a" and not (tmp_path / "a" / "b").exists()
        (tmp / "x.csv").write_text("1")
    assert (tmp_path / "a" / "b" / "x.csv").read_text() == "1"
    assert read_marker(tmp_path / "a" / "b") == {"command": "learn", "files": ["x.csv"]}
    assert sorted(os.listdir(tmp_path / "a")) == ["b"]
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "a" / "b").stat().st_mode & 0o777 == 0o777 & ~mask  # not mkdtemp's 0700


def test_exception_inside_leaves_everything_as_it_was(tmp_path):
    out_dir = tmp_path / "o"
    with OutputDir(out_dir, "learn").writing() as tmp:
        (tmp / "old.csv").write_text("old")
    before = _tree(tmp_path)
    with pytest.raises(RuntimeError), OutputDir(out_dir, "learn").writing() as tmp:
        (tmp / "new.csv").write_text("new")
        raise RuntimeError("boom")
    assert _tree(tmp_path) == before


def test_created_parents_are_removed_on_failure(tmp_path):
    with pytest.raises(KeyError), OutputDir(tmp_path / "p" / "q" / "o", "x").writing():
        raise KeyError("boom")
    assert list(tmp_path.iterdir()) == []


def test_os_error_becomes_a_one_line_output_error(tmp_path):
    def failing():
        with OutputDir(tmp_path / "o", "x").writing() as tmp:
            raise OSError(28, "No space left on device", str(tmp / "w.csv"))

    with pytest.raises(OutputError, match=r"--out .*o: writing failed, nothing was changed "
                                          r"\(w.csv: No space left on device\)"):
        failing()


def test_same_command_replaces_whole_other_command_is_refused(tmp_path):
    d = tmp_path / "o"
    with OutputDir(d, "learn").writing() as tmp:
        (tmp / "stale.csv").write_text("x")
    with OutputDir(d, "learn").writing() as tmp:
        (tmp / "fresh.csv").write_text("y")
    assert sorted(p.name for p in d.iterdir()) == [MARKER, "fresh.csv"]
    with pytest.raises(OutputError, match="written by 'dmirl learn'.*--force"):
        OutputDir(d, "terrain build")
    with OutputDir(d, "terrain build", force=True).writing() as tmp:
        (tmp / "t.json").write_text("{}")
    assert sorted(p.name for p in d.iterdir()) == [MARKER, "t.json"]


def test_keep_carries_over_chosen_files_of_the_same_command(tmp_path):
    d = tmp_path / "r"
    with OutputDir(d, "reproduce").writing() as tmp:
        for n in ("fig1b.csv", "fig1b.png", "fig1c.csv"):
            (tmp / n).write_text(n)
    keep = lambda name: not name.startswith("fig1b.")  # noqa: E731
    with OutputDir(d, "reproduce", keep=keep).writing() as tmp:
        (tmp / "fig1b.csv").write_text("new")
    assert sorted(p.name for p in d.iterdir()) == [MARKER, "fig1b.csv", "fig1c.csv"]
    assert json.loads((d / MARKER).read_text())["files"] == ["fig1b.csv", "fig1c.csv"]


def test_legacy_recognises_an_unmarked_output_of_the_same_command(tmp_path):
    d = tmp_path / "c"
    d.mkdir()
    (d / "compare.json").write_text("{}")
    seen = []

    def legacy(path):
        seen.append(path)
        return (path / "compare.json").exists()

    with pytest.raises(OutputError, match="not written by dmirl"):
        OutputDir(d, "compare")  # no legacy rule: an unmarked directory is foreign
    with OutputDir(d, "compare", legacy=legacy).writing() as tmp:
        (tmp / "compare.csv").write_text("new")
    assert seen == [d]
    assert sorted(p.name for p in d.iterdir()) == [MARKER, "compare.csv"]
    assert read_marker(d)["command"] == "compare"
    # a marker of another command wins over the rule: still refused
    with OutputDir(tmp_path / "l", "learn").writing() as tmp:
        (tmp / "compare.json").write_text("{}")
    with pytest.raises(OutputError, match="written by 'dmirl learn'"):
        OutputDir(tmp_path / "l", "compare", legacy=legacy)
    (tmp_path / "u").mkdir()
    (tmp_path / "u" / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="not written by dmirl"):
        OutputDir(tmp_path / "u", "compare", legacy=legacy)


@pytest.mark.parametrize("make, match", [
    (lambda p: p.write_text("x"), "is a file, not a directory"),
    (lambda p: (p.parent.mkdir(exist_ok=True), None)[1], None),
])
def test_paths_that_cannot_be_a_directory(tmp_path, make, match):
    target = tmp_path / "f"
    make(target)
    if match is None:
        OutputDir(target, "x")  # a missing directory under an existing one: fine
        return
    with pytest.raises(OutputError, match=match):
        OutputDir(target, "x")
    with pytest.raises(OutputError, match="f is a file, not a directory"):
        OutputDir(target / "sub", "x")


def test_output_file_replaces_atomically_and_keeps_the_suffix(tmp_path):
    f = tmp_path / "n" / "pic.png"
    out = OutputFile(f)
    with out.writing() as tmp:
        assert tmp.suffix == ".png" and tmp.parent == f.parent
        tmp.write_bytes(b"one")
    assert f.read_bytes() == b"one"
    mask = os.umask(0)
    os.umask(mask)
    assert f.stat().st_mode & 0o777 == 0o666 & ~mask
    with pytest.raises(ValueError), OutputFile(f).writing() as tmp:
        tmp.write_bytes(b"half")
        raise ValueError("boom")
    assert f.read_bytes() == b"one" and sorted(os.listdir(f.parent)) == ["pic.png"]
    with pytest.raises(OutputError, match="is a directory"):
        OutputFile(tmp_path)


def test_the_current_directory_is_never_replaced(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "x").write_text("mine")
    for p in (".", str(tmp_path), ".."):
        with pytest.raises(OutputError, match="is the current directory or contains it"):
            OutputDir(p, "learn", force=True)
    assert (tmp_path / "x").read_text() == "mine"
