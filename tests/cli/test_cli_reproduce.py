"""``dmirl reproduce``: a door onto dmirl.experiments (stand-in terrain, quick runs)."""

import csv

import pytest

from dmirl.cli import main


@pytest.fixture
def stand_in(install_stand_in):
    return install_stand_in(big=True, shared_rng=True)


def test_quick_fig1c_writes_csv_png_md(stand_in, tmp_path, capsys):
    code = main(["reproduce", "fig1c", "--quick", "--out", str(tmp_path), "--no-progress"])
    assert code == 0
    with open(tmp_path / "fig1c.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["figure", "condition", "level", "n_trajectories", "trial", "seed", "f"]
    assert len(rows) - 1 == 2 * 3 * 2  # quick: levels x counts x trials
    assert (tmp_path / "fig1c.png").exists() and (tmp_path / "fig1c.md").exists()
    out = capsys.readouterr().out
    assert "fig1c: 12 runs" in out and "floor" in out and "paper" in out
    assert stand_in == ["yell-road"]


def test_all_runs_every_figure_with_overrides(stand_in, tmp_path):
    code = main(["reproduce", "all", "--quick", "--trials", "1", "--seed", "4",
                 "--terrain", "yell-meadow", "--out", str(tmp_path), "--no-progress"])
    assert code == 0
    for fig in ("fig1b", "fig1c", "fig1d", "fig2c"):
        with open(tmp_path / f"{fig}.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        assert rows and {r["trial"] for r in rows} == {"0"}
        assert {r["figure"] for r in rows} == {fig}
    assert set(stand_in) == {"yell-meadow"}
    assert "bins" in (tmp_path / "fig1b.csv").read_text()


def test_jobs_do_not_change_the_csv(stand_in, tmp_path):
    for jobs in ("1", "2"):
        assert main(["reproduce", "fig1b", "--quick", "--jobs", jobs,
                     "--out", str(tmp_path / jobs), "--no-progress"]) == 0
    assert (tmp_path / "1" / "fig1b.csv").read_bytes() == \
        (tmp_path / "2" / "fig1b.csv").read_bytes()


def test_unknown_figure_is_a_usage_error(tmp_path, capsys):
    assert main(["reproduce", "fig7", "--out", str(tmp_path)]) == 2
    assert "unknown figure" in capsys.readouterr().err


def test_scheduler_without_dask_backend_is_a_usage_error(tmp_path, capsys):
    assert main(["reproduce", "fig1c", "--scheduler", "tcp://x:1", "--out",
                 str(tmp_path)]) == 2
    assert "--backend dask" in capsys.readouterr().err


def test_bad_backend_is_rejected_by_the_parser(tmp_path):
    with pytest.raises(SystemExit):
        main(["reproduce", "fig1c", "--backend", "spark"])
