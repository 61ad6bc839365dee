"""Figures: the only package that imports matplotlib.

Functions take result objects and return a ``matplotlib.figure.Figure``;
they never call ``plt.show()``.  Figures are built with the object API
(``Figure``), so no GUI backend is ever touched.
"""

from .responses import (
    double_pid_figure,
    lqr_step_figure,
    open_loop_figure,
    pid_impulse_figure,
    save,
)

__all__ = [
    "double_pid_figure",
    "lqr_step_figure",
    "open_loop_figure",
    "pid_impulse_figure",
    "save",
]
