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
import dataclasses
import html
import io
import json
import logging
import math
import time
import traceback

import numpy as np
import panel as pn
import param
from bokeh.core.property.validation import without_property_validation
from bokeh.models import ColumnDataSource, CustomJSTickFormatter, LegendItem, Range1d
from bokeh.plotting import figure

from .._compat import bokeh_internals
from ..conventions import UNITS
from ..params import PRESETS
from . import core, fields

log = logging.getLogger("invpend.studio")

#: the unit of the controller's output u for each plant input
INPUT_UNITS = {"force": "N", "acceleration": "m/s^2", "voltage": "V"}
_WEIGHTS = {"q1", "q2", "q3", "q4", "log_r", "q_matrix"}
#: what choosing a controller takes from its shipped example: the run it needs and the weights tuned for it
SWITCH_KEYS = {
    "swing-up": {"theta0", "f_max", "x_limit", "duration", "ts", "delay", "discrete", "observer", *_WEIGHTS},
    "mpc": {"ts", "f_max", "x_limit", "mpc_x_max", "horizon", "discrete", "observer", "theta0", *_WEIGHTS},
}
#: the log sliders' readout (10 to the slider's value); a Bokeh model belongs to one document: one per page
LOG_FORMAT_JS = "return Math.pow(10, tick).toPrecision(3)"
PALETTE = {"theta": "#1f77b4", "x": "#d62728", "u": "#2ca02c"}
#: how long [ms] Panel holds a change from the browser before it processes it (Panel's default, 50 ms, coalesces
#: bursts; here it was a third of the redraw latency, and the page coalesces by itself: the changes that arrive
#: while a redraw is queued or running share the next one)
CHANGE_DELAY_MS = 0


class CartPoleAnimation(pn.reactive.ReactiveHTML):
    """The cart and the pendulum drawn on a canvas in the browser, replaying ``frames`` in real time.

    ``frames`` is JSON text of [t [s], x [m], theta [rad]] rows (a string goes to the browser as it is; a list of
    lists cost Bokeh ~10 ms of validation per redraw); the drawing scale is worked out once per run, not per frame.
    """

    frames = param.String(default="[]")
    rod = param.Number(default=0.376)  # drawn pendulum length [m]

    _template = (
        '<canvas id="canvas" width="560" height="210" style="border:1px solid #ccc;background:#fbfbfb"></canvas>'
    )
    _scripts = {
        "render": """
            state.load = () => {
              state.f = JSON.parse(data.frames);
              state.span = state.f.reduce((a, r) => Math.max(a, Math.abs(r[1])), 0.5) * 1.2 + data.rod;
              state.i = 0;
            };
            state.load();
            state.draw = () => {
              const f = state.f;
              const ctx = canvas.getContext('2d');
              ctx.clearRect(0, 0, canvas.width, canvas.height);
              if (!f.length) return;
              const k = state.i % f.length;
              const [t, x, th] = f[k];
              const s = canvas.width / (2 * state.span), y0 = canvas.height - 40, cx = canvas.width / 2 + x * s;
              ctx.strokeStyle = '#888'; ctx.beginPath(); ctx.moveTo(0, y0 + 12); ctx.lineTo(canvas.width, y0 + 12);
              ctx.stroke();
              ctx.fillStyle = '#4a6fa5'; ctx.fillRect(cx - 25, y0 - 12, 50, 24);
              const L = Math.min(data.rod * s, y0 - 10);
              ctx.strokeStyle = '#c0392b'; ctx.lineWidth = 5; ctx.beginPath(); ctx.moveTo(cx, y0 - 12);
              ctx.lineTo(cx + L * Math.sin(th), y0 - 12 - L * Math.cos(th)); ctx.stroke(); ctx.lineWidth = 1;
              ctx.fillStyle = '#222'; ctx.font = '13px sans-serif';
              ctx.fillText(`t = ${t.toFixed(2)} s   x = ${x.toFixed(3)} m   theta = ${th.toFixed(3)} rad`, 10, 18);
              state.i = k + 1;
            };
            state.timer = setInterval(state.draw, 40);
        """,
        "frames": "state.load();",
        "rod": "state.load();",
        "remove": "clearInterval(state.timer);",
    }


