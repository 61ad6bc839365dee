"""invpend studio: design and tune the controller live, in a browser (Panel + Bokeh).

Optional: ``pip install 'invpend[studio]'``.  :func:`serve` starts the local
server; every script and style is served by it (no CDN), so the page works
with no network.
"""

from __future__ import annotations

import os

from ..errors import InvpendError

INSTALL_HINT = "the studio needs Panel and Bokeh: pip install 'invpend[studio]'"


def _check_installed() -> None:
    try:
        import bokeh  # noqa: F401
        import panel  # noqa: F401
        import tomli_w  # noqa: F401
    except ImportError:
        raise InvpendError(INSTALL_HINT) from None


def initial_settings(scenario: str | None):
    """The page's starting inputs: the defaults, or those of a scenario file or shipped name.

    Parameters
    ----------
    scenario : str or None
        A scenario TOML file or a shipped scenario's name; None for the defaults.

    Returns
    -------
    invpend.studio.core.Settings
        The inputs.
    """
    from . import core

    if scenario is None:
        return core.Settings()
    from ..specs import scenarios

    scenarios.load(scenario)  # a bad file is a one-line error before the server starts
    data, _ = scenarios.read_toml(scenario, scenarios.shipped(), "scenario", "shipped scenarios")
    left_out = core.not_shown(data)
    if left_out:
        import sys

        sys.stderr.write(f"invpend studio: the page leaves out {', '.join(left_out)}\n")
    return core.settings_from_scenario(data)


def serve(*, host: str = "127.0.0.1", port: int = 5006, scenario: str | None = None, show: bool = True) -> None:
    """Start the studio on http://HOST:PORT/ and serve until interrupted (then raise KeyboardInterrupt).

    Parameters
    ----------
    host : str
        The address to listen on (this machine by default).
    port : int
        The TCP port.
    scenario : str, optional
        A scenario file or shipped name to open with.
    show : bool
        Open the page in a browser.
    """
    # one BLAS thread: the page works on 4x4 to 8x8 matrices, where OpenBLAS's threads only contend
    # (3x slower per change on this 2-core machine under load; benchmarks/bench_studio.py)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    _check_installed()
    settings = initial_settings(scenario)
    # Bokeh's and Panel's JS/CSS from this server, never from a CDN
    os.environ["BOKEH_RESOURCES"] = "server"
    import panel as pn

    from . import core
    from .app import page

    core.warm(settings)

    pn.extension(inline=False, notifications=False)
    pn.config.design = None
    import sys

    sys.stderr.write(f"invpend studio on http://{host}:{port}/ (Ctrl-C stops it)\n")
    sys.stderr.flush()
    pn.serve(
        {"/": lambda: page(settings)},
        address=host,
        port=port,
        show=show,
        title="invpend studio",
        websocket_origin=[f"{host}:{port}", f"localhost:{port}", f"127.0.0.1:{port}"],
        print_url=False,
    )
    # pn.serve returns only when the server stopped: Tornado swallowed the Ctrl-C; say so like every command
    raise KeyboardInterrupt
