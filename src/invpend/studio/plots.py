"""The studio's plots: the Bokeh figures and panes of the page, and how the views of :mod:`invpend.studio.core`
are drawn into them (no widget, no callback: those are :mod:`invpend.studio.app`'s).

Each figure's ranges are set by the server with its data (:func:`_fit`), each source updated with the
columns that changed (:func:`_send`), each pane's text only when it changed (:func:`set_text`).
"""

from __future__ import annotations

import html
import json
import math

import numpy as np
import panel as pn
import param
from bokeh.models import ColumnDataSource, LegendItem, Range1d
from bokeh.plotting import figure

from .._compat import bokeh_internals
from ..app.runner import solver_lines, swing_up_lines
from ..conventions import UNITS
from ..sim.loop import loop_inputs
from . import core
from . import requirements as rq

PALETTE = {"theta": "#1f77b4", "x": "#d62728", "u": "#2ca02c"}
#: the unit of the controller's output u for each plant input
INPUT_UNITS = {"force": "N", "acceleration": "m/s^2", "voltage": "V"}

#: the phase axis says its convention: python-control's bode_plot (and MATLAB's bode), on the title and the axis
PHASE_TITLE = "phase, unwrapped from -180 +-180 deg at low omega"


def _locus_title(Ts) -> str:
    z = "s" if Ts is None else "z"
    return f"root locus of 1 + k L({z}) (k = 1 marked)"


#: at most this many points of a nonlinear run go to the browser (a 20-s run at 1 ms has 20001)
MAX_DISPLAY_POINTS = 1500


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


