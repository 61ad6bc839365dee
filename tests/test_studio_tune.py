"""The studio's requirement sheet and its Tune button: the page judges a design as ``invpend tune`` does, tunes
with the same tuner, and its tune TOML runs in ``invpend tune`` to the same gains."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import tomllib
from pathlib import Path

import numpy as np
import pytest

from .conftest import require

require("panel")
require("tomli_w")

from pydantic_core import PydanticUndefined  # noqa: E402

from invpend import cli  # noqa: E402
from invpend.studio import app, core  # noqa: E402
from invpend.studio import requirements as rq  # noqa: E402
from invpend.tuning import problem as pm  # noqa: E402

#: a sheet the page's LQR (the defaults, from 0.2 rad) can be tuned to in a few dozen designs
SHEET = {
    "req_settling_time": 3.0,
    "req_settling_signal": "theta",
    "req_overshoot": 30.0,
    "req_overshoot_signal": "theta",
    "req_max_u": 20.0,
    "req_phase_margin_deg": 30.0,
    "req_damping": 0.3,
    "tune_budget": 40,
    "tune_seed": 3,
}


def run_cli(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(list(args))
    return code, out.getvalue(), err.getvalue()


def _studio(settings=core.START, **sheet) -> app.Studio:
    st = app.Studio(settings)
    st.update(split=False)
    for k, v in sheet.items():
        st.sheet_widgets[k].value = v
    st._draw_sheet()
    return st


def _tune_on_page(st: app.Studio) -> None:
    """Press Tune, wait for the tuning thread, and let the page take its result (the served page polls)."""
    st._on_tune()
    assert st._job is not None, st.tune_line.object
    st._job[0].result(timeout=600)
    st._poll_tune()
    assert st._job is None


def _line(st: app.Studio) -> str:
    import html
    import re

    return html.unescape(re.sub(r"<[^>]+>", "", st.tune_line.object))


# ----------------------------------------------------------------------------
# the sheet's inputs


def test_every_sheet_input_is_a_tune_spec_field_with_its_default():
    """Each input of the sheet names a field of the tune spec, with that field's default (a requirement's None as
    0, no requirement), except the page's own spread and the bounds the spec requires (empty: around the gains)."""
    sh = rq.Sheet()
    for f in rq.SHEET_FIELDS:
        v = getattr(sh, f.name)
        if f.spec is None or f.name == "tune_bounds":
            assert v == {"rob_spread": 0.0, "tune_bounds": ""}[f.name]
            continue
        d = f.spec.model_fields[f.key].default
        assert d is not PydanticUndefined, f.name
        expected = {"float": 0.0, "int": 0, "text": ""}[f.kind] if d is None else d
        assert v == expected and type(v) is type(expected), (f.name, v, expected)
    assert rq.requirements_table(sh) == {}  # no requirement: the page is as it was


BOUNDED = [f for f in rq.SHEET_FIELDS if f.bounds and f.kind in ("float", "int")]


@pytest.mark.parametrize("f", BOUNDED, ids=[f.name for f in BOUNDED])
def test_a_sheet_value_past_its_spec_bound_is_refused_in_one_line(f):
    """A value past the spec field's bound (gt, lt, ge, le) makes the page's tune file fail validation with a line
    naming the field (what the page shows in its tuning line); the default-side value inside is taken."""
    b = f.bounds
    bad = b.get("le", b.get("lt", 1e9)) * 2 if ("le" in b or "lt" in b) else b.get("ge", b.get("gt", 0.0)) - 1
    if f.kind == "int":
        bad = int(bad)
    base = {"req_phase_margin_deg": 30.0} if not f.name.startswith("req_") else {}
    if f.name.startswith("rob_"):
        base["rob_spread"] = 0.1
    sh = rq.Sheet(**base, **{f.name: bad})
    data = rq.tune_data(core.START, sh)
    with pytest.raises(pm.InvpendError) as exc:
        pm.parse(data)
    assert "\n" not in str(exc.value) and f.key in str(exc.value), str(exc.value)


