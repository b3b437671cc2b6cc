"""Sphinx configuration of robust_ctrl's documentation.

Build: ``.venv/bin/sphinx-build -W docs docs/_build/html`` from the
repository root. The build is offline by construction: no intersphinx, no
link check, no remote asset (the theme's fonts and scripts are its own
files, and no page uses math, whose renderer would load MathJax from a
network). ``tests/test_docs.py`` builds it with warnings as errors and
checks every internal link of the HTML it produces.
"""

from __future__ import annotations

import importlib.metadata
import re
import sys
from pathlib import Path

from sphinx.application import Sphinx

project = "robust_ctrl"
author = "the robust_ctrl developers"
copyright = "the robust_ctrl developers"
release = importlib.metadata.version("robust_ctrl")
version = release

# cli_reference.py, beside this file, gives the CLI page its parser
sys.path.insert(0, str(Path(__file__).parent))

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinxarg.ext",
]

source_suffix = {".md": "markdown"}
# "--reference" and '...' stay as typed (a command line, not typography)
smartquotes = False
root_doc = "index"
exclude_patterns = ["_build"]

# MyST: anchors for the headings down to ###, so that links such as
# guides/speed.md#an-automatic-physics-step resolve (and are checked)
myst_heading_anchors = 3

# autodoc documents each wing's public face: its __init__'s __all__
autodoc_default_options = {
    "members": True,
    "show-inheritance": True,
}
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_class_signature = "separated"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
# the attributes a docstring lists are fields of its class, not second
# descriptions of the members autodoc documents
napoleon_use_ivar = True

html_theme = "furo"
html_title = f"robust_ctrl {release}"
html_static_path: list[str] = []
html_show_sourcelink = False
# no search index served from anywhere but the built folder
html_copy_source = False

#: An inline literal (``...``): its text is shown as written.
_LITERAL = re.compile(r"(``.+?``)")


def _absolute_values_as_text(lines: list[str]) -> list[str]:
    """``lines`` with each ``|`` outside literals escaped for reStructuredText.

    The docstrings are written to be read as text, where ``|e|`` is an
    absolute value; reStructuredText would read it as a substitution. Inline
    literals and literal blocks (after a line ending in ``::``) keep theirs.
    """
    out = []
    block_indent: int | None = None
    for line in lines:
        indent = len(line) - len(line.lstrip())
        if block_indent is not None and line.strip() and indent <= block_indent:
            block_indent = None
        if block_indent is None:
            parts = _LITERAL.split(line)
            line = "".join(
                p if i % 2 else re.sub(r"(?<!\\)\|", r"\\|", p)
                for i, p in enumerate(parts)
            )
            if line.rstrip().endswith("::"):
                block_indent = indent
        out.append(line)
    return out


def _escape_docstring(
    app: Sphinx, what: str, name: str, obj: object, options: object, lines: list[str]
) -> None:
    lines[:] = _absolute_values_as_text(lines)


def setup(app: Sphinx) -> None:
    """Read ``|x|`` in docstrings as text (after napoleon's rewriting)."""
    app.connect("autodoc-process-docstring", _escape_docstring, priority=600)