class BokehPaintShim(pn.reactive.ReactiveHTML):
    """Four redraw savings in BokehJS 3.9, applied once per page (a no-op where those internals are not found).

    Every renderer rewrote its position style sheet on every paint, unchanged text included, and each rewrite
    made the next CSS read recompute the page's styles; every visual read its ``--bk-*`` CSS value through
    ``getComputedStyle`` on every property of every paint (Bokeh issue 15286; a cache like this one is in
    Bokeh's PR 15205, after 3.9); and every axis and title read the plot's font size through
    ``getComputedStyle`` each time it measured its text (a fifth of a paint's script time, profiled).  Here a
    style sheet is written only when its text changes, and a visual's CSS values and a plot's font size are
    read once per synchronous paint (the cache is dropped at the next microtask, so a style change between
    paints is seen).

    And every glyph renderer has an empty element of its own placed over its glyphs' screen extent, which
    moves whenever its data does: each plot's paint after a change rewrote those sheets, so the next plot's
    first CSS read recomputed the styles again (six times in a linear-views redraw; profiled over 20
    changes, with the legends' own rebuilds: 10 ms of forced recalculation a change, 3 ms after).  Nothing
    on this page styles or reads those elements, so they are not displayed and not placed.
    """

    _template = '<div id="shim" style="display:none"></div>'
    _scripts = {"render": bokeh_internals.paint_shim_script()}


#: the text inputs that hold a row of numbers (wider boxes)
WIDE = {"q_matrix", "poles", "observer_poles"}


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


