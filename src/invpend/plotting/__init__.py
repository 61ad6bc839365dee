"""Figures: the only package that imports matplotlib.

Functions take result objects and return a ``matplotlib.figure.Figure``;
they never call ``plt.show()``.  Figures are built with the object API
(``Figure``), so no GUI backend is ever touched.
"""

__all__ = [
    "double_pid_figure",
    "lqr_step_figure",
    "open_loop_figure",
    "pid_impulse_figure",
    "save",
]


def __getattr__(name: str):
    # the response figures (and python-control, which their results need) load only when
    # asked for: `invpend simulate` imports invpend.plotting.simulation without them
    if name in __all__:
        from . import responses

        return getattr(responses, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
