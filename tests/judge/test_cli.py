"""``dmirl judge init / import / invite / serve / export`` from the command line."""

from __future__ import annotations

import re

import numpy as np
import pytest

from dmirl.cli import main
from dmirl.judge.storage import Storage
from dmirl.judge.study import Study


def _links(out):
    return re.findall(r"(http://127\.0\.0\.1:8000/join/\S+)", out)


def test_init_on_a_shipped_terrain_prints_links(tmp_path, capsys):
    db = tmp_path / "study.sqlite"
    assert main(["judge", "init", "--terrain", "yell-road", "--trajectories", "6",
                 "--raters-per-trajectory", "2", "--scale", "0:10:0.5", "--judges", "3",
                 "--gold", "2", "--db", str(db)]) == 0
    out = capsys.readouterr().out
    links = _links(out)
    assert len(links) == 4 and "admin:" in out
    st = Storage(db)
    s = Study(st)
    assert len(s.ext_ids) == 8 and sum(g is not None for g in s.gold_scores) == 2
    assert s.Phi.shape == (1350, 5) and s.true_reward.shape == (1350,)
    assert s.quota() == 6 * 2 // 3 + 2
    assert s.public_config()["title"] == "Score the walks"  # the page's word for an item
    for link in links:
        assert st.principal_for_token(link.rsplit("/", 1)[1]) is not None
    st.close()
    # a study is made once
    assert main(["judge", "init", "--db", str(db), "--trajectories", "1"]) == 2
    assert "already exists" in capsys.readouterr().err


def test_init_from_a_terrain_dir_then_import_and_invite(tmp_path, capsys):
    from PIL import Image

    from dmirl import terrain as T

    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, size=(100, 150, 3), dtype=np.uint8)
    labels = rng.integers(0, 5, size=(100, 150))
    t = T.build(img, labels=labels, cell=25, name="mine")
    T.save(t, tmp_path / "terr")
    Image.fromarray(img).save(tmp_path / "mine.png")
    db = tmp_path / "s.sqlite"
    assert main(["judge", "init", "--terrain-dir", str(tmp_path / "terr"), "--trajectories",
                 "0", "--judges", "1", "--scale", "likert5", "--db", str(db)]) == 2
    assert "--image" in capsys.readouterr().err
    assert main(["judge", "init", "--terrain-dir", str(tmp_path / "terr"), "--image",
                 str(tmp_path / "mine.png"), "--trajectories", "0", "--judges", "1",
                 "--scale", "likert5", "--db", str(db)]) == 0
    capsys.readouterr()
    (tmp_path / "t.csv").write_text("trajectory_id,t,state\na,0,0\na,1,1\nb,0,5\nb,1,6\n"
                                    "b,2,7\n")
    (tmp_path / "g.csv").write_text("trajectory_id,score\nb,4\n")
    assert main(["judge", "import", str(tmp_path / "t.csv"), "--gold-scores",
                 str(tmp_path / "g.csv"), "--db", str(db)]) == 0
    assert "added 2 trajectories (1 gold)" in capsys.readouterr().out
    # ids are unique in a study
    assert main(["judge", "import", str(tmp_path / "t.csv"), "--db", str(db)]) == 2
    assert "unique" in capsys.readouterr().err
    assert main(["judge", "invite", "--db", str(db), "--names", "x,y"]) == 0
    assert len(_links(capsys.readouterr().out)) == 2
    assert main(["judge", "invite", "--db", str(db), "--admin"]) == 0
    assert "admin:" in capsys.readouterr().out
    st = Storage(db)
    s = Study(st)
    assert s.ext_ids == ["a", "b"] and s.gold_scores == [None, 4.0]
    assert s.scale.kind == "points" and s.height == 4 and s.width == 6
    assert [j.name for j in st.judges()] == ["judge-1", "x", "y"]
    st.close()


