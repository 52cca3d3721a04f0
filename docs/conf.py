"""Sphinx configuration of the satfault-drake docs.

Sphinx, as Drake and python-control build theirs: MyST Markdown pages (myst-nb, which also
renders the notebooks), the CLI reference generated from the argparse parsers
(sphinx-argparse), the Python API from the docstrings (autodoc with napoleon, Google style),
and the scenario and sweep file references generated from their dataclass schemas
(``_ext/schema_doc.py``). CI builds them with warnings as errors (``tests/test_docs.py``).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS / "_ext"))

project = "satfault-drake"
author = "the satfault-drake developers"
copyright = "2026, the satfault-drake developers"

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx-mathjax-offline",  # MathJax served with the pages: they render offline
    "sphinxarg.ext",
    "schema_doc",
    "bench_doc",
]
source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "_ext", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3
# The notebooks are executed by the test suite (tests/test_notebooks.py) and committed with
# cleared outputs; the docs render their text and code.
nb_execution_mode = "off"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
autodoc_member_order = "bysource"
autodoc_typehints = "description"
html_theme = "furo"
html_title = "satfault-drake"
suppress_warnings = ["myst.header"]
# Options such as --force stay as typed (no en dash).
smartquotes = False


def _copy_notebooks(app: object) -> None:
    """The notebooks of ``notebooks/`` rendered as pages of their own (docs/notebooks/)."""
    target = DOCS / "notebooks"
    target.mkdir(exist_ok=True)
    for old in target.glob("*.ipynb"):
        old.unlink()
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        shutil.copyfile(nb, target / nb.name)


def setup(app: object) -> None:
    app.connect("builder-inited", _copy_notebooks)  # type: ignore[attr-defined]
