"""Loading a compiled function from numba's cache without numba's full start-up.

The first call of any numba function, even one whose machine code is in the cache, makes
numba initialise its whole compiler (import some forty implementation modules and register
a few thousand typing and lowering rules): about 0.15 s of the 0.23 s that ``invpend
simulate``'s first call costs here (benchmarks/bench_startup.py).  Loading cached code
needs none of that: only numba's runtime.  :func:`load_cached` loads it so, once, before the
first call; when the cache has nothing for the arguments (the first run after an install or
an edit), or anything in this numba differs from what it expects, it does nothing and numba
compiles on the call as usual.  Nothing is cached here but numba's own compiled code.
"""

from __future__ import annotations


def load_cached(dispatcher, args: tuple) -> bool:
    """Load ``dispatcher``'s compiled code for ``args`` from numba's cache, if it is there.

    Parameters
    ----------
    dispatcher : numba.core.registry.CPUDispatcher
        An ``@njit(cache=True)`` function.
    args : tuple
        The arguments it is about to be called with.

    Returns
    -------
    bool
        True if the code was loaded (or already was), False if numba will compile on the call.
    """
    if dispatcher.overloads:
        return True
    try:
        from numba.core import entrypoints
        from numba.core.compiler_lock import global_compiler_lock
        from numba.core.runtime import rtsys

        ctx = dispatcher.targetctx
        with global_compiler_lock:
            entrypoints.init_all()  # what numba does before any first call
            sig = tuple(dispatcher.typeof_pyval(a) for a in args)
            # the cache's loader refreshes the whole compiler first; the runtime is what loading needs
            ctx.refresh = lambda: rtsys.initialize(ctx)
            try:
                cres = dispatcher._cache.load_overload(sig, ctx)
            finally:
                del ctx.refresh
            if cres is None:
                return False
            # as numba's Dispatcher.compile does with a cache hit
            ctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
            dispatcher.add_overload(cres)
            dispatcher._cache_hits[sig] += 1
            return True
    except Exception:  # noqa: BLE001 - another numba: its own first call does the loading
        return False