def test_serve_refuses_off_loopback_without_secure_cookies(tmp_path, capsys, monkeypatch):
    import uvicorn

    from dmirl.judge.serving import OPTIONS_ENV, ServeOptions, is_loopback, load_strategy

    db = tmp_path / "s.sqlite"
    assert main(["judge", "init", "--trajectories", "2", "--judges", "1", "--db", str(db)]) == 0
    calls = []
    monkeypatch.setattr(uvicorn, "run",
                        lambda app, host, port, **kw: calls.append((app, host, port, kw)))
    monkeypatch.delenv(OPTIONS_ENV, raising=False)
    assert main(["judge", "serve", "--db", str(db), "--host", "0.0.0.0", "--port", "8123"]) == 2
    assert "--secure-cookies" in capsys.readouterr().err and calls == []
    assert main(["judge", "serve", "--db", str(db), "--host", "0.0.0.0", "--port", "8123",
                 "--insecure-http"]) == 0
    assert "warning: --host 0.0.0.0" in capsys.readouterr().err
    app, host, port, kw = calls.pop()
    assert (app, host, port, kw["factory"]) == ("dmirl.judge.serving:app_from_env", "0.0.0.0",
                                                8123, True)
    import os
    assert ServeOptions.from_env(os.environ[OPTIONS_ENV]).base_url == "http://0.0.0.0:8123"
    assert main(["judge", "serve", "--db", str(db), "--host", "0.0.0.0", "--secure-cookies",
                 "--base-url", "https://example.org/study/", "--root-path", "study"]) == 0
    err = capsys.readouterr()
    assert "warning" not in err.err and "at https://example.org/study " in err.out
    opts = ServeOptions.from_env(os.environ[OPTIONS_ENV])
    assert (opts.base_url, opts.root_path) == ("https://example.org/study", "/study")
    assert main(["judge", "serve", "--db", str(db)]) == 0
    assert "warning" not in capsys.readouterr().err
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("192.168.1.4")
    assert load_strategy("dmirl.judge.assignment:RandomAssignment").select
    for bad in ("nope", "dmirl.judge.assignment:Nothing", "json:dumps"):
        with pytest.raises(ValueError, match="--strategy"):
            load_strategy(bad)
    assert main(["judge", "serve", "--db", str(tmp_path / "none.sqlite")]) == 2
    assert "no such study" in capsys.readouterr().err
    for bad in (["--base-url", "ftp://x"], ["--root-path", "/a b"], ["--workers", "0"]):
        assert main(["judge", "serve", "--db", str(db), *bad]) == 2
        assert bad[0] in capsys.readouterr().err


def test_export_writes_atomically_and_separates_cant_judge(tmp_path, capsys):
    from .conftest import make_study

    db = str(tmp_path / "s.sqlite")
    st = make_study(db, n=3, k=1)
    jid, _ = st.add_judge("a")
    st.try_claim(jid, 0, 1000.0, 600)
    st.submit_score(jid, 0, 3.0, "s1", 1000.0)
    st.try_claim(jid, 1, 1000.0, 600)
    st.submit_cant_judge(jid, 1, "c1", 1000.0)
    st.close()
    out = tmp_path / "out" / "scores.csv"
    assert main(["judge", "export", "--db", db, "--out", str(out)]) == 0
    assert out.read_text().splitlines()[1].startswith("t000,3.0,1,a,")
    cant = (tmp_path / "out" / "scores.cant_judge.csv").read_text().splitlines()
    assert len(cant) == 2 and cant[1].startswith("t001,1,a,")
    assert [p.name for p in (tmp_path / "out").iterdir() if p.name.startswith(".")] == []
    printed = capsys.readouterr().out
    # one score: the summary says why there is no agreement yet instead of printing numbers
    assert "agreement of the raw scores:" in printed
    assert "ICC: one judge only" in printed and "warning" not in printed
    assert main(["judge", "export", "--db", db, "--out", str(out), "--calibration",
                 "zscore"]) == 0
    assert "calibration" in capsys.readouterr().out


