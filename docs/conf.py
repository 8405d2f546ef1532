"""Sphinx configuration of the lammps-heap documentation (built by .ci/run with
warnings as errors: ``python -m sphinx -W -b html docs docs/_build/html``)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

from lammps_heap import __version__  # noqa: E402

project = "lammps-heap"
author = "lammps-heap developers"
release = version = __version__
extensions = ["myst_parser", "sphinx.ext.autodoc", "heapdocs"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build"]
myst_enable_extensions = ["colon_fence"]
myst_heading_anchors = 3
myst_fence_as_directive = ["mermaid"]
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
html_theme = "alabaster"
html_title = f"lammps-heap {__version__}"
suppress_warnings = ["myst.xref_missing", "myst.header"]
