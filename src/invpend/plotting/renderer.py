"""Figures drawn in a second process while the command computes.

A command that writes figures (``invpend simulate``) starts a :class:`Renderer` before its
heavy work: on a POSIX system it forks a process that imports matplotlib and draws each
figure it is sent, while this process imports numba and runs the loop; the machine's second
core does the drawing.  A figure goes there as a :class:`Plot` (a plotting function by name
and its arguments, pickled) and comes back as the bytes of each file; this process writes
them, so the figure process never touches the result folder and the folder stays
all-or-nothing (:func:`invpend.files.outputs.write_all`).

What cannot be pickled (a controller holding a solver), and everything when there is no
``fork`` (or other threads are running, or ``INVPEND_FIGURE_PROCESS=0``), is drawn here, in
the same way: the files are the same either way.

An error in the figure process is raised here (an :class:`~invpend.errors.InvpendError` as
itself, so the command still ends with one line and status 2); its warnings are issued here;
Ctrl-C reaches both processes (the terminal signals the whole process group) and the figure
process ends without a word; a figure process that ends by itself, or is left running when
the command fails, is stopped and reaped.
"""

from __future__ import annotations

import dataclasses
import importlib
import io
import os
import pickle
import signal
import threading
import warnings
from collections.abc import Callable
from pathlib import Path

#: set to "0" to draw every figure in the command's own process
ENV = "INVPEND_FIGURE_PROCESS"
#: resolution of the PNG files [dots per inch]
DPI = 110


@dataclasses.dataclass(frozen=True, eq=False)
class Plot:
    """A figure to draw: ``invpend.plotting.<module>.<function>(*args, **kwargs)``.

    Named rather than held, so that it can be pickled to the figure process without this
    process importing matplotlib; calling it draws the figure here.

    Parameters
    ----------
    module : str
        Module of :mod:`invpend.plotting` ("simulation", "diagram", ...).
    function : str
        The figure function in it.
    args : tuple
        Its positional arguments.
    kwargs : dict
        Its keyword arguments.
    """

    module: str
    function: str
    args: tuple = ()
    kwargs: dict = dataclasses.field(default_factory=dict)

    def __call__(self):
        """Draw the figure (returns the ``matplotlib.figure.Figure``)."""
        module = importlib.import_module(f"{__package__}.{self.module}")
        return getattr(module, self.function)(*self.args, **self.kwargs)


def render(make: Callable[[], object], formats: list[tuple[str, bool]], dpi: int = DPI) -> list[bytes]:
    """Draw one figure and save it in each format.

    Parameters
    ----------
    make : callable
        Returns the figure.
    formats : list of (str, bool)
        File format ("png", "svg") and whether to crop to the drawn content.
    dpi : int
        Resolution [dots per inch].

    Returns
    -------
    list of bytes
        Each file's content, in the order of ``formats``.
    """
    fig = make()
    files = []
    for fmt, tight in formats:
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=dpi, bbox_inches="tight" if tight else None)
        files.append(buf.getvalue())
    return files


class Job:
    """A figure on its way: :meth:`files` waits for it (or draws it here)."""

    def __init__(self, renderer: Renderer, make, formats, dpi, remote: bool):
        self._renderer, self._make, self._formats, self._dpi = renderer, make, formats, dpi
        self.remote = remote
        self._files: list[bytes] | None = None

    def files(self) -> list[bytes]:
        """The content of each file (the order of the formats submitted)."""
        if self._files is None:
            if self.remote:
                self._renderer._wait_for(self)
            else:
                self._files = _draw_here(self._make, self._formats, self._dpi)
        return self._files

    def writer(self, i: int) -> Callable[[Path], None]:
        """A writer (path -> None) of the ``i``-th file, for :func:`invpend.files.outputs.write_all`."""

        def write(path: Path) -> None:
            Path(path).write_bytes(self.files()[i])

        return write


