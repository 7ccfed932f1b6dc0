"""Sphinx configuration of the mesocircuit documentation (`make docs` builds it with -W)."""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
# the executed tutorials run in a Jupyter kernel: it must import this checkout and draw off-screen
os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
os.environ.setdefault("MPLBACKEND", "Agg")
# tqdm.auto warns in a kernel without ipywidgets even when its bar is disabled; the pages need not show
# it. The kernels start with an IPython profile of this build's own, whose startup file says so.
_IPYTHONDIR = Path(tempfile.mkdtemp(prefix="mesocircuit-docs-ipython-"))
(_IPYTHONDIR / "profile_default" / "startup").mkdir(parents=True)
(_IPYTHONDIR / "profile_default" / "startup" / "00-docs.py").write_text(
    'import warnings\nwarnings.filterwarnings("ignore", message="IProgress not found")\n')
os.environ["IPYTHONDIR"] = str(_IPYTHONDIR)
atexit.register(shutil.rmtree, _IPYTHONDIR, ignore_errors=True)

import mesocircuit  # noqa: E402

project = "mesocircuit"
author = "the mesocircuit authors"
copyright = "2026, the mesocircuit authors"
release = version = mesocircuit.__version__

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
]

# pages: MyST Markdown; the tutorials are MyST notebooks (text files with a jupytext header)
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb"}
exclude_patterns = ["_build", "jupyter_execute", ".jupyter_cache", "**.ipynb_checkpoints", "figures/README*"]
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
highlight_language = "none"  # indented blocks are commands and their printed output, not Python

# executed tutorials: every cell runs at build time, and a failing cell fails the build
# "force": every build runs every notebook (a cache keyed on the notebook's text would keep outputs
# that a change in the code made wrong); the whole build takes about a minute and a half on 2 cores
nb_execution_mode = "force"
nb_execution_raise_on_error = True
nb_execution_in_temp = True  # each notebook runs in a fresh temporary folder: nothing is written into docs/
nb_execution_timeout = 600
nb_merge_streams = True
nb_execution_show_tb = True

# API reference: one page per name in mesocircuit.__all__ (docs/api.md's autosummary)
autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"members": True, "undoc-members": False, "inherited-members": False}
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks = set()

html_theme = "furo"
html_title = f"mesocircuit {release}"
html_show_sourcelink = False
