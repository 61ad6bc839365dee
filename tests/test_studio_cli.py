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

from .conftest import require, served_studio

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


# ---- a tune file opened from the command line ------------------------------------------------------------


def _tables(text: str) -> tuple[dict, dict]:
    import tomllib

    data = tomllib.loads(text)
    return data["requirements"], data["tune"]


def test_a_shipped_tune_sheet_opens_with_its_scenario_sheet_and_tuning(tmp_path):
    """``--scenario tune-double-pid``: the page opens with the file's controller and run, its requirement sheet and
    its [tune] filled in; the page's tune TOML has the file's [requirements] and [tune] again, and that downloaded
    file opens to the same page (the round trip a user makes; the page has no input for the tolerances)."""
    import tomllib

    from invpend import tuning
    from invpend.studio import app, initial_settings

    path = tuning.shipped()["tune-double-pid"]
    file = tomllib.loads(path.read_text())
    settings, left_out, sheet = initial_settings("tune-double-pid")
    assert [w.split(" ")[0] for w in left_out] == ["simulation.rtol", "simulation.atol"]  # not the two tables
    assert settings.controller == "double-pid" and settings.ref_x == 0.2
    assert (settings.kp, settings.ki, settings.kd) == (100.0, 1.0, 30.0)
    assert (settings.cart_kp, settings.cart_ki, settings.cart_kd) == (-10.5, -3.5, -13.5)
    assert (sheet.req_settling_time, sheet.req_overshoot, sheet.req_max_theta, sheet.req_max_u) == (3.0, 10.0, 0.1, 10)
    assert (sheet.req_gain_margin_db, sheet.req_phase_margin_deg, sheet.req_damping) == (6.0, 45.0, 0.0)
    assert (sheet.rob_spread, sheet.rob_samples, sheet.rob_seed) == (0.2, 200, 1)
    assert (sheet.tune_budget, sheet.tune_objective) == (2400, "effort")
    st = app.Studio(settings, left_out, sheet)
    assert {k: w.value for k, w in st.sheet_widgets.items()} == {k: getattr(sheet, k) for k in st.sheet_widgets}
    st.update(split=False)
    text = st._tune_toml().read()
    req, tune = _tables(text)
    assert req == file["requirements"]
    assert tune["bounds"] == file["tune"]["bounds"]
    assert (tune["budget"], tune["objective"]) == (2400, "effort")
    (tmp_path / "tune.toml").write_text(text)
    again = initial_settings(str(tmp_path / "tune.toml"))
    assert again == (settings, [], sheet)


def test_a_scenario_still_opens_with_the_default_sheet():
    from invpend.studio import initial_settings
    from invpend.studio import requirements as rq

    settings, _, sheet = initial_settings("lqr")
    assert settings.controller == "lqr" and sheet is None
    from invpend.studio import app

    st = app.Studio(settings, [], sheet)
    assert {k: w.value for k, w in st.sheet_widgets.items()} == {k: getattr(rq.Sheet(), k) for k in st.sheet_widgets}


@pytest.mark.parametrize(
    "old, new, words",
    [
        ('signal = "x", max = 3.0', 'signal = "y", max = 3.0', ("settling_time",)),
        ("budget = 2400", "budget = -5", ("budget",)),
        ("[tune]", "[tune", ("toml",)),
    ],
    ids=["bad-requirement", "bad-tune", "not-toml"],
)
def test_a_bad_tune_file_is_one_line_and_exit_2(old, new, words, tmp_path, capsys):
    """A tune file the studio cannot open: the one line naming the file and what is wrong, exit 2, before any
    server starts (nothing on stdout)."""
    from invpend import tuning

    text = tuning.shipped()["tune-double-pid"].read_text()
    assert old in text
    f = tmp_path / "bad.toml"
    f.write_text(text.replace(old, new, 1))
    assert cli.main(["studio", "--no-show", "--port", "0", "--scenario", str(f)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("invpend: error: ") and "bad.toml" in err, err
    assert all(w in err.lower() for w in words), err


def test_invpend_studio_serves_a_tune_sheet_s_page():
    """``invpend studio --scenario tune-lqr-track`` on 127.0.0.1: the session's document (pulled over the server's
    websocket as a browser would) holds the sheet's inputs at the file's values, the weights' free keys in the bounds
    box, and the file's budget."""
    with served_studio("--scenario", "tune-lqr-track") as session:
        values = {
            c[2:]: m.value
            for m in session.document.models
            if "value" in m.properties()
            for c in m.css_classes
            if c.startswith("w-") and c != "w-upload"  # the file input holds no file
        }
    import tomllib

    from invpend import tuning

    file = tomllib.loads(tuning.shipped()["tune-lqr-track"].read_text())
    req = file["requirements"]
    assert values["req_max_x"] == req["max_abs"]["x"] == 0.3 and values["req_max_u"] == 0.0  # |u|: the actuator's
    assert values["rob_spread"] == 0.1 and values["rob_samples"] == req["robust"]["samples"] == 9
    assert values["tune_budget"] == file["tune"]["budget"]
    assert tomllib.loads(f"b = {{ {values['tune_bounds']} }}")["b"] == file["tune"]["bounds"]
    assert values["controller"] == "lqr"
