"""Saying so, in one line on stderr, when numba is about to compile.

The first run after an install (or an edit of the engine) compiles the compiled parts with
numba: ``invpend simulate lqr`` was silent for 12 of its 17 s, the first Gymnasium steps for
8 s.  Where a compiled function is first called, :func:`load_or_say` loads it from numba's
cache (``invpend._compat.numba_internals.load_cached``) and, when the cache has nothing for the
arguments, says once per process what is being compiled and about how long it takes.
"""

from __future__ import annotations

import sys

from .._compat.numba_internals import load_cached

ENGINE = "the simulation engine"
ENVIRONMENTS = "the environments' step"
#: about how long each compiles on a 2-core machine [s] (the first run after an install, measured)
SECONDS = {ENGINE: 15, ENVIRONMENTS: 10}

_said: set[str] = set()


def message(what: str) -> str:
    """The line said before ``what`` is compiled.

    Parameters
    ----------
    what : str
        :data:`ENGINE` or :data:`ENVIRONMENTS`.

    Returns
    -------
    str
        The line, with about how long it takes [s].
    """
    return f"invpend: compiling {what} once, about {SECONDS[what]} s (numba caches it for later runs)"


def load_or_say(dispatcher, args: tuple, what: str = ENGINE) -> bool:
    """Load ``dispatcher``'s code for ``args`` from numba's cache, or say that it is about to compile.

    Parameters
    ----------
    dispatcher : numba.core.registry.CPUDispatcher
        An ``@njit(cache=True)`` function.
    args : tuple
        The arguments it is about to be called with.
    what : str
        What it is, for the message (:data:`ENGINE`, :data:`ENVIRONMENTS`); said once a process.

    Returns
    -------
    bool
        True if the code was loaded, False if it was not (the line was said when the cache had nothing).
    """
    loaded = load_cached(dispatcher, args)
    if loaded is not False:  # loaded, or nobody can tell (patches off): numba's call does it quietly or not
        return bool(loaded)
    if what not in _said:
        _said.add(what)
        print(message(what), file=sys.stderr, flush=True)
    return False
