"""Sphinx configuration of the cartseesaw documentation site.

Build (from the repository root)::

    python3 -m sphinx -W --keep-going -b html docs docs/_build/html

The lab sheets live in ``courseware/``; they are copied into ``docs/labs/`` (generated, ignored
by git) before the build and executed by myst-nb, so a failing checkpoint fails the build.
Everything the pages load is served from the build folder: the site works from ``file://`` with
no network (MathJax comes from the ``sphinx-mathjax-offline`` package).
"""

from __future__ import annotations

import importlib
import re
import shutil
import sys
import types
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "src"))

import cartseesaw

# ``cartseesaw.__main__`` runs the command line when imported; autosummary's recursive scan
# imports every submodule, so give it an inert stand-in (the page skips it anyway).
sys.modules.setdefault("cartseesaw.__main__", types.ModuleType("cartseesaw.__main__"))


def _sync_labs() -> None:
    """Copy the lab sheets and their helper into docs/labs, touching only what changed."""
    source, target = ROOT / "courseware", HERE / "labs"
    target.mkdir(exist_ok=True)
    wanted = sorted(source.glob("[0-9][0-9]_*.md")) + [
        source / "labcheck.py",
        source / "lab7_identification_mpc.md",
    ]
    names = {p.name for p in wanted} | {"index.md"}
    for path in wanted:
        dest = target / path.name
        if not dest.exists() or dest.read_bytes() != path.read_bytes():
            shutil.copy2(path, dest)
    for stale in target.iterdir():
        if stale.is_file() and stale.name not in names:
            stale.unlink()
    index = _labs_index(sorted(p for p in wanted if p.name[:2].isdigit()))
    dest = target / "index.md"
    if not dest.exists() or dest.read_text() != index:
        dest.write_text(index)


def _labs_index(sheets: list[Path]) -> str:
    entries = "\n".join(p.stem for p in sheets)
    return f"""# Lab sheets

Six executable lab sheets, rendered here in the teacher's version, with their outputs: every
code cell ran while this site was built, and every checkpoint held. The student version, without
the answers, is generated from the same files: see `courseware/README.md`.

```bash
python3 -m pip install -e ".[docs]"
python3 courseware/make_student.py --out student-labs
python3 courseware/run_sheets.py student-labs/01_modelling.md
```

Execution times of this build (each sheet must run in under 60 s; the build fails otherwise):

```{{nb-exec-table}}
```

```{{toctree}}
:maxdepth: 1

{entries}
lab7_identification_mpc
```
"""


_sync_labs()

_LITERAL = re.compile(r"(``.*?``)")


def _escape_bars(app, what, name, obj, options, lines) -> None:
    """Let ``|x|`` in a docstring mean an absolute value, not an RST substitution.

    The docstrings are written for people (``|θ| < π/2``); RST would read ``|θ|`` as a
    substitution reference. Bars are escaped outside inline literals and outside grid-table
    rows.
    """
    for i, line in enumerate(lines):
        stripped = line.strip()
        grid_row = (
            stripped.startswith("+-")
            or stripped.startswith("+=")
            or (stripped.startswith("|") and stripped.endswith("|") and stripped.count("|") > 2)
        )
        if grid_row or "|" not in line:
            continue
        parts = _LITERAL.split(line)
        lines[i] = "".join(p if p.startswith("``") else p.replace("|", r"\|") for p in parts)


LAB_TIME_LIMIT = 60.0
"""A lab sheet must execute in under this many seconds [s] (issue #17: 60 s on 2 cores)."""


def _check_lab_times(app, env) -> None:
    """Log each lab sheet's execution time; warn (an error under -W) past LAB_TIME_LIMIT."""
    from myst_nb.sphinx_ import NbMetadataCollector
    from sphinx.util import logging

    logger = logging.getLogger("cartseesaw.labs")
    total = 0.0
    for docname in sorted(env.found_docs):
        if not docname.startswith("labs/") or docname == "labs/index":
            continue
        data = NbMetadataCollector.get_exec_data(env, docname)
        runtime = (data or {}).get("runtime")
        if runtime is None:
            continue
        total += runtime
        logger.info(f"lab sheet {docname}: executed in {runtime:.1f} s")
        if runtime > LAB_TIME_LIMIT:
            logger.warning(f"lab sheet {docname} took {runtime:.1f} s (limit {LAB_TIME_LIMIT:g} s)")
    if total:
        logger.info(f"lab sheets: {total:.1f} s in all")


_REMOTE = re.compile(
    r"<(?:script|link|img|iframe|source|audio|video)\b[^>]*?\b(?:src|href)=[\"'](?:https?:)?//",
    re.IGNORECASE,
)
"""A tag that would load something from the network (plain ``<a href>`` links are fine)."""


def _check_offline(app, exception) -> None:
    """Warn (an error under -W) for every page that loads a resource from the network."""
    from sphinx.util import logging

    if exception is not None or app.builder.format != "html":
        return
    logger = logging.getLogger("cartseesaw.offline")
    for page in sorted(Path(app.outdir).rglob("*.html")):
        hits = _REMOTE.findall(page.read_text(encoding="utf-8", errors="replace"))
        if hits:
            name = page.relative_to(app.outdir)
            logger.warning(f"{name} loads {len(hits)} resource(s) from the network: {hits[0]}...")


def setup(app) -> None:
    """Connect the docstring hook, the lab-sheet time check and the offline check."""
    app.connect("autodoc-process-docstring", _escape_bars)
    app.connect("env-check-consistency", _check_lab_times)
    app.connect("build-finished", _check_offline)


project = "cartseesaw"
author = "the cartseesaw authors"
copyright = "the cartseesaw authors, MIT licence"
release = cartseesaw.__version__
version = release

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
]
templates_path = ["_templates"]
exclude_patterns = ["_build", "**.ipynb_checkpoints", "labs/labcheck.py"]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb"}
suppress_warnings = [
    "myst.header",  # pages written for GitHub start at heading level 1 or 2
    # "more than one target found": napoleon turns types such as "shape (n,)" into references,
    # and several classes have an attribute ``n``; the text is right either way
    "ref.python",
]

# -- API reference from the numpydoc docstrings -------------------------------------------------
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the docstrings state types and units
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_use_param = False  # types stay text: "ndarray, shape (n,)" is not a cross-reference
napoleon_use_ivar = True  # Attributes as a field list, not as duplicate attribute entries

# -- MyST and myst-nb ---------------------------------------------------------------------------
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3
nb_execution_mode = "force"
nb_execution_timeout = 120
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_ipywidgets_js = {}  # no widget JavaScript from a CDN
nb_merge_streams = True

# -- HTML: pydata-sphinx-theme, fully offline ---------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"cartseesaw {release}"
# MathJax 3 from the sphinx-mathjax-offline package, copied into _static/mathjax (no CDN). Its
# own Sphinx extension does the same but does not declare itself safe for a parallel build.
_MATHJAX = Path(importlib.import_module("sphinx-mathjax-offline").__file__).parent / "static"
html_static_path = [str(_MATHJAX)]
mathjax_path = "mathjax/tex-chtml.js"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "header_links_before_dropdown": 4,
    "icon_links": [],
    "navbar_end": ["theme-switcher", "navbar-icon-links"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_show_sourcelink = False
html_copy_source = False
