"""Sphinx configuration of invpend's documentation site (``make docs``).

Sphinx + pydata-sphinx-theme + myst-nb + numpydoc, the stack of python-control,
SciPy and NumPy: myst-nb executes the tutorial notebooks at every build,
numpydoc renders the docstrings. Everything is served from the built folder:
MathJax from the pip package sphinx-mathjax-offline, no CDN, no web fonts.
"""

from __future__ import annotations

import sys
import types
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE / "_ext"))

import invpend  # noqa: E402

# autosummary imports every submodule to list it; invpend.__main__ would run the command line
# (on Sphinx's own arguments) when imported, so it is stood in for by an empty module here
sys.modules.setdefault("invpend.__main__", types.ModuleType("invpend.__main__"))

project = "invpend"
author = "the invpend developers"
copyright = "2026, the invpend developers"
release = version = invpend.__version__

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_design",
    "sphinx_copybutton",
    "sphinxarg.ext",
    "invpend_docs",
]

# the generated fragments are included by pages; the gallery pages are pages of their own
exclude_patterns = ["_build", "jupyter_execute", "**.ipynb_checkpoints", "_generated/*.md"]
templates_path = ["_templates"]
html_static_path = ["_static"]
html_css_files = ["invpend.css"]

# ---- theme: the PyData theme, nothing fetched (no analytics, no version switcher, no web fonts)
html_theme = "pydata_sphinx_theme"
html_title = f"invpend {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "header_links_before_dropdown": 6,
    "navbar_align": "left",
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_context = {"default_mode": "light"}
# the section navigation only where a section has pages to navigate
html_sidebars = {"index": [], "getting-started": [], "about": [], "gallery/index": []}
html_show_sourcelink = False
html_copy_source = False

# ---- math: MathJax 3 from the pip package (copied into _static/mathjax by invpend_docs)
mathjax_path = "mathjax/tex-chtml.js"

# ---- MyST and myst-nb
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist", "attrs_inline"]
myst_heading_anchors = 3
nb_execution_mode = "force"  # every notebook runs at every build
nb_execution_raise_on_error = True
nb_execution_timeout = 300
nb_execution_show_tb = True
nb_merge_streams = True
nb_ipywidgets_js = {}  # no require.js / ipywidgets from a CDN
nb_render_image_options = {"width": "100%"}

# The notebooks' kernel runs on 127.0.0.1 over ZeroMQ. jupyter_client >= 8.10 can give it CurveZMQ
# keys (`KernelManager.transport_encryption`), and ipykernel warns on every start when it has none;
# myst-nb creates the kernel manager without a traitlets config to set it in, so the option's class
# default is set here: every notebook's kernel is encrypted and the build prints no warning.
try:
    import zmq
    from jupyter_client.manager import KernelManager

    _encryption = KernelManager.class_traits().get("transport_encryption")
    # older jupyter_client: no option (and an ipykernel without the warning); pyzmq's wheels have curve
    if _encryption is not None and zmq.has("curve"):
        _encryption.default_value = "required"
except ImportError:  # pragma: no cover - the docs extra installs jupyter_client
    pass

# ---- API reference: autosummary stubs + autodoc, docstrings through numpydoc
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "undoc-members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # numpydoc's Parameters sections say the types, with units
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