# ----------------------------------------------------------------------------
# what the page says of a design


def test_status_values_are_the_page_run_s_and_python_control_s():
    """Independently of the tuner's code: max |u| and the 2 % settling time of theta of the page's own nonlinear
    run (sample by sample), the phase margin of the page's loop gain by python-control, the smallest damping ratio
    of the page's closed-loop poles."""
    import control

    st = _studio(**SHEET)
    status = json.loads(_attr(st.plots.req_status.object))
    rows = {d["requirement"]: d for d in status["rows"]}
    tr = core.nonlinear_view(st.scenario).run.trajectory
    assert rows["max_abs.u"]["worst_case"] == pytest.approx(np.abs(tr.u).max(), rel=1e-12)
    theta, band = tr.column("theta"), 0.02 * abs(st.settings.theta0)
    last = max(i for i in range(tr.t.size) if abs(theta[i]) > band)
    assert rows["settling_time"]["worst_case"] == pytest.approx(tr.t[last + 1], abs=1e-12)
    views = core.linear_views(st.scenario)
    pm_ref = control.stability_margins(views.loop_gain)[1]
    assert rows["phase_margin_deg"]["worst_case"] == pytest.approx(abs(pm_ref), rel=1e-6)
    p = views.closed_loop_poles
    assert rows["damping"]["worst_case"] == pytest.approx(np.min(-p.real / np.abs(p)), rel=1e-9)
    met = {k: d["met"] for k, d in rows.items()}
    assert met == {"settling_time": False, "overshoot": True, "max_abs.u": True, "phase_margin_deg": True,
                   "damping": True}, met  # fmt: skip
    assert "violated" in st.plots.req_status.object  # the settling time, in words beside it


def _attr(html_text: str, name: str = "data-json") -> str:
    import html
    import re

    return html.unescape(re.search(name + r'="([^"]*)"', html_text).group(1))


def _inside(poly, point) -> bool:
    from matplotlib.path import Path as MPath

    return bool(MPath(np.column_stack(poly[:2])).contains_point(point))


def test_regions_are_the_requirements_boundaries():
    """The shaded regions' edges: the 2 % band from the settling time on, the overshoot ceiling past the target,
    |u| beyond its bound; on the s-plane a pole just inside the zeta line is forbidden and one just outside is
    not, and so are poles on either side of Re s = -4 / Ts."""
    sc, _ = core.build_scenario(core.START.replace(ref_kind="step", ref_x=0.5, ref_start=0.0))
    sh = rq.Sheet(req_settling_time=2.0, req_overshoot=10.0, req_max_u=7.0, req_damping=0.5)
    r = rq.time_regions(sh, sc)
    assert (2.0, 5.0, 0.5 + 0.01, math.inf, "x") in r["nl"] and (2.0, 5.0, -math.inf, 0.5 - 0.01, "x") in r["nl"]
    assert (0.0, 5.0, pytest.approx(0.55), math.inf, "x") in r["nl"]
    assert r["u"] == [(0.0, 5.0, 7.0, math.inf, "u"), (0.0, 5.0, -math.inf, -7.0, "u")]
    damping, settling = rq.pole_regions(sh, 1e3)
    for zeta, inside in ((0.45, True), (0.55, False)):
        for sign in (1, -1):
            p = 3.0 * np.exp(1j * sign * (math.pi - math.acos(zeta)))  # |p| = 3 at damping ratio zeta
            assert _inside(damping, (p.real, p.imag)) is inside, (zeta, sign)
    assert _inside(damping, (1.0, 0.5)) and not _inside(damping, (-1.0, 0.0))
    assert _inside(settling, (-1.9, 0.0)) and not _inside(settling, (-2.1, 0.0))  # -4 / Ts = -2


# ----------------------------------------------------------------------------
# Tune, and the tune TOML in invpend tune