def _fmt(v, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return "inf" if math.isinf(v) else f"{v:.{digits}g}"


class Studio:
    """One browser session's page.

    Parameters
    ----------
    initial : invpend.studio.core.Settings
        The inputs the page opens with.
    """

    def __init__(self, initial: core.Settings, left_out=()):
        self.settings = self.initial = initial
        self.left_out = list(left_out)
        self._notes: dict[str, str] = {}  # what the errors say of the result drawn, by group
        self.linear_rev = self.nonlinear_rev = 0
        self.linear_ms = self.nonlinear_ms = 0.0
        self._t_event = self._t_start = None
        self._pending = False
        self.scenario = self._nl_scenario = None
        self.data = None
        self._build_widgets(initial)
        self._build_figures()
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
        from ..specs import scenarios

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
        """A scenario (or preset) file from the user's disk: its plant, controller and run fill the inputs."""
        import tomllib

        try:
            data = tomllib.loads(event.new.decode("utf-8"))
            if "parameters" in data:  # a preset file
                s = core.settings_from_preset_file(data, self.settings)
            else:
                s = core.settings_from_scenario(data, self.settings)
        except Exception as exc:  # a bad file is shown, never fatal
            self._show_error(core.StudioInputError("plant", f"cannot read {self.upload.filename!r}: {exc}"))
            return
        for f in dataclasses.fields(core.Settings):
            self.widgets[f.name].value = getattr(s, f.name)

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
    def _build_figures(self) -> None:
        def fig(title, x_label, y_label, group="linear", **kw):
            # explicit ranges, set by the server with the data (_fit): a DataRange1d is recomputed in the browser
            # on every paint and sends its new bounds back to the server, whose replies repainted every plot again
            kw.setdefault("x_range", Range1d(0, 1))
            f = figure(
                title=title,
                height=kw.pop("height", 230),
                width=kw.pop("width", 420),
                x_axis_label=x_label,
                y_axis_label=y_label,
                y_range=Range1d(0, 1),
                tools="pan,wheel_zoom,box_zoom,reset,save",
                toolbar_location="right",
                tags=[f"studio-{group}"],  # the browser test times each group's repaint
                **kw,
            )
            f.title.text_font_size = "11pt"
            return f

        self.src = {k: ColumnDataSource({"t": [], "theta": [], "x": []}) for k in ("step", "impulse", "lin")}
        self.src["nl"] = ColumnDataSource({"t": [], "theta": [], "x": [], "u": [], "r": []})
        self._design_key = None
        self.fig_step = fig("linear: unit step in the cart reference r", "t [s]", "theta [rad], x [m]")
        self.fig_imp = fig(
            "linear: unit impulse at the plant input (1 N s)",
            "t [s]",
            "theta [rad], x [m]",
            x_range=self.fig_step.x_range,
        )
        for f, k in ((self.fig_step, "step"), (self.fig_imp, "impulse")):
            _glyph(f, "line", "t", "theta", self.src[k], "theta", color=PALETTE["theta"], line_width=2)
            _glyph(f, "line", "t", "x", self.src[k], "x", color=PALETTE["x"], line_width=2)
            f.legend.location = "top_right"
        self.fig_nl = fig(
            "nonlinear closed loop (solid) and linear (dashed)", "t [s]", "theta [rad], x [m]", "nonlinear", width=560
        )
        for name in ("theta", "x"):
            _glyph(self.fig_nl, "line", "t", name, self.src["nl"], name, color=PALETTE[name], line_width=2)
            self.fig_nl.line("t", name, source=self.src["lin"], color=PALETTE[name], line_dash="dashed")
        _glyph(self.fig_nl, "line", "t", "r", self.src["nl"], "x reference", color="#777", line_dash="dotted")
        self.fig_u = fig(
            "controller output u [N] (nonlinear run)",
            "t [s]",
            "u [N]",
            "nonlinear",
            width=560,
            height=170,
            x_range=self.fig_nl.x_range,
        )
        self.fig_u.line("t", "u", source=self.src["nl"], color=PALETTE["u"], line_width=2)
        self.src_pz = {k: ColumnDataSource({"re": [], "im": []}) for k in ("open", "closed", "zeros", "circle")}
        self.fig_pz = fig("pole-zero map (s-plane)", "Re", "Im", width=420, height=300)
        self.fig_pz.line("re", "im", source=self.src_pz["circle"], color="#bbb", line_dash="dashed")
        pz = self.src_pz
        _glyph(self.fig_pz, "scatter", "re", "im", pz["open"], "plant", marker="x", size=10, color="#999")
        _glyph(
            self.fig_pz,
            "scatter",
            "re",
            "im",
            pz["closed"],
            "closed loop",
            marker="x",
            size=12,
            color="#d62728",
            line_width=2,
        )
        self._zeros_entry = _glyph(
            self.fig_pz,
            "scatter",
            "re",
            "im",
            pz["zeros"],
            "zeros of L",
            marker="circle",
            size=9,
            fill_color=None,
            color="#1f77b4",
        )
        self.fig_pz.legend.location = "top_left"
        self.src_rl = ColumnDataSource({"xs": [], "ys": []})
        self.src_rl_k1 = ColumnDataSource({"re": [], "im": []})
        self.fig_rl = fig(_locus_title(None), "Re", "Im", width=420, height=300)
        self.fig_rl.multi_line("xs", "ys", source=self.src_rl, color="#555")
        self.fig_rl.scatter("re", "im", source=self.src_rl_k1, marker="square", size=8, color="#d62728")
        self.src_bode = ColumnDataSource({"w": [], "mag": [], "phase": []})
        self.fig_mag = fig(
            "Bode of L(s), loop broken at the plant input",
            "omega [rad/s]",
            "|L| [dB]",
            x_axis_type="log",
            height=200,
            x_range=Range1d(core.OMEGA[0], core.OMEGA[-1]),
        )
        self.fig_mag.line("w", "mag", source=self.src_bode, line_width=2)
        self.fig_phase = fig(
            PHASE_TITLE, "omega [rad/s]", "phase [deg]", x_axis_type="log", height=200, x_range=self.fig_mag.x_range
        )
        self.fig_phase.line("w", "phase", source=self.src_bode, line_width=2)
        self.src_nyq = ColumnDataSource({"re": [], "im": [], "im_m": []})
        self.fig_nyq = fig("Nyquist of L(s) (-1 marked)", "Re", "Im", width=420, height=300)
        self.fig_nyq.line("re", "im", source=self.src_nyq, line_width=2)
        self.fig_nyq.line("re", "im_m", source=self.src_nyq, line_dash="dashed")
        self.fig_nyq.scatter([-1], [0], marker="cross", size=14, color="#d62728")
        self.animation = CartPoleAnimation(width=570, height=220)
        # Panel HTML panes (a Bokeh Div re-lays out the whole page in the browser on each text change: twice
        # the client time, measured); few of them, each set only when its text changed (~10 ms of server
        # work per pane update under load)
        self.plant_info = pn.pane.HTML("", width=330)
        self.design_info = pn.pane.HTML("", width=840)  # K, poles, margins, verdicts and step metrics
        self.nl_info = pn.pane.HTML("", width=560)
        # the redraw counts of the linear views and of the run, each with the server's time from the input event
        # to its redraw [ms], for the browser test (each pane goes out with the redraw it counts)
        self.marker_lin = pn.pane.HTML(_marker_html("linear", 0, 0.0), width=5, margin=0)
        self.marker_nl = pn.pane.HTML(_marker_html("nonlinear", 0, 0.0), width=5, margin=0)
        self.shim = BokehPaintShim(width=0, height=0, margin=0)
        self.downloads = pn.Row(
            pn.widgets.FileDownload(callback=self._toml, filename="studio.toml", label="scenario TOML", width=130),
            pn.widgets.FileDownload(callback=self._header, filename="gains.h", label="C header", width=110),
            pn.widgets.FileDownload(callback=self._json, filename="gains.json", label="JSON", width=90),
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
            self.plant_info,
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
            self.fig_nl,
            self.fig_u,
            self.animation,
            self.nl_info,
        )
        linear = pn.Column(
            "### Design",
            self.design_info,
            pn.Row(self.fig_step, self.fig_imp),
            pn.Row(self.fig_pz, self.fig_rl),
            pn.Row(pn.Column(self.fig_mag, self.fig_phase), self.fig_nyq),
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
            pn.Column(plant, ctrl, width=340), linear, nonlinear, flex_wrap="wrap", align_items="flex-start"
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
                _set_text(self.marker_lin, _marker_html("linear", self.linear_rev, self.linear_ms))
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
        _set_text(self.marker_nl, _marker_html("nonlinear", self.nonlinear_rev, self.nonlinear_ms))

    def _show_error(self, exc: Exception, shown: str = "the last good result") -> None:
        """Say what is wrong next to its group of inputs, and which result the plots show instead ("" : this one)."""
        if isinstance(exc, core.StudioInputError):
            field, text = exc.field, str(exc)
        else:
            log.error("studio: %s", traceback.format_exc())
            field, text = "controller", f"internal error ({type(exc).__name__}): {exc}"
        _set_text(self.errors[field], _error_html(field, text + (f" (showing {shown})" if shown else "")))

    def _clear_errors(self) -> None:
        """Leave only what is said of the result drawn (an unstable design; the defaults shown instead)."""
        for f, pane in self.errors.items():
            _set_text(pane, _error_html(f, self._notes.get(f, "")))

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
        self._draw_plant(plant)
        self._draw_linear(views, plant)
        self.linear_rev += 1
        self.linear_ms = 1e3 * (time.perf_counter() - t0)

    def _update_nonlinear_safe(self) -> None:
        try:
            t0 = self._t_start
            nl = core.nonlinear_view(self.scenario)
            self._draw_nonlinear(nl)
            self.nonlinear_rev += 1
            self.nonlinear_ms = 1e3 * (time.perf_counter() - t0)
        except Exception as exc:
            self._show_error(
                exc
                if isinstance(exc, core.StudioInputError)
                else core.StudioInputError("nonlinear", f"{type(exc).__name__}: {exc}")
            )

    def _draw_plant(self, p: core.PlantView) -> None:
        ctrb = "controllable" if p.controllability_rank == p.n_states else "NOT controllable"
        _set_text(
            self.plant_info,
            (
                f"<div id='studio-plant'>open-loop poles: {', '.join(core._fmt_c(z) for z in p.poles)} "
                f"({p.stability})<br>controllability rank {p.controllability_rank} of {p.n_states}: {ctrb}</div>"
            ),
        )

    def _draw_linear(self, v: core.LinearViews, plant: core.PlantView) -> None:
        d = v.design
        rows = []
        if "K" in d:
            rows.append(
                "K = [" + ", ".join(f"{k:.6g}" for k in d["K"]) + "]  (u = -K z, z = [theta, theta_dot, x, x_dot])"
            )
        if "Q" in d:
            rows.append("Q diag = [" + ", ".join(f"{d['Q'][i][i]:.4g}" for i in range(4)) + f"], R = {d['R']:.4g}")
        if "L" in d:
            rows.append("observer L = " + json.dumps(np.round(np.asarray(d["L"]), 5).tolist()))
        key = "closed_loop_poles" if "closed_loop_poles" in d else "closed_loop_poles_z"
        rows.append(
            ("closed-loop poles: " if key == "closed_loop_poles" else "closed-loop poles (z): ")
            + ", ".join(core._fmt_c(complex(*p)) for p in d[key])
        )
        rows.append(v.margins.text())
        if v.discrete_note:
            rows.append(v.discrete_note)
        payload = html.escape(json.dumps(d | {"margins": v.margins.as_dict()}), quote=True)
        vv = "".join(
            f"<li><b>{html.escape(k)}</b>: <span class='verdict'>{html.escape(t)}</span></li>"
            for k, t in v.verdicts.items()
        )
        vjson = html.escape(json.dumps(v.verdicts), quote=True)
        _set_text(
            self.design_info,
            f"<div id='studio-design' data-json=\"{payload}\">" + "<br>".join(html.escape(r) for r in rows) + "</div>"
            f"<div id='studio-verdicts' data-json=\"{vjson}\"><ul style='margin:0'>{vv}</ul></div>"
            + _metrics_table(v.step, v.impulse),
        )
        for key, r, f in (("step", v.step, self.fig_step), ("impulse", v.impulse, self.fig_imp)):
            sig = r.signals
            _send(self.src[key], t=r.t, theta=sig["theta"], x=sig["x"])
            _fit(f.y_range, sig["theta"], sig["x"])
        _fit(self.fig_step.x_range, v.step.t, pad=0)  # the impulse's time axis is the same range
        ctrl = core.linear_controller(self.scenario)
        reads_r = ctrl.Dc[-1] != 0 or ctrl.Bc[:, -1].any()
        title = (
            "linear: unit step in the cart reference r" if reads_r else "linear: step in r (not read by this design)"
        )
        if self.fig_step.title.text != title:
            self.fig_step.title.text = title
        unit = INPUT_UNITS[self.scenario.loop.input]
        title = f"linear: unit impulse at the plant input (1 {unit} s)"
        if self.fig_imp.title.text != title:
            self.fig_imp.title.text = title
        cl = v.closed_loop_poles
        Ts = self.scenario.loop.sample_time
        # one plane per map: a sampled loop's plant poles as z = exp(p Ts), with the unit circle
        open_poles = plant.poles if Ts is None else np.exp(plant.poles * Ts)
        _send(self.src_pz["open"], re=open_poles.real, im=open_poles.imag)
        circle = np.exp(1j * np.linspace(0, 2 * np.pi, 181)) if Ts is not None else np.zeros(0)
        _send(self.src_pz["circle"], re=circle.real, im=circle.imag)
        title = "pole-zero map (s-plane)" if Ts is None else f"pole-zero map (z-plane, Ts = {Ts:g} s)"
        if self.fig_pz.title.text != title:
            self.fig_pz.title.text = title
        _send(self.src_pz["closed"], re=cl.real, im=cl.imag)
        _send(self.src_pz["zeros"], re=v.loop_zeros.real, im=v.loop_zeros.imag)
        self._zeros_entry.visible = bool(v.loop_zeros.size)  # Bokeh sends it only when it flips
        shown = [open_poles, circle, cl, v.loop_zeros]
        _fit(self.fig_pz.x_range, *(z.real for z in shown))
        _fit(self.fig_pz.y_range, *(z.imag for z in shown))
        title = _locus_title(Ts)
        if self.fig_rl.title.text != title:
            self.fig_rl.title.text = title
        if v.locus is not None:
            gains, loci = v.locus
            self.src_rl.data = {
                "xs": [loci[:, j].real for j in range(loci.shape[1])],
                "ys": [loci[:, j].imag for j in range(loci.shape[1])],
            }
            _send(self.src_rl_k1, re=cl.real, im=cl.imag)
            _fit(self.fig_rl.x_range, loci.real, cl.real)
            _fit(self.fig_rl.y_range, loci.imag, cl.imag)
        elif self.src_rl.data["xs"]:
            self.src_rl.data = {"xs": [], "ys": []}
            _send(self.src_rl_k1, re=np.zeros(0), im=np.zeros(0))
        if v.bode is not None:
            w, mag, ph = v.bode
            db, deg = 20 * np.log10(np.maximum(mag, 1e-300)), np.degrees(ph)
            _send(self.src_bode, w=w, mag=db, phase=deg)
            _fit(self.fig_mag.x_range, w, pad=0, log=True)  # the phase plot's frequency axis is the same range
            _fit(self.fig_mag.y_range, db)
            _fit(self.fig_phase.y_range, deg)
            H = mag * np.exp(1j * ph)
            clip = np.abs(H) < 50  # keep the plot readable near -1
            re, im = np.where(clip, H.real, np.nan), np.where(clip, H.imag, np.nan)
            _send(self.src_nyq, re=re, im=im, im_m=-im)
            _fit(self.fig_nyq.x_range, re, [-1.0])  # the -1 marker is always in view
            _fit(self.fig_nyq.y_range, im, -im, [0.0])
        else:
            e = np.zeros(0)
            _send(self.src_bode, w=e, mag=e, phase=e)
            _send(self.src_nyq, re=e, im=e, im_m=e)

    def _draw_nonlinear(self, nl: core.NonlinearView) -> None:
        tr, lin = nl.run.trajectory, nl.run.linear
        unit = INPUT_UNITS[tr.loop.input]
        if self.fig_u.yaxis.axis_label != f"u [{unit}]":
            self.fig_u.yaxis.axis_label = f"u [{unit}]"
            self.fig_u.title.text = f"controller output u [{unit}] (nonlinear run)"
        from ..sim.loop import loop_inputs

        ref = loop_inputs(tr.loop, tr.t)[0] if tr.t.size else np.zeros(0)
        t, cols = _display(tr.t, {"theta": tr.column("theta"), "x": tr.column("x"), "u": tr.u, "r": ref})
        _send(self.src["nl"], t=t, **cols)
        _fit(self.fig_u.y_range, cols["u"])
        shown, times = [cols["theta"], cols["x"], cols["r"]], [t]
        if lin is not None:
            t, cols = _display(lin.t, {"theta": lin.column("theta"), "x": lin.column("x")})
            _send(self.src["lin"], t=t, **cols)
            shown += [cols["theta"], cols["x"]]
            times.append(t)
        else:
            _send(self.src["lin"], t=np.zeros(0), theta=np.zeros(0), x=np.zeros(0))
        _fit(self.fig_nl.y_range, *shown)
        _fit(self.fig_nl.x_range, *times, pad=0)  # the u plot's time axis is the same range
        step = max(1, int(round(0.04 / (tr.t[1] - tr.t[0])))) if tr.t.size > 1 else 1
        idx = np.arange(0, tr.t.size, step)
        self.animation.rod = 2 * tr.loop.params.l
        frames = np.column_stack([tr.t[idx], tr.column("x")[idx], tr.column("theta")[idx]])
        # the browser's JSON.parse refuses NaN/Infinity (a diverged sampled run's last row): finite rows only
        frames = frames[np.isfinite(frames).all(axis=1)]
        self.animation.frames = json.dumps(frames.tolist(), allow_nan=False)
        fs = nl.summary["final_state"]
        event = "completed" if tr.event is None else f"{tr.event} at t = {tr.event_time:.3f} s"
        extra = {k: nl.summary[k] for k in ("solver", "swing_up") if k in nl.summary}
        payload = {"final_state": fs, "event": tr.event, "max_abs_u": tr.max_abs_u, **extra}
        unit = nl.summary.get("input_unit", "N")
        rows = [
            f"run {event}; final state "
            + ", ".join(f"{k} = {v:.5g} {UNITS[k]}" for k, v in fs.items())
            + f"; max |u| = {tr.max_abs_u:.4g} {unit}, max |x| = {nl.summary['max_abs_x']:.4g} m"
        ]
        from ..sim.runner import solver_lines, swing_up_lines

        if "solver" in extra:
            rows += solver_lines(extra["solver"])
        if "swing_up" in extra:
            rows += swing_up_lines(extra["swing_up"], tr.loop.controller.kind)
        if nl.run.linear is None and not extra.get("swing_up"):
            rows.append("(no linear run dashed: the MPC runs once, on the nonlinear plant)")
        if self.left_out:
            rows.append("not on this page, from the scenario it opened: " + "; ".join(self.left_out))
        self.nl_info.object = (
            f"<div id='studio-nonlinear' data-json=\"{html.escape(json.dumps(payload), quote=True)}\">"
            + "<br>".join(html.escape(r) for r in rows)
            + "</div>"
        )

    # ------------------------------------------------------------------ downloads
    def _toml(self):
        return io.StringIO(core.to_toml(self.data))

    def _header(self):
        return io.StringIO(core.gains_text(self.scenario, "c"))

    def _json(self):
        return io.StringIO(core.gains_text(self.scenario, "json"))


#: the phase axis says its convention: python-control's bode_plot and MATLAB's bode
PHASE_TITLE = "phase, unwrapped from within 180 deg of -180 at low omega (as python-control, MATLAB)"


def _locus_title(Ts) -> str:
    z = "s" if Ts is None else "z"
    return f"root locus of 1 + k L({z}) (k = 1 marked)"


#: at most this many points of a nonlinear run go to the browser (a 20-s run at 1 ms has 20001)
MAX_DISPLAY_POINTS = 1500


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


def _glyph(f, kind: str, x: str, y: str, source: ColumnDataSource, label: str, **style) -> LegendItem:
    """``f.line`` or ``f.scatter`` (``kind``) of ``source``'s ``x`` and ``y``, with a legend entry ``label`` drawn
    from a glyph of the same style on a constant source of its own; returns the entry (to hide it while its
    glyph has nothing to draw: its swatch does not say so).

    BokehJS 3.9 rebuilds a legend's items (new canvases and elements, then a forced style and layout pass in the
    next plot's paint) on every change of a data source that its items' renderers draw; a legend whose renderers'
    sources never change is built once (and again only when an entry is shown or hidden).
    """
    getattr(f, kind)(x, y, source=source, **style)
    # one point, not drawn (NaN): BokehJS draws no legend swatch for a glyph of no points
    keyed = getattr(f, kind)(x, y, source=ColumnDataSource({x: [np.nan], y: [np.nan]}), legend_label=label, **style)
    return next(item for item in f.legend.items if keyed in item.renderers)


def _display(t: np.ndarray, cols: dict) -> tuple[np.ndarray, dict]:
    """A run decimated for display (every k-th sample, the last kept): the plot's pixels, not the file's rows."""
    k = max(1, -(-t.size // MAX_DISPLAY_POINTS))
    if k == 1:
        return t, cols
    idx = np.unique(np.concatenate([np.arange(0, t.size, k), [t.size - 1]]))
    return t[idx], {n: c[idx] for n, c in cols.items()}


def _same(a, b) -> bool:
    return isinstance(a, np.ndarray) and a.shape == np.shape(b) and np.array_equal(a, b, equal_nan=True)


def _send(src: ColumnDataSource, **cols) -> None:
    """Update ``src`` in place, sending only the columns that changed (the time axis mostly stays);
    all columns at once when the length changes."""
    cols = {k: np.ascontiguousarray(v, dtype=float) for k, v in cols.items()}
    n = {c.size for c in cols.values()}
    if len(n) != 1 or any(np.shape(v) != next(iter(cols.values())).shape for v in src.data.values()):
        src.data = cols
        return
    changed = {k: v for k, v in cols.items() if not _same(src.data.get(k), v)}
    if changed:
        src.data.update(changed)


def _fit(rng: Range1d, *cols, pad: float = 0.05, log: bool = False) -> None:
    """Set ``rng`` (and its reset view) to the finite span of ``cols``, widened by ``pad`` of the span on each
    side (of its log10 on a log axis) as Bokeh's DataRange1d does; left as it is when no value is finite.
    A range the user has panned or zoomed stays where it is (only its reset view follows the data), as a
    DataRange1d stops following the data once the user moved it.

    The server sets the ranges with the data, in the same message: a DataRange1d is worked out in the browser on
    each paint and sends its new bounds back to the server, whose replies made every plot paint a second time.
    """
    v = np.concatenate([np.ravel(np.asarray(c, dtype=float)) for c in cols])
    v = v[np.isfinite(v)]
    if log:
        v = np.log10(v[v > 0])
    if not v.size:
        return
    lo, hi = float(v.min()), float(v.max())
    d = (hi - lo) * pad
    if hi - lo <= 1e-12 * max(1.0, abs(lo), abs(hi)):  # one value: a span around it
        d = 0.5 if log else max(0.1 * abs(lo), 1.0)
    lo, hi = lo - d, hi + d
    if log:
        lo, hi = 10.0**lo, 10.0**hi
    # moved by the user: the last fit is the reset view (none before the first fit)
    moved = rng.reset_start is not None and (rng.start, rng.end) != (rng.reset_start, rng.reset_end)
    if (rng.reset_start, rng.reset_end) != (lo, hi):
        rng.update(reset_start=lo, reset_end=hi)
    if not moved and (rng.start, rng.end) != (lo, hi):
        rng.update(start=lo, end=hi)


def _set_text(pane: pn.pane.HTML, text: str) -> None:
    if pane.object != text:
        pane.object = text


def _marker_html(stage: str, rev: int, ms: float) -> str:
    return f'<span id="studio-rev-{stage}" data-rev="{rev}" data-ms="{ms:.1f}"></span>'


def _error_html(field: str, text: str) -> str:
    return f'<div id="error-{field}" style="color:#b00020;font-weight:bold;max-width:330px">{html.escape(text)}</div>'


#: the step_info table's look: room between the columns, numbers right-aligned under a ruled header
METRICS_STYLE = (
    "<style>#studio-metrics{font-size:9.5pt;border-collapse:collapse;margin-top:8px}"
    "#studio-metrics th,#studio-metrics td{padding:3px 10px;text-align:right;white-space:nowrap}"
    "#studio-metrics th{border-bottom:1px solid #999;font-weight:600}"
    "#studio-metrics td:nth-child(-n+2),#studio-metrics th:nth-child(-n+2){text-align:left}"
    "#studio-metrics tr:nth-child(even) td{background:#f4f6f8}</style>"
)


def _metrics_table(step, impulse) -> str:
    rows = []
    for r in (step, impulse):
        for name, m in r.metrics().items():
            if name == "u":
                continue
            rows.append(
                f"<tr><td>{r.kind}</td><td>{name} [{UNITS.get(name, '')}]</td><td>{_fmt(m.rise_time)}</td>"
                f"<td>{_fmt(m.settling_time)}</td><td>{_fmt(m.overshoot)}</td><td>{_fmt(m.peak)}</td>"
                f"<td>{_fmt(m.peak_time)}</td><td>{_fmt(m.steady_state)}</td></tr>"
            )
    head = (
        "<tr><th></th><th>signal</th><th>rise [s]</th><th>settling 2% [s]</th><th>overshoot [%]</th>"
        "<th>peak</th><th>peak time [s]</th><th>final</th></tr>"
    )
    return f"{METRICS_STYLE}<table id='studio-metrics'>{head}{''.join(rows)}</table>"


def page(initial: core.Settings, left_out=()):
    """A new page for one browser session.

    Parameters
    ----------
    initial : invpend.studio.core.Settings
        The inputs the page opens with.
    left_out : list of str
        What of the scenario it was opened with the page leaves out, and why (said next to the run).

    Returns
    -------
    panel.viewable.Viewable
        The page's layout.
    """
    studio = Studio(initial, left_out)
    studio.sync_url()
    studio.update(split=False)
    return studio.layout
