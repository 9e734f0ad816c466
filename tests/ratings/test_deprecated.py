"""The modules dmirl.ratings replaced warn on import and hand on the same objects."""

import importlib
import subprocess
import sys

import pytest

import dmirl.ratings as ratings


@pytest.mark.parametrize("old, new", [
    ("dmirl.judges", "dmirl.ratings.synthetic"),
    ("dmirl.judge.agreement", "dmirl.ratings.agreement"),
    ("dmirl.judge.calibration", "dmirl.ratings.calibration"),
])
def test_old_module_warns_and_is_the_new_one(old, new, monkeypatch):
    monkeypatch.delitem(sys.modules, old, raising=False)
    with pytest.warns(DeprecationWarning, match=new):
        mod = importlib.import_module(old)
    replacement = importlib.import_module(new)
    assert mod.__all__ == replacement.__all__
    assert all(getattr(mod, name) is getattr(replacement, name) for name in mod.__all__)


def test_dmirl_exports_the_ratings_objects_without_the_aliases():
    import dmirl

    assert dmirl.SyntheticJudge is ratings.SyntheticJudge
    assert dmirl.true_scores is ratings.true_scores
    code = ("import sys, dmirl, dmirl.ratings; "
            "print(sorted(m for m in sys.modules if m in ('dmirl.judges', 'dmirl.judge')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"  # nor the web app