@pytest.fixture(scope="module")
def tuned_page(tmp_path_factory):
    """The page tuned to :data:`SHEET`, its tune TOML, and `invpend tune` run on that file with the same seed."""
    st = _studio(**SHEET)
    text = st._tune_toml().read()  # as the page downloads it, before the tuning (the same file)
    _tune_on_page(st)
    path = tmp_path_factory.mktemp("tune") / "tune.toml"
    path.write_text(text)
    code, out, err = run_cli("tune", str(path), "--seed", str(SHEET["tune_seed"]), "--out", str(path.parent / "o"),
                             "--json", "--quiet")  # fmt: skip
    return st, text, code, json.loads(out), err


def test_tune_fills_the_tuned_values_into_the_inputs(tuned_page):
    st, _, _, _, _ = tuned_page
    assert set(st.tuned) == {"q_diag[0]", "q_diag[1]", "q_diag[2]", "q_diag[3]"}
    for i in range(4):
        assert 10.0 ** st.widgets[f"q{i + 1}"].value == pytest.approx(st.tuned[f"q_diag[{i}]"], rel=1e-12)
    assert _line(st).startswith("met every requirement")
    assert json.loads(_attr(st.tune_line.object)) == st.tuned


def test_the_tune_toml_runs_in_invpend_tune_to_the_gains_the_page_filled(tuned_page):
    """The downloaded text validates as a tune file; `invpend tune` on it with the same seed tunes the same values
    (to the last digit) as the page filled in, and says the same verdict."""
    st, text, code, summary, err = tuned_page
    data = tomllib.loads(text)
    spec, _ = pm.parse(data)
    assert spec.requirements.settling_time.max == 3.0 and spec.tune.budget == 40
    assert code == 0, err
    assert summary["tuned"] == st.tuned
    assert summary["met"] is True


def test_the_page_s_status_is_what_invpend_tune_reports(tuned_page):
    """The tuned design on the page: each requirement's value and verdict beside it are `invpend tune`'s
    (summary.json's worst case) for the same design."""
    st, _, _, summary, _ = tuned_page
    st.update(split=False)  # the filled-in design drawn, its status with it
    page = json.loads(_attr(st.plots.req_status.object))
    assert page["met"] is True
    cli_rows = {d["requirement"]: d for d in summary["requirements"]}
    assert [d["requirement"] for d in page["rows"]] == list(cli_rows)
    for d in page["rows"]:
        ref = cli_rows[d["requirement"]]
        assert d["worst_case"] == pytest.approx(ref["worst_case"], rel=1e-9), d["requirement"]
        assert d["met"] == ref["met"] and d["bound"] == ref["bound"]


def test_an_infeasible_sheet_is_one_line_as_invpend_tune_says_it(tmp_path):
    """Settling within 0.2 s with |u| <= 5 N cannot be met: the page's line is the CLI's verdict (it names the
    binding requirement), and the closest design is filled in as `invpend tune` writes it."""
    sheet = {"req_settling_time": 0.2, "req_settling_signal": "theta", "req_max_u": 5.0, "tune_budget": 20}
    st = _studio(**sheet)
    (tmp_path / "t.toml").write_text(st._tune_toml().read())
    _tune_on_page(st)
    code, out, err = run_cli("tune", str(tmp_path / "t.toml"), "--out", str(tmp_path / "o"), "--quiet")
    assert code == 1
    verdict = out.splitlines()[1]
    assert verdict.startswith("NOT MET: the closest design found misses") and "settling_time" in verdict
    assert _line(st).startswith(verdict + " (")
    assert "\n" not in _line(st)
    assert st.tuned and 10.0 ** st.widgets["q1"].value == pytest.approx(st.tuned["q_diag[0]"], rel=1e-12)


