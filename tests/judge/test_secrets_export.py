"""No command prints a database password; exported text cells never start a formula;
the database may come from DMIRL_JUDGE_DB."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from dmirl import io as dio
from dmirl.cli import main
from dmirl.judge.export import safe_cell
from dmirl.judge.storage import mask_url

from .conftest import make_study


def test_mask_url_hides_the_password_only():
    assert mask_url("postgresql+psycopg://u:s3cret@h:5432/db") == \
        "postgresql+psycopg://u:***@h:5432/db"
    assert mask_url("postgresql+psycopg://u@h/db") == "postgresql+psycopg://u@h/db"
    assert mask_url("/tmp/s.sqlite") == "/tmp/s.sqlite"


def test_no_command_prints_the_password(capsys, monkeypatch):
    import os
    base = os.environ.get("DMIRL_TEST_PG_URL")
    if not base:
        pytest.skip("needs DMIRL_TEST_PG_URL")
    import sqlalchemy as sa

    from .conftest import _drop_pg, _pg_database
    url, conninfo, name = _pg_database()
    try:
        # trust authentication ignores the password, so a made-up one reaches the prints
        secret = "s3cretPW"
        with_pw = str(sa.engine.make_url(url).set(password=secret).render_as_string(
            hide_password=False))
        assert main(["judge", "init", "--db", with_pw, "--trajectories", "3",
                     "--judges", "1"]) == 0
        for argv in (["judge", "status", "--db", with_pw], ["judge", "pause", "--db", with_pw],
                     ["judge", "invite", "--db", with_pw]):
            assert main(argv) == 0
        monkeypatch.setenv("DMIRL_JUDGE_DB", with_pw)
        assert main(["judge", "status"]) == 0  # the URL from the environment
        assert main(["judge", "init", "--trajectories", "1"]) == 2  # already a study
        out = capsys.readouterr()
        assert secret not in out.out + out.err
        assert "***" in out.out
    finally:
        _drop_pg(conninfo, name)


def test_db_is_required_without_the_environment_variable(capsys, monkeypatch):
    monkeypatch.delenv("DMIRL_JUDGE_DB", raising=False)
    assert main(["judge", "status"]) == 2
    assert "DMIRL_JUDGE_DB" in capsys.readouterr().err


@pytest.mark.parametrize("text,want", [
    ("=cmd|' /C calc'!A0", "'=cmd|' /C calc'!A0"), ("+1+2", "'+1+2"), ("-x", "'-x"),
    ("@SUM(A1)", "'@SUM(A1)"), ("\tx", "'\tx"), ("\rx", "'\rx"), ("t001", "t001"),
    ("-3.5", "-3.5"), ("+2", "+2"), ("", "")])
def test_safe_cell(text, want):
    assert safe_cell(text) == want


def test_export_escapes_text_cells_and_keeps_numbers(tmp_path):
    db = str(tmp_path / "s.sqlite")
    st = make_study(db, n=1, k=1)
    st.add_trajectories(["=cmd|' /C calc'!A0", "-7"], [[0, 1, 2], [3, 4, 5]])
    jid, _ = st.add_judge("@evil")
    for tid, value in ((1, -3.5), (2, 2.0)):
        st.try_claim(jid, tid, 1e9, 600)
        st.submit_score(jid, tid, value, f"s{tid}", 1e9)
    st.close()
    out, trajs = tmp_path / "scores.csv", tmp_path / "t.csv"
    assert main(["judge", "export", "--db", db, "--out", str(out),
                 "--trajectories", str(trajs)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert [r["trajectory_id"] for r in rows] == ["'=cmd|' /C calc'!A0", "-7"]
    assert [r["judge_name"] for r in rows] == ["'@evil"] * 2
    assert [float(r["score"]) for r in rows] == [-3.5, 2.0]
    for r in csv.reader(out.open()):
        assert not any(c.startswith(("=", "+", "@", "\t", "\r")) for c in r)
    # dmirl learn's readers join the two files on the same escaped ids
    T, ids = dio.read_trajectories(trajs, n_states=80)
    rows_idx, scores, _ = dio.read_scores(out, ids)
    assert np.allclose(sorted(scores), [-3.5, 2.0]) and len(rows_idx) == 2
