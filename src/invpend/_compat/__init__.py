"""Every use of a dependency's private or internal API, each with a fallback to public API.

Nothing outside this package touches a dependency's private names (``python
../shared/tools/house_check.py`` checks it).  Each module here guards one dependency:

- :mod:`invpend._compat.numba_internals`: numba's options and cache internals;
- :mod:`invpend._compat.bokeh_internals`: Bokeh/Panel server internals and the BokehJS paint shim.

``INVPEND_NO_PATCHES=1`` in the environment turns every one of them off: each then takes its
public-API fallback, which may be slower, never wrong.  The versions each was tested with are
the upper bounds in ``pyproject.toml`` and the pins in ``constraints.txt``.
"""

from __future__ import annotations

import os

#: the environment variable that turns every patch off
ENV = "INVPEND_NO_PATCHES"


def patches_enabled() -> bool:
    """True unless ``INVPEND_NO_PATCHES`` is set to a non-empty value other than ``0``."""
    return os.environ.get(ENV, "") in ("", "0")
