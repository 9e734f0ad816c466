import pytest

from dmirl.mdp import _compiled


@pytest.fixture(autouse=True, params=["compiled", "numpy"])
def solver_path(request, monkeypatch):
    """Run every test here on both solver paths: numba kernels and pure numpy.

    The compiled path is switched off by monkeypatching ``_compiled.available``;
    outside the tests, ``DMIRL_NO_NUMBA=1`` in the environment does the same.
    """
    if request.param == "compiled":
        if not _compiled.available():
            pytest.skip("numba is not installed (the 'fast' extra)")
    else:
        monkeypatch.setattr(_compiled, "available", lambda: False)
    return request.param