def _fmt(v, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return "inf" if math.isinf(v) else f"{v:.{digits}g}"


def _figure(title, x_label, y_label, group="linear", **kw):
    """A Bokeh figure of the page, with explicit ranges (set by the server with the data, :func:`_fit`)."""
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


class Plots:
    """The page's figures, their data sources and the text panes that go with them, and how each is drawn."""

    def __init__(self):
        self._time_figures()
        self._map_figures()
        self._frequency_figures()
        self.animation = CartPoleAnimation(width=570, height=220)
        # Panel HTML panes (a Bokeh Div re-lays out the whole page in the browser on each text change: twice
        # the client time, measured); few of them, each set only when its text changed (~10 ms of server
        # work per pane update under load)
        self.plant_info = pn.pane.HTML("", width=330)
        self.design_info = pn.pane.HTML("", width=840)  # K, poles, margins, verdicts and step metrics
        self.nl_info = pn.pane.HTML("", width=560)
        self.req_status = pn.pane.HTML("", width=330)  # each requirement's value, bound and verdict

    def _time_figures(self) -> None:
        self.src = {k: ColumnDataSource({"t": [], "theta": [], "x": []}) for k in ("step", "impulse", "lin")}
        self.src["nl"] = ColumnDataSource({"t": [], "theta": [], "x": [], "u": [], "r": []})
        self.fig_step = _figure("linear: unit step in the cart reference r", "t [s]", "theta [rad], x [m]")
        self.fig_imp = _figure(
            "linear: unit impulse at the plant input (1 N s)",
            "t [s]",
            "theta [rad], x [m]",
            x_range=self.fig_step.x_range,
        )
        for f, k in ((self.fig_step, "step"), (self.fig_imp, "impulse")):
            _glyph(f, "line", "t", "theta", self.src[k], "theta", color=PALETTE["theta"], line_width=2)
            _glyph(f, "line", "t", "x", self.src[k], "x", color=PALETTE["x"], line_width=2)
            f.legend.location = "top_right"
        self.fig_nl = _figure(
            "nonlinear closed loop (solid) and linear (dashed)", "t [s]", "theta [rad], x [m]", "nonlinear", width=560
        )
        self.src_req = {k: ColumnDataSource(dict.fromkeys(QUAD_COLUMNS, [])) for k in ("nl", "u")}
        _regions(self.fig_nl, self.src_req["nl"])
        for name in ("theta", "x"):
            _glyph(self.fig_nl, "line", "t", name, self.src["nl"], name, color=PALETTE[name], line_width=2)
            self.fig_nl.line("t", name, source=self.src["lin"], color=PALETTE[name], line_dash="dashed")
        _glyph(self.fig_nl, "line", "t", "r", self.src["nl"], "x reference", color="#777", line_dash="dotted")
        self.fig_u = _figure(
            "controller output u [N] (nonlinear run)",
            "t [s]",
            "u [N]",
            "nonlinear",
            width=560,
            height=170,
            x_range=self.fig_nl.x_range,
        )
        _regions(self.fig_u, self.src_req["u"])
        self.fig_u.line("t", "u", source=self.src["nl"], color=PALETTE["u"], line_width=2)

    def _map_figures(self) -> None:
        self.src_pz = {k: ColumnDataSource({"re": [], "im": []}) for k in ("open", "closed", "zeros", "circle")}
        self.fig_pz = _figure("pole-zero map (s-plane)", "Re", "Im", width=420, height=300)
        self.src_req_pz = ColumnDataSource({"xs": [], "ys": [], "color": [], "name": []})
        self.fig_pz.patches(
            "xs", "ys", source=self.src_req_pz, fill_color="color", fill_alpha=REGION_ALPHA, line_color="color",
            line_alpha=0.6, tags=["studio-requirement"],
        )  # fmt: skip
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
        self.fig_rl = _figure(_locus_title(None), "Re", "Im", width=420, height=300)
        self.fig_rl.multi_line("xs", "ys", source=self.src_rl, color="#555")
        self.fig_rl.scatter("re", "im", source=self.src_rl_k1, marker="square", size=8, color="#d62728")

    def _frequency_figures(self) -> None:
        self.src_bode = ColumnDataSource({"w": [], "mag": [], "phase": []})
        self.fig_mag = _figure(
            "Bode of L(s), loop broken at the plant input",
            "omega [rad/s]",
            "|L| [dB]",
            x_axis_type="log",
            height=200,
            x_range=Range1d(core.OMEGA[0], core.OMEGA[-1]),
        )
        self.fig_mag.line("w", "mag", source=self.src_bode, line_width=2)
        self.fig_phase = _figure(
            PHASE_TITLE,
            "omega [rad/s]",
            "phase [deg] (python-control)",
            x_axis_type="log",
            height=200,
            x_range=self.fig_mag.x_range,
        )
        self.fig_phase.title.text_font_size = "9pt"  # the convention in full, in the plot's width
        self.fig_phase.line("w", "phase", source=self.src_bode, line_width=2)
        self.src_nyq = ColumnDataSource({"re": [], "im": [], "im_m": []})
        self.fig_nyq = _figure("Nyquist of L(s) (-1 marked)", "Re", "Im", width=420, height=300)
        self.fig_nyq.line("re", "im", source=self.src_nyq, line_width=2)
        self.fig_nyq.line("re", "im_m", source=self.src_nyq, line_dash="dashed")
        self.fig_nyq.scatter([-1], [0], marker="cross", size=14, color="#d62728")

    def draw_plant(self, p: core.PlantView) -> None:
        """The plant's open-loop poles and controllability, under the plant's inputs.

        Parameters
        ----------
        p : invpend.studio.core.PlantView
            The plant's view.
        """
        ctrb = "controllable" if p.controllability_rank == p.n_states else "NOT controllable"
        set_text(
            self.plant_info,
            (
                f"<div id='studio-plant'>open-loop poles: {', '.join(core._fmt_c(z) for z in p.poles)} "
                f"({p.stability})<br>controllability rank {p.controllability_rank} of {p.n_states}: {ctrb}</div>"
            ),
        )

    def draw_linear(self, v: core.LinearViews, plant: core.PlantView, scenario) -> None:
        """The design's text (K, poles, margins, verdicts, metrics) and its linear plots.

        Parameters
        ----------
        v : invpend.studio.core.LinearViews
            The linear views.
        plant : invpend.studio.core.PlantView
            The plant's view (its poles on the pole-zero map).
        scenario : invpend.app.scenarios.Scenario
            The page's scenario (its input, sample time and controller).
        """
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
        set_text(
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
        ctrl = core.linear_controller(scenario)
        reads_r = ctrl.Dc[-1] != 0 or ctrl.Bc[:, -1].any()
        title = (
            "linear: unit step in the cart reference r" if reads_r else "linear: step in r (not read by this design)"
        )
        if self.fig_step.title.text != title:
            self.fig_step.title.text = title
        unit = INPUT_UNITS[scenario.loop.input]
        title = f"linear: unit impulse at the plant input (1 {unit} s)"
        if self.fig_imp.title.text != title:
            self.fig_imp.title.text = title
        self._draw_maps(v, plant, scenario.loop.sample_time)
        self._draw_frequency(v)

    def _draw_maps(self, v: core.LinearViews, plant: core.PlantView, Ts) -> None:
        """The pole-zero map and the root locus, in s, or in z for a sampled loop (``Ts`` [s])."""
        cl = v.closed_loop_poles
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

    def _draw_frequency(self, v: core.LinearViews) -> None:
        """Bode (magnitude and phase) and Nyquist of the loop gain."""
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

    def draw_requirements(self, sheet, scenario, status) -> None:
        """The sheet's forbidden regions on the run's plots and the pole map, and each requirement's status.

        Parameters
        ----------
        sheet : invpend.studio.requirements.Sheet
            The requirement sheet.
        scenario : invpend.app.scenarios.Scenario
            The page's scenario (drawn by :meth:`draw_nonlinear` and :meth:`draw_linear` before).
        status : invpend.studio.requirements.Status or None
            The verdicts (None: no requirement given).
        """

        nl, lin = self.src["nl"].data, self.src["lin"].data
        regions = rq.time_regions(sheet, scenario, np.asarray(nl["t"], float), np.asarray(nl["x"], float))
        shown = {"nl": [nl["theta"], nl["x"], nl["r"], lin["theta"], lin["x"]], "u": [nl["u"]]}
        for key, fig in (("nl", self.fig_nl), ("u", self.fig_u)):
            rows = regions[key]
            levels = [v for r in rows for v in r[2:4] if math.isfinite(v)]
            _fit(fig.y_range, *shown[key], levels)  # the regions' edges in view
            lo, hi = fig.y_range.reset_start or 0.0, fig.y_range.reset_end or 1.0
            far = 10.0 * max(hi - lo, 1e-9)
            cols = {c: [r[i] for r in rows] for i, c in enumerate(QUAD_COLUMNS[:5])}
            cols["bottom"] = [max(v, lo - far) for v in cols["bottom"]]
            cols["top"] = [min(v, hi + far) for v in cols["top"]]
            cols["color"] = [PALETTE[sig] for sig in cols["signal"]]
            if dict(self.src_req[key].data) != cols:
                self.src_req[key].data = cols
        polys = []
        if scenario.loop.sample_time is None:  # the s-plane's regions (a sampled loop's map is in z)
            pz = self.src_pz
            re = [pz[k].data["re"] for k in ("open", "closed", "zeros")]
            bounds = [-rq.SETTLING_SIGMA_TS / sheet.req_settling_time] if sheet.req_settling_time else []
            _fit(self.fig_pz.x_range, *re, bounds)
            ends = [self.fig_pz.x_range.reset_start, self.fig_pz.x_range.reset_end, self.fig_pz.y_range.reset_start,
                    self.fig_pz.y_range.reset_end]  # fmt: skip
            polys = rq.pole_regions(sheet, 10.0 * max(abs(v) for v in ends if v is not None))
        cols = {"xs": [p[0] for p in polys], "ys": [p[1] for p in polys], "name": [p[2] for p in polys]}
        cols["color"] = [POLE_REGION_COLORS[n] for n in cols["name"]]
        if dict(self.src_req_pz.data) != cols:
            self.src_req_pz.data = cols
        set_text(self.req_status, _status_html(status))

    def draw_nonlinear(self, nl: core.NonlinearView, left_out=()) -> None:
        """The nonlinear run's plots, animation and summary, and what the page left out of its scenario.

        Parameters
        ----------
        nl : invpend.studio.core.NonlinearView
            The run.
        left_out : list of str
            What of the scenario the page opened with it leaves out, and why.
        """
        tr, lin = nl.run.trajectory, nl.run.linear
        unit = INPUT_UNITS[tr.loop.input]
        if self.fig_u.yaxis.axis_label != f"u [{unit}]":
            self.fig_u.yaxis.axis_label = f"u [{unit}]"
            self.fig_u.title.text = f"controller output u [{unit}] (nonlinear run)"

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

        if "solver" in extra:
            rows += solver_lines(extra["solver"])
        if "swing_up" in extra:
            rows += swing_up_lines(extra["swing_up"], tr.loop.controller.kind)
        if nl.run.linear is None and not extra.get("swing_up"):
            rows.append("(no linear run dashed: the MPC runs once, on the nonlinear plant)")
        if left_out:
            rows.append("not on this page, from the scenario it opened: " + "; ".join(left_out))
        self.nl_info.object = (
            f"<div id='studio-nonlinear' data-json=\"{html.escape(json.dumps(payload), quote=True)}\">"
            + "<br>".join(html.escape(r) for r in rows)
            + "</div>"
        )


#: a forbidden region's columns: its rectangle, the signal it bounds and that signal's colour
QUAD_COLUMNS = ("left", "right", "bottom", "top", "signal", "color")
REGION_ALPHA = 0.14
#: the pole map's regions' colours: damping and settling
POLE_REGION_COLORS = {"damping": "#e6a700", "settling": "#8e44ad"}


def _regions(f, source: ColumnDataSource) -> None:
    """The shaded forbidden regions of the requirements (drawn under the signals)."""
    f.quad(
        left="left", right="right", bottom="bottom", top="top", source=source, fill_color="color",
        fill_alpha=REGION_ALPHA, line_color="color", line_alpha=0.5, line_dash="dashed", tags=["studio-requirement"],
    )  # fmt: skip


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


def set_text(pane: pn.pane.HTML, text: str) -> None:
    """Set ``pane``'s HTML to ``text`` only when it changed (each update is a message to the browser).

    Parameters
    ----------
    pane : panel.pane.HTML
        The pane.
    text : str
        Its new HTML.
    """
    if pane.object != text:
        pane.object = text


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


def _status_html(status) -> str:
    """Each requirement's worst-case value beside its bound, met or violated (``invpend tune``'s verdicts)."""
    if status is None:
        return "<div id='studio-requirements' data-json='[]'><small>no requirement given</small></div>"

    def finite(v):
        return v if not isinstance(v, float) or math.isfinite(v) else None

    rows = [{k: finite(v) for k, v in d.items()} for d in status.rows]
    data = {"rows": rows, "met": status.met, "message": status.message}
    payload = html.escape(json.dumps(data, allow_nan=False), quote=True)
    if status.message:
        body = f"<span style='color:#b00020'>not judged: {html.escape(status.message)}</span>"
    else:
        rows = []
        for d in status.rows:
            name = d["requirement"] + (f" ({d['signal']})" if d["signal"] else "")
            mark = "met" if d["met"] else "violated"
            colour = "#1e7b34" if d["met"] else "#b00020"
            unit = html.escape(d["unit"].strip("-"))
            worst = "not settled" if "note" in d else _fmt(d["worst_case"])  # (past the run: a ranking value)
            rows.append(
                f"<tr><td>{html.escape(name)}</td><td>{d['kind']} {d['bound']:.4g} {unit}</td>"
                f"<td>{worst}</td><td style='color:{colour};font-weight:bold'>{mark}</td></tr>"
            )
        over = next((d["over"] for d in status.rows if "linear" not in d["over"]), "")
        body = (
            "<style>#studio-requirements td,#studio-requirements th{padding:1px 6px 1px 0;text-align:left}</style>"
            "<table style='font-size:9.5pt;border-collapse:collapse'><tr><th>requirement</th>"
            "<th>bound</th><th>value</th><th></th></tr>"
            + "".join(rows)
            + "</table>"
            + (f"<small>time-domain values: the worst over {html.escape(over)}, nonlinear</small><br>" if over else "")
            + "<small>shaded on the plots: what each requirement forbids, in its signal's colour</small>"
        )
    return f"<div id='studio-requirements' data-json=\"{payload}\">{body}</div>"
