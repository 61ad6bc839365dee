"""Figures drawn in other processes while the command computes.

A command that writes figures (``invpend simulate``) starts a :class:`Renderer` before its
heavy imports: on a POSIX system it imports numpy, which both sides need (the figure process
inherits it rather than importing it again), and forks a figure process that imports matplotlib
(and loads its fonts) while this process imports numba and runs the loop.  That process then
forks two copies of itself, which have paid for none of it again, so that the figures of a run
(the block diagram, the response, the comparison) are drawn side by side on the machine's cores.
A figure goes there as a :class:`Plot` (a plotting function by name and its arguments,
pickled), to each figure process in turn (a figure's data reach a process that waits for
them, not one busy drawing), and comes back as the bytes of each file; this process writes
them, so no figure process ever touches the result folder and the folder stays
all-or-nothing (:func:`invpend.writers.outputs.write_all`).

What cannot be pickled (a controller holding a solver), and everything when there is no
``fork`` (or other threads are running, or ``INVPEND_FIGURE_PROCESS=0``), is drawn here, in
the same way: the files are the same either way.  Where this process cannot become the
reaper of the copies (Linux's ``PR_SET_CHILD_SUBREAPER``), or there is one core, the first
figure process draws every figure.

An error in a figure process is raised here (an :class:`~invpend.errors.InvpendError` as
itself, so the command still ends with one line and status 2); its warnings are issued here;
Ctrl-C reaches every process (the terminal signals the whole process group) and the figure
processes end without a word; a figure process that ends by itself, or is left running when
the command fails, is stopped and reaped (the copies too: they are this process's children
once the first figure process has ended).
"""

from __future__ import annotations

import dataclasses
import gc
import importlib
import io
import os
import pickle
import signal
import sys
import threading
import warnings
from collections.abc import Callable
from pathlib import Path

from . import diagram  # noqa: F401 - a figure of every run (without matplotlib until it draws)

#: set to "0" to draw every figure in the command's own process
ENV = "INVPEND_FIGURE_PROCESS"
#: resolution of the PNG files [dots per inch]
DPI = 110
#: figure processes where there are two cores or more: one a figure of a run (the diagram, the
#: response, the comparison), so that a figure's data reach a process that waits for them rather
#: than one that draws (which reads them only when its drawing lets go of the interpreter), and
#: the cores share the drawing to the end
PROCESSES = 3
#: Linux prctl option: orphaned descendants are re-parented to this process, not to init
_PR_SET_CHILD_SUBREAPER, _PR_GET_CHILD_SUBREAPER = 36, 37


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
    canvas = _canvas(fig)
    box = None  # the crop [in], found once for every file that is cropped
    files = []
    for fmt, tight in formats:
        if fmt == "png":
            data, drawn = _png(fig, canvas, dpi, box if tight else None, crop=tight)
            box = drawn if tight else box
        else:
            if tight and box is None and sum(t for _, t in formats) > 1:  # found once, not at each save
                box = _drawn_box(fig, dpi)
            buf = io.BytesIO()
            fig.savefig(buf, format=fmt, dpi=dpi, bbox_inches=(box or "tight") if tight else None)
            data = buf.getvalue()
        files.append(data)
    return files


def _cut(rgba, box, dpi: int, background):
    """The pixels of ``box`` [in] from a figure's drawing ``rgba``, to whole pixels; where the box
    reaches beyond the figure (its padding), the figure's background colour, as a cropped
    drawing has it there."""
    import numpy as np

    height, width = rgba.shape[:2]
    left, top = round(box.x0 * dpi), round(height - box.y1 * dpi)
    w, h = int(box.width * dpi), int(box.height * dpi)
    out = np.empty((h, w, 4), dtype=np.uint8)
    out[...] = np.round(np.asarray(background) * 255).astype(np.uint8)
    x0, y0, x1, y1 = max(left, 0), max(top, 0), min(left + w, width), min(top + h, height)
    out[y0 - top : y1 - top, x0 - left : x1 - left] = rgba[y0:y1, x0:x1]
    return out


