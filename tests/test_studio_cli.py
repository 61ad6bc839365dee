"""``invpend studio`` given a port it cannot use: one line, status 2, before any output.

Only 127.0.0.1 is touched: a port this test holds, a port out of range (refused before
any socket), and port 0 (a free one, which the server names and serves on).
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import require

require("panel")
require("tomli_w")

from invpend import cli  # noqa: E402

EXE = Path(sys.executable).with_name("invpend")


@pytest.mark.parametrize("port", ["65536", "99999", "-1"])
def test_port_out_of_range_is_one_line(port, capsys):
    assert cli.main(["studio", "--no-show", "--port", port]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and "port must be a whole number from 0 to 65535" in err and port in err


def test_port_taken_is_one_line_and_no_output():
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        r = subprocess.run(
            [str(EXE), "studio", "--host", "127.0.0.1", "--port", str(port), "--no-show"],
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert r.returncode == 2
    assert r.stdout == ""
    assert r.stderr == f"invpend: error: studio cannot listen on 127.0.0.1:{port}: Address already in use\n"


def test_port_zero_serves_on_the_port_it_names_and_ctrl_c_is_one_line():
    proc = subprocess.Popen(
        [str(EXE), "studio", "--host", "127.0.0.1", "--port", "0", "--no-show"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stderr.readline()  # written once the port is bound
        assert line.startswith("invpend studio on http://127.0.0.1:") and line.endswith("/ (Ctrl-C stops it)\n")
        port = int(line.split("127.0.0.1:")[1].split("/")[0])
        assert port > 0
        deadline = time.monotonic() + 60
        while True:  # the page is served there
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=60) as c:  # the first page is built
                    c.sendall(b"GET / HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n")
                    assert c.recv(12).startswith(b"HTTP/1.")
                break
            except ConnectionRefusedError:
                assert time.monotonic() < deadline and proc.poll() is None
                time.sleep(0.2)
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130
    assert out == ""  # Panel's own "Launching server" line is not printed
    assert err == "invpend: interrupted\n"


@pytest.mark.parametrize(
    "host, port, url",
    [
        ("127.0.0.1", 5006, "127.0.0.1:5006"),
        ("localhost", 80, "localhost:80"),
        ("::1", 5006, "[::1]:5006"),
        ("fe80::1", 0, "[fe80::1]:0"),
    ],
)
def test_the_printed_address_brackets_an_ipv6_host(host, port, url):
    # RFC 3986: an IPv6 literal in a URL's authority is written in brackets (formatted only: nothing is served)
    from invpend.studio import authority

    assert authority(host, port) == url


def test_a_write_to_a_closed_page_is_not_printed_and_other_errors_are(capsys):
    # the studio's loop handler drops what a page closed mid-write leaves (Panel's unawaited writes raise
    # WebSocketClosedError / StreamClosedError) and hands anything else to asyncio's default handler, which logs it
    import asyncio
    import logging

    from tornado.iostream import StreamClosedError
    from tornado.websocket import WebSocketClosedError

    from invpend.studio import quiet_closed_sockets

    loop = asyncio.new_event_loop()
    records = []
    handler = logging.Handler()
    handler.emit = records.append
    logger = logging.getLogger("asyncio")
    logger.addHandler(handler)
    try:
        for exc in (WebSocketClosedError(), StreamClosedError()):
            quiet_closed_sockets(loop, {"message": "Task exception was never retrieved", "exception": exc})
        assert records == []
        quiet_closed_sockets(loop, {"message": "Task exception was never retrieved", "exception": ValueError("x")})
        assert len(records) == 1 and "never retrieved" in records[0].getMessage()
    finally:
        logger.removeHandler(handler)
        loop.close()
