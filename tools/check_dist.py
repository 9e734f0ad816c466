"""Check the sdist and the wheel that ``python -m build`` wrote, before any upload.

Usage: ``python tools/check_dist.py dist/`` from the root of a clone (CI runs it in
.ci/run after ``twine check --strict``). Exits 1, listing every problem, if

* a file that git tracks under ``src/dmirl/`` (modules, terrain data, experiment
  configs, the judge app's templates and static files, ``cli/formats.md``,
  ``py.typed``) is missing from the sdist or from the wheel;
* the sdist lacks the project's top-level files or its tests;
* either archive holds a cache or build leftover (``__pycache__``, ``*.pyc``,
  ``.pytest_cache``, ``.hypothesis``, ``.dmirl-cache``, ``docs/_build``, a venv);
* the two archives name different versions.
"""

from __future__ import annotations

import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path, PurePosixPath

TOP_LEVEL = ["pyproject.toml", "README.md", "LICENSE", "CHANGELOG.md", "PKG-INFO"]
CACHE_PARTS = {"__pycache__", ".pytest_cache", ".hypothesis", ".dmirl-cache", "_build",
               ".venv", ".venv-wheel", ".venv-sdist", ".ruff_cache"}


def tracked_package_files(root: Path) -> list[str]:
    """Paths (relative to ``src/``) of every file git tracks under ``src/dmirl``."""
    out = subprocess.run(["git", "ls-files", "src/dmirl"], cwd=root, check=True,
                         capture_output=True, text=True).stdout.split()
    return [str(PurePosixPath(p).relative_to("src")) for p in out]


def caches(names: list[str]) -> list[str]:
    return [n for n in names
            if CACHE_PARTS.intersection(PurePosixPath(n).parts) or n.endswith((".pyc", ".pyo"))]


def check(dist: Path, root: Path) -> list[str]:
    problems = []
    sdists, wheels = sorted(dist.glob("dmirl-*.tar.gz")), sorted(dist.glob("dmirl-*.whl"))
    if len(sdists) != 1 or len(wheels) != 1:
        return [f"{dist}: expected one sdist and one wheel, found {len(sdists)} and {len(wheels)}"]
    with tarfile.open(sdists[0]) as tar:
        members = [m.name for m in tar.getmembers() if m.isfile()]
    prefix = members[0].split("/", 1)[0]
    sdist = {n.split("/", 1)[1] for n in members if "/" in n}
    with zipfile.ZipFile(wheels[0]) as whl:
        wheel = set(whl.namelist())

    wanted = tracked_package_files(root)
    problems += [f"sdist lacks src/{p}" for p in wanted if f"src/{p}" not in sdist]
    problems += [f"wheel lacks {p}" for p in wanted if p not in wheel]
    problems += [f"sdist lacks {p}" for p in TOP_LEVEL if p not in sdist]
    if not any(p.startswith("tests/") and p.endswith(".py") for p in sdist):
        problems.append("sdist holds no tests")
    problems += [f"sdist holds a cache or build leftover: {p}" for p in caches(sorted(sdist))]
    problems += [f"wheel holds a cache or build leftover: {p}" for p in caches(sorted(wheel))]
    version = prefix.removeprefix("dmirl-")
    if not wheels[0].name.startswith(f"dmirl-{version}-"):
        problems.append(f"sdist is version {version}, the wheel is {wheels[0].name}")
    print(f"check_dist: {sdists[0].name} ({len(sdist)} files), {wheels[0].name} "
          f"({len(wheel)} files), {len(wanted)} tracked package files looked for in each")
    return problems


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    problems = check(Path(argv[0]), Path.cwd())
    for p in problems:
        print(f"check_dist: {p}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
