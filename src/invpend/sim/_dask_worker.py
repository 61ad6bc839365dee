"""Preloaded into every Dask worker process of ``invpend sweep --workers`` (distributed's
``preload``): the worker ignores SIGINT.

The terminal's Ctrl-C goes to the whole foreground process group, the local cluster's worker
processes included; a worker it killed turned the sweep's tidy stop (keep the finished chunks,
one line, exit 130) into cancelled futures and tracebacks.  The command alone handles Ctrl-C;
it closes the cluster, which ends the workers with SIGTERM.
"""

from __future__ import annotations

import signal


def dask_setup(worker) -> None:
    """Called by distributed in the worker process as the worker starts.

    Parameters
    ----------
    worker : distributed.Worker
        The starting worker (unused).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
