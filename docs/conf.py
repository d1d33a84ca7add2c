"""Sphinx configuration of tiltcopter's documentation.

Build it strictly, as the tests do (``tests/test_docs.py``)::

    python -m sphinx -W --keep-going -n -b html docs docs/_build/html

The vehicle-file, scenario-file and command-line references are generated during the build
from the JSON Schemas and the argparse parser (``docs/_ext/tiltcopter_docs.py``).
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent / "src"))      # the checkout's package, installed or not

import tiltcopter  # noqa: E402

project = "tiltcopter"
author = "the tiltcopter authors"
copyright = "the tiltcopter authors"
version = release = tiltcopter.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "tiltcopter_docs",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build"]
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

nitpicky = True
# Names of other projects: this build is offline (no intersphinx), so they cannot resolve.
nitpick_ignore_regex = [
    ("py:.*", r"(numpy|np|scipy|pydantic|gymnasium|gym|pathlib|collections|typing|enum|pyarrow)(\..*)?"),
    ("py:.*", r"(Path|Callable|Sequence|Mapping|Iterable|Any|Literal|NDArray|ndarray|ArrayLike|Self)"),
    ("py:class", r"(float|int|str|bool|dict|list|tuple|object|None|optional|callable)"),
]

autodoc_member_order = "bysource"
autodoc_typehints = "none"           # signatures stay readable; units and shapes are in the docstrings
autodoc_inherit_docstrings = False   # gymnasium's own docstrings are gymnasium's to document
autodoc_mock_imports = ["gymnasium"]  # tiltcopter.rl documents without the rl extra
# NumPy-style sections ("Parameters" over a rule) are converted by tiltcopter_docs, through
# napoleon, in the docstrings that have them; the others are plain reST.

html_theme = "alabaster"
html_title = f"tiltcopter {release}"
html_static_path = []
html_theme_options = {"description": "multirotors with tilting rotors", "fixed_sidebar": False}