class Renderer:
    """Draws figures in a forked process (or here): use as a context manager.

    ``with Renderer.start() as r:`` forks; :meth:`submit` sends a figure; leaving the block
    ends the figure process.
    """

    def __init__(self, pid: int | None = None, jobs=None, results=None):
        self.pid, self._jobs, self._results = pid, jobs, results
        self._queue: list[Job] = []  # remote jobs whose files have not come back, in order
        self._submitted: dict = {}

    @classmethod
    def start(cls) -> Renderer:
        """Fork the figure process now (before the command's heavy imports), if it can be done safely."""
        if os.environ.get(ENV) == "0" or not hasattr(os, "fork") or threading.active_count() > 1:
            return cls()  # a forked copy of a threaded process may inherit a held lock
        jobs_r, jobs_w = os.pipe()
        results_r, results_w = os.pipe()
        # Ctrl-C between the fork and the child's handler would print a traceback from the child
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            pid = os.fork()
        except OSError:
            pid = None
        if pid == 0:  # the figure process: never returns into the command's code
            status = 1
            try:
                os.close(jobs_w)
                os.close(results_r)
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)
                _serve(jobs_r, results_w)
                status = 0
            except KeyboardInterrupt:
                status = 130
            except BaseException:  # noqa: BLE001 - nothing may escape into the parent's stack
                status = 1
            finally:
                os._exit(status)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        os.close(jobs_r)
        os.close(results_w)
        if pid is None:
            os.close(jobs_w)
            os.close(results_r)
            return cls()
        return cls(pid, os.fdopen(jobs_w, "wb"), os.fdopen(results_r, "rb"))

    def submit(self, make, formats: list[tuple[str, bool]], *, key=None, dpi: int = DPI) -> Job:
        """Send a figure to be drawn and saved in each format (a :class:`Job`).

        ``key``: the same key again returns the job already submitted (a figure sent early,
        before the results it is part of were known).
        """
        if key is not None and key in self._submitted:
            return self._submitted[key]
        job = None
        if self.pid is not None:
            try:
                message = pickle.dumps((make, formats, dpi), protocol=pickle.HIGHEST_PROTOCOL)
            except (pickle.PicklingError, TypeError, AttributeError):
                message = None  # drawn here
            if message is not None:
                job = Job(self, make, formats, dpi, remote=True)
                self._jobs.write(message)
                self._jobs.flush()
                self._queue.append(job)
        if job is None:
            job = Job(self, make, formats, dpi, remote=False)
        if key is not None:
            self._submitted[key] = job
        return job

    def _wait_for(self, job: Job) -> None:
        while job._files is None:
            try:
                status, files, caught, error = pickle.load(self._results)
            except EOFError:
                self._lost()
            done = self._queue.pop(0)
            for category, message in caught:  # where the command's warnings are counted
                warnings.warn(message, category, stacklevel=2)
            if status != "ok":
                raise error
            done._files = files

    def _lost(self) -> None:
        """The figure process ended without sending a figure."""
        _, status = os.waitpid(self.pid, 0)
        self.pid = None
        code = os.waitstatus_to_exitcode(status)
        if code in (130, -signal.SIGINT):
            raise KeyboardInterrupt
        raise RuntimeError(f"the figure process ended unexpectedly (exit status {code})")

    def close(self) -> None:
        """End the figure process and reap it.

        Called when every file it drew has come back (or the command failed): nothing it could
        still do is wanted, so it is killed rather than asked.
        """
        if self.pid is None:
            return
        pid, self.pid = self.pid, None
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        for f in (self._jobs, self._results):
            try:
                f.close()
            except OSError:
                pass
        os.waitpid(pid, 0)

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, kind, value, tb) -> None:
        self.close()


def _draw_here(make, formats, dpi) -> list[bytes]:
    import matplotlib

    matplotlib.use("Agg")
    return render(make, formats, dpi)


def _serve(jobs_fd: int, results_fd: int) -> None:
    """The figure process: draw each job read from ``jobs_fd`` and write its files to ``results_fd``.

    Two threads keep the pipes moving (a job or a result larger than a pipe holds would
    otherwise stall the other side); this thread only draws.
    """
    import queue

    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure  # noqa: F401 - what every figure needs, imported while idle

    from . import diagram, simulation  # noqa: F401 - the figures of a run

    jobs: queue.SimpleQueue = queue.SimpleQueue()
    results: queue.SimpleQueue = queue.SimpleQueue()

    def read() -> None:
        with open(jobs_fd, "rb") as f:
            while True:
                try:
                    jobs.put(pickle.load(f))
                except EOFError:
                    jobs.put(None)
                    return

    def write() -> None:
        try:
            with open(results_fd, "wb") as f:
                while (item := results.get()) is not None:
                    f.write(item)
                    f.flush()
        except OSError:  # the command went away
            os._exit(1)

    threading.Thread(target=read, daemon=True).start()
    writer = threading.Thread(target=write, daemon=True)
    writer.start()
    idle = [_load_fonts]  # done while no figure is waiting (the command is still computing)
    while True:
        if idle and jobs.empty():
            idle.pop()()
            continue
        if (job := jobs.get()) is None:
            break
        results.put(_result(*job))
    results.put(None)
    writer.join()


def _load_fonts() -> None:
    """Load the fonts and the math-text parser the figures' labels use (the first label drawn
    pays for them): the labels' symbols, drawn once where nobody sees them."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..conventions import SYMBOLS

    fig = Figure(figsize=(1, 1), dpi=DPI)
    fig.text(0, 0, " ".join(SYMBOLS.values()) + " [rad/s]")
    FigureCanvasAgg(fig).draw()


def _result(make, formats, dpi) -> bytes:
    """The pickled answer to one job: ("ok", files, warnings, None) or ("error", None, warnings, exception)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            files, error = render(make, formats, dpi), None
        except Exception as exc:  # noqa: BLE001 - raised again in the command's process
            files, error = None, exc
    plain = [(w.category, str(w.message)) for w in caught]
    if error is None:
        return pickle.dumps(("ok", files, plain, None), protocol=pickle.HIGHEST_PROTOCOL)
    try:
        return pickle.dumps(("error", None, plain, error), protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:  # noqa: BLE001 - an exception that cannot travel: its text does
        import traceback

        text = "".join(traceback.format_exception(error))
        return pickle.dumps(("error", None, plain, RuntimeError(f"in the figure process:\n{text}")))