def _png(fig, canvas, dpi: int, box=None, *, crop: bool = False):
    """A figure's PNG, as ``savefig`` writes it but RGB where it is opaque, and cropped from one drawing.

    ``savefig(bbox_inches="tight")`` lays the figure out to find its drawn extent and then draws it
    again into a canvas of that size; here the figure is drawn once, its extent is read from that
    drawing and the picture is cut to it (to whole pixels: the content lands up to half a pixel
    from where a cropped drawing puts it).  What reaches beyond the figure's edges is drawn
    by ``savefig`` (a cut cannot show it).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure, on ``canvas``.
    canvas : FigureCanvasAgg
        Its canvas.
    dpi : int
        Resolution [dots per inch].
    box : matplotlib.transforms.Bbox, optional
        The crop [in] if already known.
    crop : bool
        Crop to the drawn content (to ``box``, or to what is drawn).

    Returns
    -------
    bytes, Bbox or None
        The file's content and the crop [in] used (None: not cropped).
    """
    import matplotlib
    import numpy as np

    dpi_before = fig.dpi
    fig.set_dpi(dpi)
    try:
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())
        if crop:
            drawn = fig.get_tightbbox(canvas.get_renderer())
            if box is None:
                box = drawn.padded(matplotlib.rcParams["savefig.pad_inches"])
            if (
                not fig.bbox_inches.containsx(drawn.x0)
                or not fig.bbox_inches.containsx(drawn.x1)
                or not (fig.bbox_inches.containsy(drawn.y0) and fig.bbox_inches.containsy(drawn.y1))
            ):  # drawn beyond the edges: what the cut would lose, savefig shows
                buf = io.BytesIO()
                fig.savefig(buf, format="png", dpi=dpi, bbox_inches=box)
                return buf.getvalue(), box
            rgba = _cut(rgba, box, dpi, fig.get_facecolor())
    finally:
        fig.set_dpi(dpi_before)
    return _png_file(rgba, dpi), box


