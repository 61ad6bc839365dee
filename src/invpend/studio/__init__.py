"""invpend studio: design and tune the controller live, in a browser (Panel + Bokeh).

Optional: ``pip install 'invpend[studio]'``.  :func:`serve` starts the local
server; every script and style is served by it (no CDN), so the page works
with no network.
"""

from __future__ import annotations

import os

from .. import tuning
from .._compat import bokeh_internals
from ..errors import InvpendError
from ..extras import install_command


def install_hint() -> str:
    """The one line a missing studio extra prints, with the install command that works here."""
    return f"the studio needs Panel and Bokeh: {install_command('studio')}"


def _check_installed() -> None:
    try:
        import bokeh  # noqa: F401
        import panel  # noqa: F401
        import tomli_w  # noqa: F401
    except ImportError:
        raise InvpendError(install_hint()) from None


def initial_settings(scenario: str | None):
    """The page's starting inputs: the defaults, or those of a scenario or tune file (or a shipped name), what it
    leaves out, and a tune file's requirement sheet and tuning inputs.

    Parameters
    ----------
    scenario : str or None
        A scenario TOML file, a tune file (a scenario with ``[tune]`` and ``[requirements]``, as the page's
        "tune TOML" downloads one), or a shipped scenario's or tune file's name; None for the defaults.

    Returns
    -------
    invpend.studio.core.Settings
        The inputs.
    list of str
        What of the scenario the page leaves out, each with why (:func:`invpend.studio.scenario.not_shown`).
    invpend.studio.requirements.Sheet or None
        A tune file's sheet (None for a scenario: the sheet's defaults).

    Raises
    ------
    invpend.specs.base.ScenarioError
        For a file that is missing, not TOML, or not a valid scenario (or tune file): one line, before the server
        starts.
    """
    from . import core

    if scenario is None:
        return core.START, [], None
    from ..app import scenarios

    shipped = scenarios.shipped() | tuning.shipped()
    data, path = scenarios.read_toml(scenario, shipped, "scenario", "shipped scenarios and tune files")
    sheet = None
    if "tune" in data or "requirements" in data:
        from . import requirements as rq

        tuning.load(path)  # a bad tune file is the line `invpend tune` says of it
        sheet = rq.sheet_from_tune(data)
        data = {k: v for k, v in data.items() if k not in ("tune", "requirements")}
    else:
        scenarios.load(path)
    left_out = core.not_shown(data)
    if left_out:
        import sys

        sys.stderr.write(f"invpend studio: the page leaves out {'; '.join(left_out)}\n")
    return core.settings_from_scenario(data), left_out, sheet


def authority(host: str, port: int) -> str:
    """``host:port`` as a URL writes it: an IPv6 address in brackets (``[::1]:5006``).

    Parameters
    ----------
    host : str
        A host name or an IPv4 or IPv6 address.
    port : int
        The TCP port.

    Returns
    -------
    str
        The URL's authority part.
    """
    return f"[{host}]:{port}" if ":" in host and not host.startswith("[") else f"{host}:{port}"


def quiet_closed_sockets(loop, context: dict) -> None:
    """The studio's asyncio exception handler: a write to a page closed meanwhile is not news.

    Panel starts the writes of a patch and does not wait for all of them
    (``panel.io.document.write_events``); when the page was closed mid-write (say during an MPC run),
    asyncio printed "Task exception was never retrieved" with a ``WebSocketClosedError`` traceback
    on the server's terminal at the session's cleanup.  Everything else goes to asyncio's default
    handler.

    Parameters
    ----------
    loop : asyncio.AbstractEventLoop
        The server's loop.
    context : dict
        asyncio's description of the error (``"exception"``, ``"message"``, ...).
    """
    from tornado.iostream import StreamClosedError
    from tornado.websocket import WebSocketClosedError

    if isinstance(context.get("exception"), (WebSocketClosedError, StreamClosedError)):
        return
    loop.default_exception_handler(context)


def serve(*, host: str = "127.0.0.1", port: int = 5006, scenario: str | None = None, show: bool = True) -> None:
    """Start the studio on http://HOST:PORT/ and serve until interrupted (then raise KeyboardInterrupt).

    Parameters
    ----------
    host : str
        The address to listen on (this machine by default).
    port : int
        The TCP port, 0 to 65535; 0 picks a free one (the line printed on start names it).
    scenario : str, optional
        A scenario or tune file, or a shipped one's name, to open with (:func:`initial_settings`).
    show : bool
        Open the page in a browser.
    """
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise InvpendError(f"studio port must be a whole number from 0 to 65535 (0: any free port), got {port!r}")
    # one BLAS thread: the page works on 4x4 to 8x8 matrices, where OpenBLAS's threads only contend
    # (3x slower per change on this 2-core machine under load; benchmarks/bench_studio.py)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    _check_installed()
    settings, left_out, sheet = initial_settings(scenario)
    # Bokeh's and Panel's JS/CSS from this server, never from a CDN
    os.environ["BOKEH_RESOURCES"] = "server"
    import panel as pn

    from . import core
    from .app import page

    core.warm(settings)

    pn.extension(inline=False, notifications=False)
    pn.config.design = None

    bokeh_internals.inline_patch_arrays()
    bokeh_internals.quiet_closed_tabs()
    import socket
    import sys

    try:  # 0: a free port, chosen here so that the page's websocket origin can name it
        if port == 0:
            with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
                probe.bind((host, 0))
                port = probe.getsockname()[1]
    except OSError as exc:
        raise InvpendError(f"studio cannot listen on {host}: {exc.strerror or exc}") from None
    try:  # bind first: a taken port or an address not on this machine is one line, before any output
        server = pn.serve(
            {"/": lambda: page(settings, left_out, sheet)},
            address=host,
            port=port,
            show=show,
            title="invpend studio",
            websocket_origin=[authority(host, port), f"localhost:{port}", f"127.0.0.1:{port}"],
            print_url=False,
            verbose=False,  # the one line below, on stderr
            start=False,
        )
    except OSError as exc:
        raise InvpendError(f"studio cannot listen on {authority(host, port)}: {exc.strerror or exc}") from None
    sys.stderr.write(f"invpend studio on http://{authority(host, server.port)}/ (Ctrl-C stops it)\n")
    sys.stderr.flush()
    server.start()
    server.io_loop.asyncio_loop.set_exception_handler(quiet_closed_sockets)
    try:
        server.io_loop.start()
    except RuntimeError:  # the loop was stopped from a signal handler
        pass
    from .app import stop_tunings

    stop_tunings()  # a tuning under way ends now, not when its budget is spent (its thread is waited for)
    # the loop returns only when the server stopped: Tornado swallowed the Ctrl-C; say so like every command
    raise KeyboardInterrupt
