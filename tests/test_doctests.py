"""The examples of the docstrings and of the user guide's self-contained code run.

* Every module of ``src/dmirl`` whose docstrings hold an example (``>>>``) is run
  through :mod:`doctest` (what ``pytest --doctest-modules src/dmirl`` would do, but
  from the README's test command, so CI needs no second one).
* The Python code blocks of the pages that are complete programs (README.md's
  quick start and Gymnasium lines, the site's front page, docs/terrain.md) are
  executed as they are. The other pages' blocks are fragments that continue their
  prose (``M``, ``v`` and ``mdp`` come from the text) and are not run here.
"""

from __future__ import annotations

import doctest
import importlib
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "dmirl"


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


# found by reading the files, so collection imports nothing
MODULES = sorted(_module_name(p) for p in SRC.rglob("*.py") if ">>> " in p.read_text())
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def test_the_public_entry_points_have_examples():
    # the names a user meets first each show one (their module is in MODULES)
    import dmirl
    from dmirl import bounds

    for obj in (dmirl.DMIRL, dmirl.BayesianDMIRL, dmirl.DMIRLCV, dmirl.TabularMDP,
                dmirl.solve, dmirl.grid_mdp, dmirl.rollout, dmirl.SyntheticJudge,
                dmirl.discounted_feature_sums, dmirl.learning_score, dmirl.FeatureScaler,
                bounds.BoundReport, bounds.evaluation_bound, bounds.suboptimality_bound,
                bounds.representation_cost):
        assert obj.__doc__ and ">>> " in obj.__doc__, f"{obj.__qualname__}: no example"
        assert "+SKIP" not in obj.__doc__, f"{obj.__qualname__}: a skipped example"


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    tests = [t for t in doctest.DocTestFinder(exclude_empty=True).find(module, name)
             if t.examples]
    assert tests, f"{name}: has '>>> ' in its source but no example doctest finds"
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    with np.printoptions(legacy="1.25"), warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        for test in tests:
            runner.run(test)
    failed, attempted = runner.summarize(verbose=False)
    assert attempted > 0
    assert failed == 0, f"{name}: {failed} of {attempted} examples failed (output above)"


PAGES = ["README.md", "docs/index.md", "docs/terrain.md"]
FENCE = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def _blocks():
    for page in PAGES:
        if not (ROOT / page).exists():  # an unpacked sdist ships README.md but no docs/
            yield pytest.param(page, "", id=page, marks=pytest.mark.skip(reason="not shipped"))
            continue
        for i, m in enumerate(FENCE.finditer((ROOT / page).read_text())):
            yield pytest.param(page, m.group(1), id=f"{page}:{i}")


@pytest.mark.parametrize(("page", "code"), list(_blocks()))
def test_guide_code_blocks_run(page, code, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    exec(compile(code, f"{page} (code block)", "exec"), {"__name__": "__guide__"})


def test_every_listed_page_has_a_python_block():
    # a page that lost its blocks (or a renamed fence) must not pass silently
    for page in PAGES:
        if (ROOT / page).exists() or (ROOT / ".git").exists():
            assert FENCE.search((ROOT / page).read_text()), page
