"""numba's undocumented option and cache internals, each with a fallback to public numba.

- :data:`NO_REFCOUNT`: the options of the integrating kernels, numba's undocumented ``_nrt=False``
  (compile without reference counting).  The kernels allocate nothing (their callers hand them every
  array), and counting the references to the arrays in the bundles, which every inlined piece
  re-binds, made the closed loop's right-hand side about 20 times slower than its arithmetic (290 ns
  against 14 ns, measured here).  Fallback (a numba whose options have no ``_nrt``, found by looking
  for the option, not at the version; or the patches off): no option, numba counts references;
  the same numbers, slower.
- :func:`load_cached`: a compiled function's code loaded from numba's cache without numba's full
  start-up (``invpend simulate``'s first call, benchmarks/bench_startup.py).  Fallback (anything in
  this numba not as expected, or the patches off): nothing is loaded, numba loads the cache (or
  compiles) on the first call as usual.
- :func:`fixed_tuple`: a 1-d array's first n entries as a tuple, in public numba
  (:func:`numba.extending.overload`), in place of numba's internal ``numba.np.unsafe.ndarray.to_fixed_tuple``:
  the same values, no patch needed.

``INVPEND_NO_PATCHES=1`` takes every fallback (read once, at import).
"""

from __future__ import annotations

from numba import types
from numba.extending import overload

from . import patches_enabled


def _accepts_nrt_option() -> bool:
    """Whether this numba's CPU target has the ``_nrt`` option (mapped to its ``nrt`` flag)."""
    try:
        from numba.core.cpu import CPUTargetOptions
        from numba.core.options import TargetOptions

        mapping = getattr(CPUTargetOptions, "_nrt", None)
        return isinstance(mapping, TargetOptions.Mapping) and mapping.flag_name == "nrt"
    except Exception:  # noqa: BLE001 - another numba: compile with reference counting
        return False


#: the options (to add to ``njit``'s) of the kernels that run without numba's reference counting
NO_REFCOUNT: dict = {"_nrt": False} if patches_enabled() and _accepts_nrt_option() else {}


def load_cached(dispatcher, args: tuple) -> bool | None:
    """Load ``dispatcher``'s compiled code for ``args`` from numba's cache, if it is there.

    The first call of any numba function, even one whose machine code is in the cache, makes
    numba initialise its whole compiler (import some forty implementation modules and register
    a few thousand typing and lowering rules): about 0.15 s of the 0.23 s that ``invpend
    simulate``'s first call costs here.  Loading cached code needs none of that, only numba's
    runtime.  When the cache has nothing for the arguments (the first run after an install or an
    edit), anything in this numba differs from what this expects, or the patches are off, it does
    nothing and numba loads or compiles on the call as usual.

    Parameters
    ----------
    dispatcher : numba.core.registry.CPUDispatcher
        An ``@njit(cache=True)`` function.
    args : tuple
        The arguments it is about to be called with.

    Returns
    -------
    bool or None
        True if the code was loaded (or already was), False if the cache has nothing for the arguments
        (numba compiles on the call), None if this cannot tell (patches off, or another numba): numba
        loads or compiles on the call as usual.
    """
    if dispatcher.overloads:
        return True
    if not patches_enabled():
        return None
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
        return None


def fixed_tuple(array, length):
    """``array[:length]`` as a tuple (``length`` a compile-time constant in compiled code).

    Parameters
    ----------
    array : ndarray
        A 1-d array of at least ``length`` entries.
    length : int
        How many.

    Returns
    -------
    tuple
        ``(array[0], ..., array[length - 1])``.
    """
    return tuple(array[:length])


@overload(fixed_tuple, prefer_literal=True)
def _fixed_tuple_impl(array, length):
    if not (isinstance(array, types.Array) and array.ndim == 1 and isinstance(length, types.IntegerLiteral)):
        return None
    items = "".join(f"array[{i}], " for i in range(length.literal_value))
    namespace: dict = {}
    exec(f"def impl(array, length):\n    return ({items})\n", namespace)  # noqa: S102 - a fixed template
    return namespace["impl"]
