"""Seeds come from the config alone and are the ones the published CSVs record."""

import csv
import zlib
from pathlib import Path

import numpy as np
import pytest

from dmirl.experiments import load_config, seeding
from dmirl.experiments.protocols.active_selection import load_active_config
from dmirl.experiments.protocols.method_comparison import load_compare_config

DOCS = Path(__file__).resolve().parents[2] / "docs"


def _seeds(path, key_columns):
    """``{key: seed}`` of a published CSV, one entry per distinct key (checked unique)."""
    out = {}
    with open(path, encoding="utf-8", newline="") as fh:
        for row in csv.DictReader(fh):
            key = tuple(row[c] for c in key_columns)
            assert out.setdefault(key, int(row["seed"])) == int(row["seed"])
    return out


def test_words_are_crc32_of_utf8_and_micro_levels():
    assert seeding.word("eta") == zlib.crc32(b"eta")
    assert seeding.word("α") == zlib.crc32(b"\xce\xb1")
    assert [seeding.level_word(x) for x in (0, 0.25, 2, 0.1 + 0.2)] == [0, 250_000,
                                                                       2_000_000, 300_000]


def test_seed_from_is_the_first_32_bit_word_of_the_seed_sequence():
    want = np.random.SeedSequence([3, 7, 11]).generate_state(1, np.uint32)[0]
    assert seeding.seed_from(3, 7, 11) == int(want)


def test_active_trial_seeds_are_the_published_ones():
    cfg = load_active_config()
    recorded = _seeds(DOCS / "results" / "active.csv", ("trial",))
    assert len(recorded) == cfg.trials
    assert {(str(t),): cfg.trial_seed(t) for t in range(cfg.trials)} == recorded


def test_comparison_trial_seeds_are_the_figures_and_the_published_ones():
    cfg = load_compare_config()
    recorded = _seeds(DOCS / "results_compare" / "compare.csv", ("protocol", "trial"))
    want = {}
    for proto in cfg.protocols:
        exp = proto.experiment()
        for t in range(exp.trials.count):
            want[(proto.name, str(t))] = seeding.trial_seed(exp, t)
            # the protocol's trial t is its figure's trial t
            assert want[(proto.name, str(t))] == seeding.trial_seed(load_config(proto.figure), t)
    assert want == recorded


@pytest.mark.parametrize("name", ["fig1d_estimators", "fig2c_estimators"])
def test_companion_trial_seeds_are_the_published_ones(name):
    cfg = load_config(name)
    recorded = _seeds(DOCS / "results" / f"{name}.csv", ("trial",))
    assert {(str(t),): seeding.trial_seed(cfg, t) for t in range(cfg.trials.count)} == recorded
