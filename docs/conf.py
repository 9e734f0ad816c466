"""Sphinx configuration for dmirl's documentation site.

Build: ``python -m sphinx -W --keep-going -b html docs docs/_build/html``
(``pip install -e ".[docs]"``). The Markdown pages of docs/ are the user guide
(myst-parser); the API reference is written at build time from the packages'
``__all__`` (``_write_api_pages`` below), and the CLI reference from
``dmirl.cli.build_parser`` (sphinx-argparse), so neither can drift from the code.
The gallery (sphinx-gallery) runs every ``examples/gallery/plot_*.py`` at build
time and shows what it prints and draws.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"
if SRC.is_dir() and str(SRC) not in sys.path:
    # a source checkout documents its own code, installed or not
    sys.path.insert(0, str(SRC))

import dmirl  # noqa: E402

project = "dmirl"
author = "dmirl developers"
copyright = "dmirl developers"
release = dmirl.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "sphinxarg.ext",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# docs/results*/ are data written by `dmirl reproduce`: their reports (FIG.md) are
# pages of the site (linked from RESULTS.md and comparison.md); their CSV/JSON/PNG
# files are downloads of those pages.
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "auto_examples/*.ipynb",
                    "auto_examples/*.py", "auto_examples/*.zip"]

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 4

# numpydoc renders the docstrings as written; its validation is not run (the house
# style's docstrings are checked by the tests), and class members are listed by
# autodoc once, not a second time by numpydoc.
numpydoc_show_class_members = False
numpydoc_show_inherited_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"  # the numpydoc Parameters sections carry the types
autodoc_mock_imports: list[str] = []
autosummary_generate = False

html_theme = "furo"
html_title = f"dmirl {release}"

# --- the gallery: executed at every build, a failing example fails the build -------
sphinx_gallery_conf = {
    "examples_dirs": str(HERE.parent / "examples" / "gallery"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "within_subsection_order": "FileNameSortKey",
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
    "download_all_examples": False,
    "remove_config_comments": True,
    "matplotlib_animations": False,
    "image_scrapers": ("matplotlib",),
    "reference_url": {"dmirl": None},
    "backreferences_dir": None,
    "show_memory": False,
    "plot_gallery": "True",
}
html_static_path: list[str] = []

# --- the API reference, written from the code ---------------------------------------

# The public subpackages, in the order of the reference (core first, then the floors
# above it; docs/design.md, "Architecture").
PUBLIC_PACKAGES = [
    "dmirl.mdp",
    "dmirl.estimators",
    "dmirl.ratings",
    "dmirl.scaling",
    "dmirl.evaluation",
    "dmirl.trajectories",
    "dmirl.proposals",
    "dmirl.bounds",
    "dmirl.hardness",
    "dmirl.targeting",
    "dmirl.linalg",
    "dmirl.io",
    "dmirl.active",
    "dmirl.baselines",
    "dmirl.terrain",
    "dmirl.experiments",
    "dmirl.experiments.protocols",
    "dmirl.integrations",
    "dmirl.judge",
]
API_DIR = HERE / "api"


def _public_submodules(package) -> list[str]:
    """Submodules of a package without ``__all__`` that import without a deprecation."""
    names = []
    for info in pkgutil.iter_modules(package.__path__):
        if info.name.startswith("_"):
            continue
        name = f"{package.__name__}.{info.name}"
        with warnings.catch_warnings():
            warnings.simplefilter("error", DeprecationWarning)
            warnings.simplefilter("error", FutureWarning)
            try:
                importlib.import_module(name)
            except (DeprecationWarning, FutureWarning):
                continue  # a deprecated alias module: documented by its new home
        names.append(name)
    return names


def _write(path: Path, text: str) -> None:
    # rewrite only on change, so an incremental build does not re-read every page
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def _title(text: str) -> str:
    return f"{text}\n{'=' * len(text)}\n"


def _write_api_pages() -> None:
    """docs/api/*.rst: one page for ``dmirl`` and one per public subpackage.

    An object is documented once, where it is first met (``dmirl.__all__`` first):
    a later package that re-exports it lists it as a link instead, so the
    reference has no duplicate targets.
    """
    API_DIR.mkdir(exist_ok=True)
    seen: dict[int, str] = {}
    pages = []

    lines = [_title("dmirl (top level)"), ".. automodule:: dmirl", "   :no-members:", ""]
    for name in dmirl.__all__:
        obj = getattr(dmirl, name)
        seen[id(obj)] = f"dmirl.{name}"
        directive = "autoclass" if isinstance(obj, type) else "autofunction"
        if directive == "autoclass":
            lines += [f".. autoclass:: dmirl.{name}", "   :members:", ""]
        else:
            lines += [f".. autofunction:: dmirl.{name}", ""]
    _write(API_DIR / "dmirl.rst", "\n".join(lines))
    pages.append("dmirl")

    for pkg_name in PUBLIC_PACKAGES:
        pkg = importlib.import_module(pkg_name)
        lines = [_title(pkg_name)]
        exported = getattr(pkg, "__all__", None)
        if exported is not None:
            here, elsewhere = [], []
            for name in exported:
                obj = getattr(pkg, name)
                if id(obj) in seen:
                    elsewhere.append((name, seen[id(obj)]))
                else:
                    seen[id(obj)] = f"{pkg_name}.{name}"
                    here.append(name)
            lines += [f".. automodule:: {pkg_name}", "   :no-members:", ""]
            if elsewhere:
                lines += ["Also exported here, documented with their first home:", ""]
                lines += [f"* ``{name}``: :py:obj:`{target}`" for name, target in elsewhere]
                lines.append("")
            for name in here:
                obj = getattr(pkg, name)
                full = f"{pkg_name}.{name}"
                if isinstance(obj, type):
                    lines += [f".. autoclass:: {full}", "   :members:", ""]
                elif callable(obj):
                    lines += [f".. autofunction:: {full}", ""]
                else:
                    # a constant: its name and value (autodata would show its type's docstring)
                    value = repr(obj)
                    value = value if len(value) <= 200 else value[:197] + "..."
                    lines += [f".. py:data:: {full}", f"   :value: {value}", ""]
        else:
            # no __all__: the package's docstring, then each public module's own names
            lines += [f".. automodule:: {pkg_name}", "   :no-members:", ""]
            for mod in _public_submodules(pkg):
                if mod in PUBLIC_PACKAGES:
                    continue
                module = importlib.import_module(mod)
                known = [
                    n
                    for n, o in vars(module).items()
                    if id(o) in seen and getattr(o, "__module__", None) == mod
                ]
                lines += [f".. automodule:: {mod}", "   :members:"]
                if known:
                    lines.append("   :exclude-members: " + ", ".join(known))
                lines.append("")
        _write(API_DIR / f"{pkg_name}.rst", "\n".join(lines))
        pages.append(pkg_name)

    index = [_title("API reference"), ""]
    index += [
        "Every name of ``dmirl.__all__`` and of the public subpackages, from their "
        "docstrings (numpydoc). This page is written by ``docs/conf.py`` at build time.",
        "",
        ".. toctree::",
        "   :maxdepth: 1",
        "",
    ]
    index += [f"   {p}" for p in pages]
    _write(API_DIR / "index.rst", "\n".join(index) + "\n")


def _skip_member(app, what, name, obj, skip, options):
    """Leave out scikit-learn's generated ``set_*_request`` metadata-routing methods."""
    if name.startswith("set_") and name.endswith("_request"):
        return True
    return None


def setup(app):
    app.connect("autodoc-skip-member", _skip_member)


_write_api_pages()
