"""The studio page: Panel widgets and Bokeh figures over :mod:`invpend.studio.core`.

Every input is one :class:`~invpend.studio.core.Settings` field and one URL
query parameter (read at page load, written once a change is drawn), so the
address bar holds the design.  A change sends the linear views to the browser
in a message of its own, then computes the nonlinear run and sends it; a wrong
value shows its message next to its group of inputs and leaves the last good
plots in place.  ``#studio-rev-linear`` and ``#studio-rev-nonlinear`` count
the redraws in ``data-rev`` (the browser test times them).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import dataclasses
import html
import io
import json
import logging
import threading
import time
import traceback

import panel as pn
from bokeh.core.property.validation import without_property_validation
from bokeh.models import CustomJSTickFormatter

from .._compat import bokeh_internals
from ..app import scenarios
from ..errors import InvpendError
from ..params import PRESETS
from ..tuning import problem as pm
from ..tuning import tune
from . import core, fields, plots
from . import requirements as rq
from .plots import set_text

log = logging.getLogger("invpend.studio")

_WEIGHTS = {"q1", "q2", "q3", "q4", "log_r", "q_matrix"}
#: what choosing a controller takes from its shipped example: the run it needs and the weights tuned for it
SWITCH_KEYS = {
    "swing-up": {"theta0", "f_max", "x_limit", "duration", "ts", "delay", "discrete", "observer", *_WEIGHTS},
    "mpc": {"ts", "f_max", "x_limit", "mpc_x_max", "horizon", "discrete", "observer", "theta0", *_WEIGHTS},
}
#: the log sliders' readout (10 to the slider's value); a Bokeh model belongs to one document: one per page
LOG_FORMAT_JS = "return Math.pow(10, tick).toPrecision(3)"
#: how long [ms] Panel holds a change from the browser before it processes it (Panel's default, 50 ms, coalesces
#: bursts; here it was a third of the redraw latency, and the page coalesces by itself: the changes that arrive
#: while a redraw is queued or running share the next one)
CHANGE_DELAY_MS = 0


#: the text inputs that hold a row of numbers (wider boxes)
WIDE = {"q_matrix", "poles", "observer_poles", "tune_bounds"}
#: how often [ms] the page reads a running tuning's progress
TUNE_POLL_MS = 250
#: one tuning at a time on this server (two cores: a second would only slow the first); pages queue theirs
_TUNER = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="invpend-tune")
#: what the page says while its tuning waits for another page's
QUEUED = "waiting: another page's tuning runs first (one at a time on this server)"


#: set when the server stops: a tuning under way ends at its next batch (the interpreter waits for its thread)
_STOP = threading.Event()


class TuningStopped(Exception):
    """The server stopped while a tuning ran."""


def stop_tunings() -> None:
    """End the tunings under way at their next batch of designs (the server is stopping)."""
    _STOP.set()


class TuneProgress:
    """What the tuner advances (tqdm's ``update``), from its thread; the page's poll reads ``n``."""

    def __init__(self):
        self.n = 0

    def update(self, n: int = 1) -> None:
        """Count ``n`` more designs evaluated; end the tuning if the server is stopping.

        Parameters
        ----------
        n : int
            Designs.

        Raises
        ------
        TuningStopped
            Once :func:`stop_tunings` was called.
        """
        if _STOP.is_set():
            raise TuningStopped("the studio stopped")
        self.n += n


def _tune(data: dict, progress: TuneProgress):
    """Run ``invpend tune``'s tuner on the page's tune file (in the tuning thread)."""

    return tune(data, progress=progress)


def _widget(f: fields.PageField, value, log_format) -> pn.widgets.Widget:
    """The widget of the page input ``f`` (:data:`invpend.studio.fields.FIELDS`) showing ``value``; a log slider
    reads out with ``log_format`` (a Bokeh model belongs to one document: one per page)."""
    if f.kind == "log":  # log10 of a weight, read out as the weight
        return pn.widgets.FloatSlider(name=f.label, start=-3, end=3, step=0.1, value=value, format=log_format)
    if f.kind == "select":
        return pn.widgets.Select(name=f.label, options=list(f.choices), value=value, width=150)
    if f.kind == "check":
        return pn.widgets.Checkbox(name=f.label, value=value)
    if f.kind == "text":
        return pn.widgets.TextInput(name=f.label, value=value, width=310 if f.name in WIDE else 150)
    if f.kind == "int":  # the spec's bounds (whole numbers: the box steps within them)
        b = f.bounds
        return pn.widgets.IntInput(name=f.label, value=int(value), start=b.get("ge"), end=b.get("le"), width=150)
    return pn.widgets.FloatInput(name=f.label, value=float(value), width=150)


class Studio:
    """One browser session's page.

    Parameters
    ----------
    initial : invpend.studio.core.Settings
        The inputs the page opens with.
    left_out : list of str
        What of the scenario it opened with the page leaves out, and why (said next to the run).
    sheet : invpend.studio.requirements.Sheet, optional
        The requirement sheet and tuning inputs it opens with (a tune file's); the defaults when None.
    """

    def __init__(self, initial: core.Settings, left_out=(), sheet: rq.Sheet | None = None):
        self.settings = self.initial = initial
        self.initial_sheet = sheet or rq.Sheet()
        self.left_out = list(left_out)
        self._notes: dict[str, str] = {}  # what the errors say of the result drawn, by group
        self.linear_rev = self.nonlinear_rev = 0
        self.linear_ms = self.nonlinear_ms = 0.0
        self._t_event = self._t_start = None
        self._pending = False
        self.scenario = self._nl_scenario = None
        self.data = None
        self._job = self._poll = None  # a tuning under way: (future, progress), and its poll
        self._tuning_says = ""  # what the page says while its tuning runs
        self.tuned: dict[str, float] = {}  # the last tuning's values, as the tuner names them
        self._build_widgets(initial)
        self._build_page_parts()
        self._build_layout()

    # ------------------------------------------------------------------ widgets
    def _build_widgets(self, s: core.Settings) -> None:
        log_format = CustomJSTickFormatter(code=LOG_FORMAT_JS)
        w = {f.name: _widget(f, getattr(s, f.name), log_format) for f in fields.FIELDS}
        self.widgets = w
        for name, widget in w.items():
            widget.css_classes = [*widget.css_classes, f"w-{name}"]  # a handle for tests and styles
            bokeh_internals.set_change_delay(widget, CHANGE_DELAY_MS)
            widget.param.watch(self._on_change, "value")
        w["preset"].param.watch(self._on_preset, "value")
        for key in ("controller", "observer", "pendulum", "ref_kind", "input", "tracking", "d_kind"):
            w[key].param.watch(self._show_relevant, "value")
        w["controller"].param.watch(self._on_controller, "value")
        self._show_relevant()
        self.upload = pn.widgets.FileInput(accept=".toml", name="scenario file", width=300, css_classes=["w-upload"])
        self.upload.param.watch(self._on_upload, "value")
        self.errors = {f: pn.pane.HTML(_error_html(f, ""), margin=(0, 5)) for f in core.ERROR_FIELDS}
        self._build_sheet_widgets(log_format)

    def _build_sheet_widgets(self, log_format) -> None:
        """The requirement sheet's and the tuning's inputs, the Tune button, its progress bar and its line."""
        sh = self.initial_sheet
        self.sheet_widgets = {f.name: _widget(f, getattr(sh, f.name), log_format) for f in rq.SHEET_FIELDS}
        for name, widget in self.sheet_widgets.items():
            widget.css_classes = [*widget.css_classes, f"w-{name}"]
            widget.param.watch(self._on_sheet, "value")
        self.sheet_widgets["tune_bounds"].placeholder = "e.g. angle = { kp = [30, 600] }"
        self.tune_button = pn.widgets.Button(name="Tune", button_type="primary", width=90, css_classes=["w-tune"])
        self.tune_button.on_click(self._on_tune)
        self.tune_progress = pn.indicators.Progress(value=0, max=100, width=220, visible=False, margin=(12, 5))
        self.tune_line = pn.pane.HTML(_tune_html("", {}), width=330, margin=(0, 5))

    def _show_relevant(self, *_) -> None:
        """Show only the inputs the chosen controller, observer and pendulum model read."""
        w = self.widgets
        kind = w["controller"].value
        for k in ("q1", "q2", "q3", "q4", "log_r", "q_matrix"):
            w[k].visible = kind in ("lqr", "swing-up", "mpc")
        w["poles"].visible = kind == "place"
        w["tracking"].visible = kind in ("lqr", "place")
        w["qi"].visible = kind == "lqr" and w["tracking"].value == "integral"
        w["d_mag"].name = "disturbance pulse [N]" if w["d_kind"].value == "pulse" else "impulse area [N s]"
        for k in core.SWING_UP_KEYS:
            w[f"su_{k}"].visible = kind == "swing-up"
        for k in ("horizon", "mpc_x_max", "mpc_theta_max"):
            w[k].visible = kind == "mpc"
        w["ref_x"].visible = w["ref_start"].visible = w["ref_kind"].value != "none"
        w["ref_ramp"].visible = w["ref_kind"].value == "ramp"
        for k in ("kp", "ki", "kd", "tau"):
            w[k].visible = kind in ("pid", "double-pid")
            w[f"cart_{k}"].visible = kind == "double-pid"
        feedback = kind in ("lqr", "place")
        w["observer"].visible = w["discrete"].visible = feedback
        w["observer_poles"].visible = feedback and w["observer"].value == "place"
        w["qn_diag"].visible = w["rn_diag"].visible = feedback and w["observer"].value == "kalman"
        w["I"].disabled = w["pendulum"].value != "inertia"
        voltage = w["input"].value == "voltage"
        for k in core.MOTOR_NAMES:
            w[f"motor_{k}"].visible = voltage
        w["f_max"].name = "voltage limit [V] (0 = none)" if voltage else "force limit [N] (0 = none)"

    def sync_url(self) -> None:
        """Open with the inputs the URL query holds, and put every input in it (share and reopen a design).

        The inputs are not left synced: Panel's sync writes the address on every change, in a message that goes
        before the redraw (and the browser answers it).  :meth:`write_url` writes it once a change is drawn.
        """
        loc = pn.state.location
        if loc is None:
            return
        for name, widget in self.widgets.items():
            loc.sync(widget, {"value": name})
        search = loc.search
        for widget in self.widgets.values():
            loc.unsync(widget)  # which also takes its value out of the query: put back below
        loc.search = search

    def write_url(self) -> None:
        """Put the current inputs in the URL query, as :meth:`sync_url` does (in the message being held)."""
        loc = pn.state.location
        if loc is None:
            return
        query = {}
        for name, widget in self.widgets.items():
            if widget.value is None:
                continue
            v = widget.param["value"].serialize(widget.value)
            query[name] = v if isinstance(v, str) else json.dumps(v)
        loc.update_query(**query)

    def _values(self) -> core.Settings:
        vals = {}
        for f in dataclasses.fields(core.Settings):
            v = self.widgets[f.name].value
            if v is None:
                raise core.StudioInputError(core.field_of_setting(f.name), f"{f.name}: a number is needed")
            vals[f.name] = v
        return core.Settings(**vals)

    def _on_controller(self, event) -> None:
        """Choosing the swing-up or the MPC brings its shipped example's run (hanging down with a force limit
        and a track; a sample time, a 5 N motor on a +-0.3 m track) and the weights tuned for it."""
        example = {"swing-up": "swing-up", "mpc": "mpc-constrained"}.get(event.new)
        if example is None:
            return

        data, _ = scenarios.read_toml(example, scenarios.shipped(), "scenario", "shipped scenarios")
        shipped = core.settings_from_scenario(data, self._values_or_default())
        keep = set(core.PARAMETER_NAMES) | {"preset", "pendulum", "input", "controller"}
        for f in dataclasses.fields(core.Settings):
            if f.name not in keep and f.name in SWITCH_KEYS[event.new]:
                self.widgets[f.name].value = getattr(shipped, f.name)

    def _values_or_default(self) -> core.Settings:
        try:
            return self._values()
        except core.StudioInputError:
            return self.settings

    def _on_preset(self, event) -> None:
        p = PRESETS[event.new]
        for k in core.PARAMETER_NAMES:  # each change is coalesced into one redraw by _on_change
            self.widgets[k].value = getattr(p, k)

    def _on_upload(self, event) -> None:
        """A scenario (or preset, or tune) file from the user's disk: its plant, controller and run fill the inputs
        (and a tune file's requirements and tuning the sheet)."""
        import tomllib

        try:
            data = tomllib.loads(event.new.decode("utf-8"))
            if "parameters" in data:  # a preset file
                s = core.settings_from_preset_file(data, self.settings)
            else:
                s = core.settings_from_scenario(data, self.settings)
            # a tune file (as the page downloads one): its requirement sheet and tuning too
            sheet = rq.sheet_from_tune(data, self._sheet()) if "requirements" in data or "tune" in data else None
        except Exception as exc:  # a bad file is shown, never fatal
            self._show_error(core.StudioInputError("plant", f"cannot read {self.upload.filename!r}: {exc}"))
            return
        for f in dataclasses.fields(core.Settings):
            self.widgets[f.name].value = getattr(s, f.name)
        if sheet is not None:
            for f in rq.SHEET_FIELDS:
                self.sheet_widgets[f.name].value = getattr(sheet, f.name)

    def _on_change(self, event) -> None:
        if self._pending:
            return
        self._pending = True
        self._t_event = time.perf_counter()  # the server's redraw times count from the first event
        _later(self._update_pending)  # with this session's document current, once Bokeh's reply to it is out

    def _update_pending(self) -> None:
        # not if drawn meanwhile: the page's first render draws the inputs its address set (each queued this)
        if self._pending:
            self.update()

    # ------------------------------------------------------------------ figures
    def _build_page_parts(self) -> None:
        """The plots, and the page's own parts: the redraw markers, the paint shim and the downloads."""
        self.plots = plots.Plots()
        self._design_key = None
        # the redraw counts of the linear views and of the run, each with the server's time from the input event
        # to its redraw [ms], for the browser test (each pane goes out with the redraw it counts)
        self.marker_lin = pn.pane.HTML(_marker_html("linear", 0, 0.0), width=5, margin=0)
        self.marker_nl = pn.pane.HTML(_marker_html("nonlinear", 0, 0.0), width=5, margin=0)
        self.shim = plots.BokehPaintShim(width=0, height=0, margin=0)
        self.downloads = pn.Row(
            pn.widgets.FileDownload(callback=self._toml, filename="studio.toml", label="scenario TOML", width=130),
            pn.widgets.FileDownload(callback=self._tune_toml, filename="tune.toml", label="tune TOML", width=110),
            pn.widgets.FileDownload(callback=self._header, filename="gains.h", label="C header", width=110),
            pn.widgets.FileDownload(callback=self._json, filename="gains.json", label="JSON", width=90),
        )

    def _sheet_column(self) -> pn.Column:
        """The requirement sheet with each requirement's status, and the tuning's inputs, button and line."""
        sw = self.sheet_widgets
        return pn.Column(
            "### Requirements",
            pn.Row(sw["req_settling_time"], sw["req_settling_signal"]),
            pn.Row(sw["req_overshoot"], sw["req_overshoot_signal"]),
            pn.Row(sw["req_rise_time"], sw["req_max_u"]),
            pn.Row(sw["req_max_theta"], sw["req_max_x"]),
            pn.Row(sw["req_gain_margin_db"], sw["req_phase_margin_deg"]),
            pn.Row(sw["req_delay_margin"], sw["req_damping"]),
            pn.Row(sw["rob_spread"], sw["rob_samples"]),
            sw["rob_seed"],
            self.plots.req_status,
            "### Tune",
            sw["tune_bounds"],
            pn.Row(sw["tune_budget"], sw["tune_objective"]),
            sw["tune_seed"],
            pn.Row(self.tune_button, self.tune_progress),
            self.tune_line,
        )

    def _build_layout(self) -> None:
        w, e = self.widgets, self.errors
        plant = pn.Column(
            "### Plant",
            pn.Row(w["preset"], w["pendulum"]),
            pn.pane.HTML("<small>or load a scenario / preset file (TOML):</small>", margin=(0, 5)),
            self.upload,
            pn.Row(w["M"], w["m"]),
            pn.Row(w["l"], w["I"]),
            pn.Row(w["b"], w["c"]),
            pn.Row(w["g"], w["input"]),
            pn.Row(w["motor_R"], w["motor_Kt"]),
            pn.Row(w["motor_Ke"], w["motor_N"]),
            w["motor_r"],
            e["plant"],
            self.plots.plant_info,
        )
        ctrl = pn.Column(
            "### Controller",
            w["controller"],
            w["q1"],
            w["q2"],
            w["q3"],
            w["q4"],
            w["log_r"],
            w["q_matrix"],
            w["poles"],
            pn.Row(w["tracking"], w["qi"]),
            pn.Row(w["su_k"], w["su_a_max"]),
            pn.Row(w["su_kx"], w["su_kv"]),
            pn.Row(w["su_theta_switch"], w["su_rate_switch"]),
            pn.Row(w["horizon"], w["mpc_x_max"]),
            w["mpc_theta_max"],
            pn.Row(w["kp"], w["cart_kp"]),
            pn.Row(w["ki"], w["cart_ki"]),
            pn.Row(w["kd"], w["cart_kd"]),
            pn.Row(w["tau"], w["cart_tau"]),
            e["controller"],
            pn.Row(w["observer"]),
            w["observer_poles"],
            pn.Row(w["qn_diag"], w["rn_diag"]),
            e["observer"],
            "### Digital",
            w["discrete"],
            pn.Row(w["ts"]),
            w["delay"],
            e["digital"],
        )
        sheet = self._sheet_column()
        nonlinear = pn.Column(
            "### Nonlinear run",
            pn.Row(w["theta0"], w["f_max"], w["x_limit"]),
            pn.Row(w["duration"], w["output_dt"], w["theta_limit"]),
            pn.Row(w["ref_kind"], w["ref_x"], w["ref_start"]),
            pn.Row(w["ref_ramp"]),
            pn.Row(w["d_kind"], w["d_mag"], w["d_start"]),
            pn.Row(w["d_width"]),
            pn.Row(w["noise_theta"], w["noise_x"], w["noise_seed"]),
            pn.Row(w["noise_theta_dot"], w["noise_x_dot"]),
            e["nonlinear"],
            self.plots.fig_nl,
            self.plots.fig_u,
            self.plots.animation,
            self.plots.nl_info,
        )
        linear = pn.Column(
            "### Design",
            self.plots.design_info,
            pn.Row(self.plots.fig_step, self.plots.fig_imp),
            pn.Row(self.plots.fig_pz, self.plots.fig_rl),
            pn.Row(pn.Column(self.plots.fig_mag, self.plots.fig_phase), self.plots.fig_nyq),
        )
        header = pn.Row(
            pn.pane.HTML("<h2 style='margin:4px'>invpend studio</h2>"),
            self.downloads,
            self.marker_lin,
            self.marker_nl,
            self.shim,
        )
        # a flowing layout: the run's column goes below the design's where the window is narrower than the three
        # (1366 px: two columns, 1920 px: three); never a horizontal scroll
        body = pn.FlexBox(
            pn.Column(plant, ctrl, sheet, width=340), linear, nonlinear, flex_wrap="wrap", align_items="flex-start"
        )
        self.layout = pn.Column(header, body, sizing_mode="stretch_width")

    # ------------------------------------------------------------------ updates
    @without_property_validation  # Bokeh's switch for update callbacks: the values set here are ours (~1 ms)
    def update(self, split: bool = True) -> None:
        """Recompute the linear views and send them; then the nonlinear run, in a message of its own; never raise.

        Parameters
        ----------
        split : bool
            Send the linear views at once and compute the run on the next tick (the linear views reach the
            browser without waiting for the run); False: both in one message (the page's first render).
        """
        self._pending = False
        self._t_start, self._t_event = self._t_event or time.perf_counter(), None
        with pn.io.hold():
            try:
                self._update_linear()
            except Exception as exc:  # the server never dies: any failure is shown, the last good views stay
                self._clear_errors()
                self._show_error(exc)
            else:
                set_text(self.marker_lin, _marker_html("linear", self.linear_rev, self.linear_ms))
            if not split:
                self._run_nonlinear()
        if split:  # the run (if its scenario is new), then the address, once the linear patch is out
            _later(self._run_nonlinear_later)
        else:
            self.write_url()

    @without_property_validation
    def _run_nonlinear_later(self) -> None:
        if self._pending:  # a newer change is queued: its update starts the run of its own scenario
            return
        with pn.io.hold():
            self._run_nonlinear()
        _later(self._write_url_held)  # a message of its own, after the run's (~5 ms of Panel's query code)

    def _write_url_held(self) -> None:
        with pn.io.hold():
            self.write_url()

    def _run_nonlinear(self) -> None:
        """The nonlinear run of the last good scenario, if it has not run yet, and its redraw count."""
        if self.scenario is None or self.scenario is self._nl_scenario:
            return
        self._nl_scenario = self.scenario
        self._update_nonlinear_safe()
        self._draw_sheet()
        set_text(self.marker_nl, _marker_html("nonlinear", self.nonlinear_rev, self.nonlinear_ms))

    def _show_error(self, exc: Exception, shown: str = "the last good result") -> None:
        """Say what is wrong next to its group of inputs, and which result the plots show instead ("" : this one)."""
        if isinstance(exc, core.StudioInputError):
            field, text = exc.field, str(exc)
        else:
            log.error("studio: %s", traceback.format_exc())
            field, text = "controller", f"internal error ({type(exc).__name__}): {exc}"
        set_text(self.errors[field], _error_html(field, text + (f" (showing {shown})" if shown else "")))

    def _clear_errors(self) -> None:
        """Leave only what is said of the result drawn (an unstable design; the defaults shown instead)."""
        for f, pane in self.errors.items():
            set_text(pane, _error_html(f, self._notes.get(f, "")))

    def _inputs(self):
        """The page's inputs and their scenario, or, when nothing was drawn yet (an address with a bad value),
        the defaults' with the error that kept the inputs from being used."""
        try:
            s = self._values()
            return (s, *core.build_scenario(s), None)
        except core.StudioInputError as exc:
            if self.scenario is not None:
                raise
            return (self.initial, *core.build_scenario(self.initial), exc)

    def _update_linear(self) -> None:
        t0 = self._t_start
        s, scenario, data, wrong = self._inputs()
        key = core.design_key(data)
        if key == self._design_key:  # only the nonlinear run's inputs changed
            self.settings, self.scenario, self.data = s, scenario, data
            self._clear_errors()
            self.linear_rev += 1
            self.linear_ms = 1e3 * (time.perf_counter() - t0)
            return
        plant = core.plant_view(scenario)
        views = core.linear_views(scenario)
        self.settings, self.scenario, self.data, self._design_key = s, scenario, data, key
        self._notes = {}
        if wrong is not None:
            what = "the defaults'" if self.initial == core.START else "the starting scenario's"
            self._notes[wrong.field] = f"{wrong} (showing {what} result)"
        if views.unstable:  # drawn as it is: its responses, poles and verdicts say why
            worst = max(views.closed_loop_poles, key=lambda p: p.real if scenario.loop.sample_time is None else abs(p))
            note = f"unstable design: closed-loop pole at {core._fmt_c(worst)}"
            self._notes["controller"] = "; ".join(filter(None, (self._notes.get("controller"), note)))
        self._clear_errors()
        self.plots.draw_plant(plant)
        self.plots.draw_linear(views, plant, scenario)
        self.linear_rev += 1
        self.linear_ms = 1e3 * (time.perf_counter() - t0)

    def _update_nonlinear_safe(self) -> None:
        try:
            t0 = self._t_start
            nl = core.nonlinear_view(self.scenario)
            self.plots.draw_nonlinear(nl, self.left_out)
            self.nonlinear_rev += 1
            self.nonlinear_ms = 1e3 * (time.perf_counter() - t0)
        except Exception as exc:
            self._show_error(
                exc
                if isinstance(exc, core.StudioInputError)
                else core.StudioInputError("nonlinear", f"{type(exc).__name__}: {exc}")
            )

    # ------------------------------------------------------------------ requirements and tuning
    def _sheet(self) -> rq.Sheet:
        vals = {}
        for f in rq.SHEET_FIELDS:
            v = self.sheet_widgets[f.name].value
            if v is None:
                raise core.StudioInputError("tune", f"{f.name}: a number is needed")
            vals[f.name] = v
        return rq.Sheet(**vals)

    def _on_sheet(self, event) -> None:
        _later(self._draw_sheet_held)

    def _draw_sheet_held(self) -> None:
        with pn.io.hold():
            self._draw_sheet()

    def _draw_sheet(self) -> None:
        """The sheet's regions on the plots and each requirement's status, for the page's last good design."""
        if self.scenario is None:
            return
        try:
            sheet = self._sheet()
            status = None
            if rq.requirements_table(sheet):
                try:
                    status = rq.status(rq.tune_data(self.settings, sheet))
                except InvpendError as exc:  # a sheet the tuner cannot run here: said, the regions still drawn
                    status = rq.Status([], False, str(exc))
            self.plots.draw_requirements(sheet, self.scenario, status)
        except Exception as exc:  # the server never dies: said in the tuning's line
            log.error("studio: %s", traceback.format_exc())
            set_text(self.tune_line, _tune_html(f"internal error ({type(exc).__name__}): {exc}", self.tuned, True))

    def _on_tune(self, event=None) -> None:
        """Start the tuner on the page's tune file in the tuning thread; a file it cannot run is one line now."""
        if self._job is not None:
            return
        try:
            s, sheet = self._values(), self._sheet()
            if not sheet.tune_bounds.strip() and rq.default_bounds(s):  # the bounds tuned within, on the page
                sheet = sheet.replace(tune_bounds=rq.default_bounds(s))
                self.sheet_widgets["tune_bounds"].value = sheet.tune_bounds
            data = rq.tune_data(s, sheet)

            pm.problem(*pm.parse(data, "studio"))  # as `invpend tune` checks before any work
        except InvpendError as exc:
            set_text(self.tune_line, _tune_html(str(exc), self.tuned, True))
            return
        progress = TuneProgress()
        self._job = (_TUNER.submit(_tune, data, progress), progress)
        self.tune_progress.param.update(value=0, max=int(sheet.tune_budget), visible=True)
        self.tune_button.disabled = True
        self._tuning_says = f"tuning: {sheet.tune_budget} designs at most ..."
        set_text(self.tune_line, _tune_html(self._tuning_says, self.tuned))
        doc = pn.state.curdoc
        if doc is not None and doc.session_context is not None:
            self._poll = pn.state.add_periodic_callback(self._poll_tune, period=TUNE_POLL_MS)

    def _poll_tune(self) -> None:
        """The progress of the tuning under way; once done, its values in the inputs and its verdict in one line."""
        if self._job is None:
            return
        future, progress = self._job
        self.tune_progress.value = min(progress.n, self.tune_progress.max)
        if not future.done():  # one tuning at a time on a server: another page's may run first
            says = self._tuning_says if future.running() else QUEUED
            if self.tune_line.object != _tune_html(says, self.tuned):
                set_text(self.tune_line, _tune_html(says, self.tuned))
            return
        if self._poll is not None:
            self._poll.stop()
        self._job = self._poll = None
        self.tune_button.disabled = False
        self.tune_progress.value = self.tune_progress.max  # done (the search may stop before its budget)
        try:
            result = future.result()
            s = rq.settings_from_tuned(self._values_or_default(), result.tuned)
        except InvpendError as exc:  # as the CLI says it
            set_text(self.tune_line, _tune_html(str(exc), self.tuned, True))
            return
        except Exception as exc:
            log.error("studio: %s", traceback.format_exc())
            set_text(self.tune_line, _tune_html(f"internal error ({type(exc).__name__}): {exc}", self.tuned, True))
            return
        self.tuned = result.tuned
        for f in dataclasses.fields(core.Settings):  # each change is coalesced into one redraw by _on_change
            if self.widgets[f.name].value != getattr(s, f.name):
                self.widgets[f.name].value = getattr(s, f.name)
        set_text(self.tune_line, _tune_html(rq.result_line(result), self.tuned, not result.met))

    # ------------------------------------------------------------------ downloads
    def _toml(self):
        return io.StringIO(core.to_toml(self.data))

    def _tune_toml(self):
        """The scenario with [tune] and [requirements] (``invpend tune tune.toml`` runs the page's tuning)."""
        try:
            return io.StringIO(core.to_toml(rq.tune_data(self.settings, self._sheet())))
        except InvpendError as exc:
            set_text(self.tune_line, _tune_html(str(exc), self.tuned, True))
            return io.StringIO(f"# no tune file: {exc}\n")

    def _header(self):
        return io.StringIO(core.gains_text(self.scenario, "c"))

    def _json(self):
        return io.StringIO(core.gains_text(self.scenario, "json"))


def _later(callback) -> None:
    """Run ``callback`` on a later tick of this session, once nothing is being written to its browser.

    Bokeh writes a message frame by frame, one frame a tick, under the socket's write lock; its reply to the
    change being processed is on its way when the change's callbacks run.  A patch made while the lock is
    held is queued by Panel, which polls for the lock every 10 ms (``panel.io.document._dispatch_msgs``).
    Waiting for the lock first (not holding the document's lock meanwhile) has the callback's patch written
    the moment it is made.  Not served (a notebook, a test): at once.
    """
    doc = pn.state.curdoc
    if doc is None or doc.session_context is None:
        callback()
        return

    async def when_free() -> None:
        await bokeh_internals.wait_for_writes(doc)
        if bokeh_internals.page_closed(doc):
            return  # the page was closed meanwhile (a destroyed document has no session context)
        doc.add_next_tick_callback(callback)

    task = asyncio.ensure_future(when_free())
    _TASKS.add(task)  # the loop keeps only a weak reference to a task
    task.add_done_callback(_TASKS.discard)


#: the :func:`_later` tasks under way
_TASKS: set = set()


def _marker_html(stage: str, rev: int, ms: float) -> str:
    return f'<span id="studio-rev-{stage}" data-rev="{rev}" data-ms="{ms:.1f}"></span>'


def _tune_html(text: str, tuned: dict, wrong: bool = False) -> str:
    colour = "#b00020" if wrong else "#1e4f7b"
    payload = html.escape(json.dumps(tuned), quote=True)
    return (
        f'<div id="studio-tune" data-json="{payload}" style="color:{colour};max-width:330px">{html.escape(text)}</div>'
    )


def _error_html(field: str, text: str) -> str:
    return f'<div id="error-{field}" style="color:#b00020;font-weight:bold;max-width:330px">{html.escape(text)}</div>'


def page(initial: core.Settings, left_out=(), sheet=None):
    """A new page for one browser session.

    Parameters
    ----------
    initial : invpend.studio.core.Settings
        The inputs the page opens with.
    left_out : list of str
        What of the scenario it was opened with the page leaves out, and why (said next to the run).
    sheet : invpend.studio.requirements.Sheet, optional
        The requirement sheet it opens with (a tune file's); the defaults when None.

    Returns
    -------
    panel.viewable.Viewable
        The page's layout.
    """
    studio = Studio(initial, left_out, sheet)
    studio.sync_url()
    studio.update(split=False)
    return studio.layout