def _tree(root):
    """Every path under ``root`` (hidden ones too) -> its bytes, or None for a directory."""
    return {str(p.relative_to(root)): (None if p.is_dir() else p.read_bytes())
            for p in sorted(root.rglob("*"))}


def _one_error(capsys, *names):
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("dmirl judge export: error: ")
    for n in names:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture
def exported(tmp_path, capsys):
    """A study with one score, exported with all four files into ``tmp_path/out``; then a
    second score, so that a new export would change scores.csv. Returns (db, argv)."""
    from .conftest import make_study

    db = str(tmp_path / "s.sqlite")
    st = make_study(db, n=3, k=1)
    jid, _ = st.add_judge("a")
    st.try_claim(jid, 0, 1000.0, 600)
    st.submit_score(jid, 0, 3.0, "s1", 1000.0)
    d = tmp_path / "out"
    argv = ["judge", "export", "--db", db, "--out", str(d / "scores.csv"), "--trajectories",
            str(d / "t.csv"), "--features", str(d / "phi.npy")]
    assert main(argv) == 0
    st.try_claim(jid, 1, 1001.0, 600)
    st.submit_score(jid, 1, 7.0, "s2", 1001.0)
    st.close()
    capsys.readouterr()
    return db, argv


def test_export_failure_changes_no_file(exported, tmp_path, monkeypatch, capsys):
    import os

    from dmirl.judge.storage import Storage

    db, argv = exported
    before = _tree(tmp_path / "out")
    assert sorted(before) == ["phi.npy", "scores.cant_judge.csv", "scores.csv", "t.csv"]
    real_blob, real_fsync = Storage.blob, os.fsync
    with monkeypatch.context() as m:  # the study's features are broken
        m.setattr(Storage, "blob", lambda self, name: b"not an array"
                  if name == "features.npy" else real_blob(self, name))
        assert main(argv) == 2
    _one_error(capsys, "--features", "not a readable .npy array")
    assert _tree(tmp_path / "out") == before
    calls = []

    def fsync(fd):
        calls.append(fd)
        if len(calls) == 4:  # the disk fills up at the last of the four files
            raise OSError(28, "No space left on device")
        real_fsync(fd)

    with monkeypatch.context() as m:
        m.setattr(os, "fsync", fsync)
        assert main(argv) == 2
    _one_error(capsys, "--features", "phi.npy", "nothing was changed", "No space left")
    assert len(calls) == 4 and _tree(tmp_path / "out") == before  # no temporary left either
    nested = [a.replace(str(tmp_path / "out"), str(tmp_path / "new" / "deep")) for a in argv]
    calls.clear()
    with monkeypatch.context() as m:
        m.setattr(os, "fsync", fsync)
        assert main(nested) == 2
    capsys.readouterr()
    assert not (tmp_path / "new").exists()  # the directories it made are gone again
    assert main(argv) == 0  # and without a failure every file is renewed
    assert _tree(tmp_path / "out")["scores.csv"] != before["scores.csv"]


def test_export_refuses_bad_paths_before_opening_the_study(exported, tmp_path, monkeypatch,
                                                            capsys):
    db, _ = exported
    d = tmp_path / "out"
    before = _tree(tmp_path)

    def no_storage(*a, **k):
        raise AssertionError("the study was opened before the outputs were checked")

    monkeypatch.setattr("dmirl.judge.storage.Storage", no_storage)
    cases = [
        (["--out", str(d)], ["--out", "is a directory"]),
        (["--out", str(tmp_path / "s2.csv"), "--trajectories", str(d)],
         ["--trajectories", "is a directory"]),
        (["--out", str(d / "scores.csv" / "x.csv")], ["--out", "is a file, not a directory"]),
        (["--out", str(d / "a.csv"), "--features", str(d / "a.csv")],
         ["--features", "same file as --out"]),
    ]
    for extra, names in cases:
        assert main(["judge", "export", "--db", db, *extra]) == 2
        _one_error(capsys, *names)
    assert _tree(tmp_path) == before
