"""Sphinx configuration of absmc's documentation site (``sphinx-build -W -b html docs OUT``).

Nothing is fetched at build time: no intersphinx, no remote images; the theme (furo) and the
Markdown parser (MyST) come from the ``docs`` extra (``pip install -e ".[docs]"``).
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import absmc  # noqa: E402

project = "absmc"
author = "absmc developers"
copyright = "2022–2026, absmc developers"  # noqa: A001
release = absmc.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "sphinx.ext.mathjax",
    "absmc_api",  # docs/_ext/absmc_api.py: every public name documented, aliases resolved
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# Files under docs/ that are data or generated outputs, not pages: the run outputs of
# `absmc paper --out docs/paper` and `absmc check ... --out docs/check-ur5`, the scripts and
# data files that the guide shows with literalinclude.
exclude_patterns = ["_build", "paper/comparison.md", "examples", "check-ur5", "benchmark",
                    "Thumbs.db", ".DS_Store"]

myst_enable_extensions = ["colon_fence", "dollarmath", "deflist"]
myst_heading_anchors = 3  # `[x](design.md#7-any-urdf-arm-...)`-style links to headings

# -- autodoc / napoleon (absmc's docstrings are Google style) ---------------------------
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented_params"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_class_signature = "mixed"
autodoc_preserve_defaults = True
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
napoleon_attr_annotations = True

# -- warnings are errors (tests/test_docs.py builds with -W --keep-going) ---------------
nitpicky = True
# Types of other libraries (and of Python's standard library) that appear in absmc's
# signatures and bases and have no page here: intersphinx is off, nothing is fetched at
# build time. absmc's own names never belong here (docs/_ext/absmc_api.py resolves them).
nitpick_ignore = [
    ("py:class", "abc.ABC"),
    ("py:class", "pathlib.Path"),
    ("py:class", "collections.abc.Callable"),
    ("py:class", "collections.abc.Mapping"),
    ("py:class", "collections.abc.Sequence"),
    ("py:class", "collections.abc.Iterable"),
    ("py:class", "collections.abc.Iterator"),
    ("py:class", "numpy.ndarray"),
    ("py:class", "np.ndarray"),
    ("py:class", "numpy.random.Generator"),
    ("py:class", "np.random.Generator"),
    ("py:class", "numpy.typing.ArrayLike"),
    ("py:class", "ArrayLike"),
    ("py:class", "pinocchio.Model"),
    ("py:class", "pin.Model"),
    ("py:class", "pinocchio.Data"),
    ("py:class", "pin.Data"),
    ("py:class", "pinocchio.pinocchio_pywrap_default.Model"),
    ("py:class", "pinocchio.pinocchio_pywrap_default.Data"),
    ("py:class", "pin.GeometryModel"),
    ("py:class", "pinocchio.GeometryModel"),
    ("py:class", "mujoco.MjModel"),
    ("py:class", "mujoco.MjData"),
    ("py:class", "meshcat.Visualizer"),
    ("py:class", "os.PathLike"),
]

# -- HTML --------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"absmc {release}"
html_static_path: list[str] = []
html_show_sourcelink = True
pygments_style = "sphinx"
pygments_dark_style = "monokai"