@pytest.mark.parametrize(
    "sheet, settings",
    [
        ({"req_max_u": 5.0, "tune_bounds": "kp = [1, 10]"}, core.START),
        ({"req_max_u": 5.0}, core.START.replace(d_mag=2.0)),
    ],
    ids=["no-such-key", "disturbance"],
)
def test_a_sheet_the_tuner_cannot_run_is_one_line_as_invpend_tune_says_it(sheet, settings, tmp_path):
    """A free key the controller has not, or a scenario the tuner cannot run (a disturbance): the page says it
    in one line, as `invpend tune` on the downloaded file says it (exit 2), and starts no tuning."""
    st = _studio(settings, **sheet)
    st._on_tune()
    assert st._job is None
    line = _line(st)
    assert line and "\n" not in line
    (tmp_path / "t.toml").write_text(st._tune_toml().read())
    code, out, err = run_cli("tune", str(tmp_path / "t.toml"), "--out", str(tmp_path / "o"))
    assert code == 2 and out == ""
    assert err.strip().endswith(line), (err, line)


def test_bounds_that_are_not_toml_are_one_line():
    st = _studio(req_max_u=5.0, tune_bounds="q_diag = [1, 2")
    st._on_tune()
    assert st._job is None
    assert _line(st).startswith("tune bounds: not a TOML table's keys") and "\n" not in _line(st)


# ----------------------------------------------------------------------------
# in a browser


def _scenario_file(tmp_path: Path) -> Path:
    """The shipped tune-double-pid's scenario part (the seed's double PID moving the cart 0.2 m), at a page's dt."""
    from invpend.tuning import shipped

    data = tomllib.loads(shipped()["tune-double-pid"].read_text())
    data = {k: v for k, v in data.items() if k not in ("tune", "requirements")}
    data["simulation"] = {"duration": 5.0, "output_dt": 0.01}
    import tomli_w

    path = tmp_path / "double-pid.toml"
    path.write_text(tomli_w.dumps(data))
    return path


@pytest.mark.browser
def test_tune_in_the_browser_fills_the_gains_and_draws_the_regions(tmp_path):
    """In chromium at 1366 x 768: the double PID moving the cart, a sheet typed in (x settling, x overshoot,
    |theta|, |u|), Tune on a small budget: the progress bar shows, the gain inputs end up holding the tuned values
    (`#studio-tune`'s), each requirement's status is drawn, and the regions are on the run's, u's and the pole
    plots.  No horizontal scroll at a laptop's width; no request off this machine, no console error."""
    from .test_studio import _open, _scroll_width, _type, browser_page, needs_browser, studio_server

    if needs_browser.args[0]:
        pytest.skip(needs_browser.kwargs["reason"])
    shots = Path(os.environ.get("STUDIO_SCREENSHOT_DIR", tmp_path))
    server = studio_server("--scenario", str(_scenario_file(tmp_path)))
    with server as (base, proc), browser_page(base) as (page, outside, errors):
        page.set_viewport_size({"width": 1366, "height": 768})
        _open(page, base + "/")
        for name, value in (("req_settling_time", 3), ("req_overshoot", 10), ("req_max_theta", 0.1),
                            ("req_max_u", 10), ("req_damping", 0.2), ("tune_budget", 60)):  # fmt: skip
            _type(page, name, value)
        page.wait_for_function(
            ROWS_DRAWN,
            timeout=60000,
        )
        page.locator(".w-tune button").click()
        page.wait_for_function(
            "() => (window.__all('#studio-tune')[0]?.dataset.json ?? '{}') !== '{}'", polling=200, timeout=600000
        )
        tuned = json.loads(page.locator("#studio-tune").get_attribute("data-json"))
        bar = page.locator("progress")
        assert bar.is_visible() and bar.get_attribute("max") == "60" and bar.get_attribute("value") == "60"
        assert set(tuned) == {f"{g}.{k}" for g in ("angle", "cart") for k in ("kp", "ki", "kd")}
        names = {"angle.": "", "cart.": "cart_"}
        for key, v in tuned.items():
            g, k = key.split(".")
            box = page.locator(f".w-{names[g + '.']}{k} input")
            page.wait_for_function("([el, v]) => Math.abs(+el.value - v) <= 1e-9 * Math.abs(v)",
                                   arg=[box.element_handle(), v], timeout=60000)  # fmt: skip
        page.wait_for_function(
            ROWS_DRAWN,
            timeout=60000,
        )
        counts = page.evaluate(REGION_COUNTS)
        assert counts["quads"] >= 2 and counts["patches"] >= 1, counts  # the run's, u's, the pole map's
        page.screenshot(path=str(shots / "studio-tune-1366x768.png"))
        page.screenshot(path=str(shots / "studio-tune-1366.png"), full_page=True)
        scroll, client = _scroll_width(page)
        assert scroll <= client == 1366 - (1366 - client), (scroll, client)
        assert not outside and not errors, (outside, errors)
    said = proc.stdout.read()  # the server's terminal: its start line and Ctrl-C's, no warning or traceback
    print(said)
    assert "Warning" not in said and "Traceback" not in said and "rror" not in said, said