def _png_file(rgba, dpi: int) -> bytes:
    """A PNG file of a drawing, written by PIL as ``savefig`` writes it, RGB where it is opaque (else
    RGBA), with the resolution and the Software text ``savefig`` writes.

    (A PNG encoder of our own, zlib on unfiltered rows, saved about 19 ms of CPU a figure against
    PIL's filter search: 2-4 % of ``invpend simulate``'s time with figures, under the 10 % a
    hand-written replacement must save; benchmarks/README.md, "Hand-written replacements".)

    Parameters
    ----------
    rgba : ndarray
        The pixels, (height, width, 4) uint8.
    dpi : int
        Resolution [dots per inch].

    Returns
    -------
    bytes
        The file's content.
    """
    import matplotlib
    from PIL import Image, PngImagePlugin

    opaque = bool((rgba[..., 3] == 255).all())
    info = PngImagePlugin.PngInfo()
    info.add_text("Software", f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/")
    buf = io.BytesIO()
    Image.fromarray(rgba[..., :3] if opaque else rgba).save(buf, format="png", dpi=(dpi, dpi), pnginfo=info)
    return buf.getvalue()


def _canvas(fig):
    """Put the figure on an Agg canvas (its own: the figures are drawn without pyplot).

    Not a math-text parser shared by the figures: its parses hold the fonts they were made with,
    and a font opened before a fork is one open file in every copy (reading it in two processes
    at once garbles its glyphs: "FT_Load_Glyph ... invalid outline"); matplotlib opens the fonts
    again after a fork, but a parse made before it would still hold the old ones.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    return FigureCanvasAgg(fig)


def _drawn_box(fig, dpi: int):
    """What ``bbox_inches="tight"`` crops a figure to [in], found once for several files: the
    figure laid out (not rendered) at ``dpi``, its drawn extent with matplotlib's padding."""
    import matplotlib

    dpi_before = fig.dpi
    fig.set_dpi(dpi)
    try:
        fig.draw_without_rendering()
        return fig.get_tightbbox().padded(matplotlib.rcParams["savefig.pad_inches"])
    finally:
        fig.set_dpi(dpi_before)


class Job:
    """A figure on its way: :meth:`files` waits for it (or draws it here).

    Parameters
    ----------
    renderer : Renderer
        The renderer it was submitted to.
    make : callable
        Returns the figure.
    formats : list of (str, bool)
        File format and whether to crop, as :func:`render` takes them.
    dpi : int
        Resolution [dots per inch].
    channel : _Channel, optional
        The pipes to the figure process drawing it (None: drawn here, when asked for).
    """

    def __init__(self, renderer: Renderer, make, formats, dpi, channel: _Channel | None = None):
        self._renderer, self._make, self._formats, self._dpi = renderer, make, formats, dpi
        self._channel = channel
        self._files: list[bytes] | None = None

    @property
    def remote(self) -> bool:
        """Whether it is drawn in a figure process (else here)."""
        return self._channel is not None

    def files(self) -> list[bytes]:
        """The files' content.

        Returns
        -------
        list of bytes
            One per format, in the order submitted.
        """
        if self._files is None:
            if self.remote:
                self._renderer._wait_for(self)
            else:
                self._files = _draw_here(self._make, self._formats, self._dpi)
        return self._files

    def writer(self, i: int) -> Callable[[Path], None]:
        """A writer of one of the files, for :func:`invpend.writers.outputs.write_all`.

        Parameters
        ----------
        i : int
            Which format (its index in the formats submitted).

        Returns
        -------
        callable
            ``write(path)``: writes that file's bytes to ``path``.
        """

        def write(path: Path) -> None:
            Path(path).write_bytes(self.files()[i])

        return write


class _Channel:
    """The pipes to one figure process, this side: jobs out, results in (the first result
    is the pid of the process serving it), and the jobs whose files have not come back."""

    def __init__(self, jobs, results):
        self.jobs, self.results = jobs, results
        self.pid: int | None = None
        self.queue: list[Job] = []

    def server(self) -> int:
        """The pid of the figure process serving this channel (its first message)."""
        if self.pid is None:
            self.pid = pickle.load(self.results)
        return self.pid

    def close(self) -> None:
        for f in (self.jobs, self.results):
            try:
                f.close()
            except OSError:
                pass


class Renderer:
    """Draws figures in forked processes (or here): use as a context manager.

    ``with Renderer.start() as r:`` forks; :meth:`submit` sends a figure; leaving the block
    ends the figure processes.

    Parameters
    ----------
    pid : int, optional
        The first figure process (None: every figure is drawn here).
    channels : list of _Channel, optional
        The pipes to each figure process (the first forks the others).
    reaper : bool
        Whether this process was made the reaper of its orphans for them (undone at the end).
    """

    def __init__(self, pid: int | None = None, channels=(), reaper: bool = False):
        self.pid = pid
        self._channels: list[_Channel] = list(channels)
        self._reaper = reaper
        self._sent = 0
        self._submitted: dict = {}

    @classmethod
    def start(cls) -> Renderer:
        """Fork the figure process now (before the command's heavy imports), if it can be done safely.

        Returns
        -------
        Renderer
            With figure processes (:data:`PROCESSES` where there are two cores or more and this
            process can reap the copies, else one), or (no ``fork``, other threads running, or
            ``INVPEND_FIGURE_PROCESS=0``) one that draws here.
        """
        if os.environ.get(ENV) == "0" or not hasattr(os, "fork") or threading.active_count() > 1:
            return cls()  # a forked copy of a threaded process may inherit a held lock
        # imported once for both sides: the figure process's own import cost ~60 ms of CPU.  Where
        # BLAS threads run (OpenBLAS starts them at import, unseen by threading; the command line
        # asks for none), the library's fork handler stops them and either process starts them
        # again when a product needs them (tests/test_renderer.py)
        import numpy  # noqa: F401

        already = _reaping_orphans()  # a program that is a subreaper itself stays one
        reaper = _cores() > 1 and (already or _reap_orphans(True))
        undo = reaper and not already
        pipes = [(*os.pipe(), *os.pipe()) for _ in range(PROCESSES if reaper else 1)]  # jobs r/w, results r/w
        for _, jobs_w, _, _ in pipes:
            _widen(jobs_w)
        # Ctrl-C between the fork and the child's handler would print a traceback from the child
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        # the figure process's collections skip what it inherits (Python's advice for fork); not
        # undone below if the program had frozen objects itself
        unfreeze = gc.get_freeze_count() == 0
        gc.freeze()
        try:
            pid = os.fork()
        except OSError:
            pid = None
        if pid == 0:  # the figure process: never returns into the command's code
            status = 1
            try:
                for _, jobs_w, results_r, _ in pipes:
                    os.close(jobs_w)
                    os.close(results_r)
                _figure_process([(jobs_r, results_w) for jobs_r, _, _, results_w in pipes], mask)
                status = 0
            except KeyboardInterrupt:
                status = 130
            except BaseException:  # noqa: BLE001 - nothing may escape into the parent's stack
                status = 1
            finally:
                os._exit(status)
        if unfreeze:
            gc.unfreeze()
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        for jobs_r, _, _, results_w in pipes:
            os.close(jobs_r)
            os.close(results_w)
        if pid is None:
            for _, jobs_w, results_r, _ in pipes:
                os.close(jobs_w)
                os.close(results_r)
            if undo:
                _reap_orphans(False)
            return cls()
        channels = [_Channel(os.fdopen(jobs_w, "wb"), os.fdopen(results_r, "rb")) for _, jobs_w, results_r, _ in pipes]
        return cls(pid, channels, undo)

    def submit(self, make, formats: list[tuple[str, bool]], *, key=None, dpi: int = DPI) -> Job:
        """Send a figure to be drawn and saved in each format.

        Parameters
        ----------
        make : callable
            Returns the figure: a :class:`Plot` can travel to a figure process (each in turn);
            what cannot be pickled is drawn here.
        formats : list of (str, bool)
            File format ("png", "svg") and whether to crop to the drawn content.
        key : hashable, optional
            The same key again returns the job already submitted (a figure sent early, before
            the results it is part of were known).
        dpi : int
            Resolution [dots per inch].

        Returns
        -------
        Job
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
                channel = self._channels[self._sent % len(self._channels)]
                self._sent += 1
                job = Job(self, make, formats, dpi, channel)
                try:
                    channel.jobs.write(message)
                    channel.jobs.flush()
                except OSError:  # the figure process has ended (Ctrl-C reached it first?)
                    self._lost(channel)
                channel.queue.append(job)
        if job is None:
            job = Job(self, make, formats, dpi)
        if key is not None:
            self._submitted[key] = job
        return job

    def _wait_for(self, job: Job) -> None:
        channel = job._channel
        while job._files is None:
            try:
                channel.server()
                status, files, caught, error = pickle.load(channel.results)
            except (EOFError, OSError, pickle.UnpicklingError):
                self._lost(channel)
            done = channel.queue.pop(0)
            for category, message in caught:  # where the command's warnings are counted
                warnings.warn(message, category, stacklevel=2)
            if status != "ok":
                raise error
            done._files = files

    def _lost(self, channel: _Channel) -> None:
        """A figure process ended without sending a figure: its exit status says why."""
        first = self.pid
        codes = self._end()
        code = codes.get(channel.pid if channel.pid is not None else first)
        if code in (130, -signal.SIGINT):
            raise KeyboardInterrupt
        raise RuntimeError(f"the figure process ended unexpectedly (exit status {code})")

    def _end(self) -> dict[int, int | None]:
        """Stop every figure process and reap it; their exit statuses by pid."""
        codes: dict[int, int | None] = {}
        if self.pid is None:
            return codes
        first, self.pid = self.pid, None
        known = [first] + [c.pid for c in self._channels if c.pid not in (None, first)]
        for pid in known:  # all at once: each one's teardown overlaps the others'
            _kill(pid)
        codes[first] = _reap(first)
        # the others were forked by the first: now that it has ended they are this process's
        # children (it is their reaper); each channel's first message names its process, or
        # the channel is closed: nobody served it
        for channel in self._channels:
            try:
                pid = channel.server()
            except (EOFError, OSError, pickle.UnpicklingError):
                continue
            if pid not in codes:
                if pid not in known:
                    _kill(pid)
                codes[pid] = _reap(pid)
        for channel in self._channels:
            channel.close()
        if self._reaper:
            self._reaper = False
            _reap_orphans(False)
        return codes

    def close(self) -> None:
        """End the figure processes and reap them.

        Called when every file they drew has come back (or the command failed): nothing they
        could still do is wanted, so they are killed rather than asked.
        """
        self._end()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, kind, value, tb) -> None:
        self.close()


def _kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _reap(pid: int) -> int | None:
    """Wait for a figure process to end: its exit status (None if it is not a child of ours)."""
    try:
        _, status = os.waitpid(pid, 0)
    except ChildProcessError:
        return None
    return os.waitstatus_to_exitcode(status)


def _widen(fd: int) -> None:
    """Let a pipe hold a trajectory's job (about 0.6 MB) so that sending it does not wait for the
    figure process to read it (Linux; elsewhere, and above the system's limit, it stays as it is)."""
    try:
        import fcntl

        fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, 1 << 20)
    except (ImportError, AttributeError, OSError):
        pass


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _reap_orphans(on: bool) -> bool:
    """Make this process (or no longer) the reaper of its orphaned descendants (Linux), so that
    the copies of the first figure process (its children) are reaped here.  False where it cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        return ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_CHILD_SUBREAPER, int(on), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _reaping_orphans() -> bool:
    """Whether this process already is the reaper of its orphaned descendants (Linux)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        flag = ctypes.c_int(0)
        ok = ctypes.CDLL(None, use_errno=True).prctl(_PR_GET_CHILD_SUBREAPER, ctypes.byref(flag), 0, 0, 0) == 0
        return ok and flag.value != 0
    except (OSError, AttributeError):
        return False


def _draw_here(make, formats, dpi) -> list[bytes]:
    import matplotlib

    matplotlib.use("Agg")
    return render(make, formats, dpi)


def _figure_process(channels: list[tuple[int, int]], mask) -> None:
    """The first figure process: import and warm up, fork a copy for each channel but the first
    (or serve a channel itself where the fork fails), then serve.

    Parameters
    ----------
    channels : list of (int, int)
        Each channel's jobs (read) and results (write) file descriptors.
    mask : set
        The signal mask to restore (SIGINT is blocked until the handlers are in place).
    """
    signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    gc.disable()  # the imports make no garbage worth collecting
    _prepare()
    gc.freeze()  # as before the first fork: the others' collections skip what they inherit
    gc.enable()
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    served = channels
    if len(channels) > 1:
        served = channels[:1]
        for fds in channels[1:]:
            try:
                pid = os.fork()  # before any thread is started here
            except OSError:
                served.append(fds)  # this process serves it too
                continue
            if pid == 0:
                served = [fds]
                break
    for fds in channels:
        if fds not in served:
            for fd in fds:
                os.close(fd)
    for _, results in served:  # the first message of a channel: who serves it
        os.write(results, pickle.dumps(os.getpid(), protocol=pickle.HIGHEST_PROTOCOL))
    signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    _serve(served)


def _prepare() -> None:
    """What every figure needs, imported and loaded before the first figure arrives (and before
    the copies are forked, which then have it too)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure  # noqa: F401 - what every figure needs

    from ..sim import blocks, trajectory  # noqa: F401 - what the figures' arguments are made of (unpickled here)
    from . import simulation  # noqa: F401 - the figures of a run (diagram: imported at the top)

    _load_fonts()


def _serve(channels: list[tuple[int, int]]) -> None:
    """A figure process: draw each job read from a channel's jobs and write its files to its results.

    Two threads a channel keep the pipes moving (a job or a result larger than a pipe holds
    would otherwise stall the other side); this thread only draws.
    """
    import queue

    jobs: queue.SimpleQueue = queue.SimpleQueue()  # (channel, job) from every channel; job None: closed
    results = [queue.SimpleQueue() for _ in channels]

    def read(i: int, fd: int) -> None:
        with open(fd, "rb") as f:
            while True:
                try:
                    jobs.put((i, pickle.load(f)))
                except Exception:  # noqa: BLE001 - closed (or the command died mid-message)
                    jobs.put((i, None))
                    return

    def write(i: int, fd: int) -> None:
        try:
            with open(fd, "wb") as f:
                while (item := results[i].get()) is not None:
                    f.write(item)
                    f.flush()
        except OSError:  # the command went away
            os._exit(1)

    writers = []
    for i, (jobs_fd, results_fd) in enumerate(channels):
        threading.Thread(target=read, args=(i, jobs_fd), daemon=True).start()
        writers.append(threading.Thread(target=write, args=(i, results_fd), daemon=True))
        writers[-1].start()
    open_channels = len(channels)
    while open_channels:
        i, job = jobs.get()
        if job is None:
            open_channels -= 1
            results[i].put(None)
        else:
            results[i].put(_result(*job))
    for writer in writers:
        writer.join()


def _load_fonts() -> None:
    """Load the fonts and the math-text parser the figures' labels use (the first label drawn
    pays for them): the labels' symbols, drawn once where nobody sees them."""
    from matplotlib.figure import Figure

    from ..conventions import SYMBOLS

    fig = Figure(figsize=(1, 1), dpi=DPI)
    fig.text(0, 0, " ".join(SYMBOLS.values()) + " [rad/s]")
    _canvas(fig).draw()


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