#: each requirement's status is drawn (five of them)
ROWS_DRAWN = """() => {
  const el = window.__all('#studio-requirements')[0];
  return !!el && (JSON.parse(el.dataset.json).rows || []).length == 5;
}"""

#: the requirement regions BokehJS holds: rows of the quads' and the patches' sources
REGION_COUNTS = """() => {
  const out = {quads: 0, patches: 0};
  for (const doc of Bokeh.documents) {
    for (const m of doc.all_models) {
      const tags = [...(m.tags || []), ...((m.glyph && m.glyph.tags) || [])];
      if (m.data_source && tags.includes('studio-requirement')) {
        const n = m.data_source.get_length() || 0;
        out[m.glyph.type == 'Patches' ? 'patches' : 'quads'] += n;
      }
    }
  }
  return out;
}"""


def test_a_tune_file_uploaded_fills_the_sheet_and_downloads_the_same_sheet():
    """The shipped tune-double-pid, loaded from disk on the page: its plant and gains fill the inputs, its
    requirements and tuning the sheet; the page's tune TOML then holds the same [requirements] and [tune]."""
    from types import SimpleNamespace

    from invpend.tuning import shipped

    text = shipped()["tune-double-pid"].read_text()
    st = _studio()
    st._on_upload(SimpleNamespace(new=text.encode()))
    mine, _ = pm.parse(tomllib.loads(st._tune_toml().read()))
    ref, _ = pm.parse(tomllib.loads(text))
    assert mine.requirements == ref.requirements
    assert mine.tune == ref.tune
    assert mine.controller == ref.controller


def test_a_tuning_under_way_ends_when_the_server_stops():
    """Ctrl-C on the server (which then waits for the tuning's thread) ends a tuning at its next batch, well before
    its budget; a stopped tuning is said as a failure, not filled in."""
    st = _studio(req_max_u=20.0, req_settling_time=3.0, req_settling_signal="theta", tune_budget=100_000)
    st._on_tune()
    try:
        app.stop_tunings()
        with pytest.raises(app.TuningStopped):
            st._job[0].result(timeout=600)
        assert st._job[1].n < 100_000
    finally:
        app._STOP.clear()
    st._poll_tune()
    assert st.tuned == {} and "internal error (TuningStopped)" in _line(st)


def test_a_tuning_that_waits_for_another_page_s_says_so():
    """One tuning at a time runs on a server: a page whose Tune waits behind another page's says it
    waits (its progress bar at 0 said nothing), then tunes as usual once the other is done."""
    import threading

    other = threading.Event()
    blocker = app._TUNER.submit(other.wait, 600)  # another page's tuning, still running
    try:
        st = _studio(req_max_u=20.0, req_settling_time=3.0, req_settling_signal="theta", tune_budget=20)
        st._on_tune()
        assert st._job is not None, st.tune_line.object
        st._poll_tune()
        assert _line(st) == app.QUEUED
    finally:
        other.set()
    blocker.result(timeout=60)
    st._job[0].result(timeout=600)
    st._poll_tune()
    assert st._job is None and app.QUEUED not in _line(st) and st.tuned
