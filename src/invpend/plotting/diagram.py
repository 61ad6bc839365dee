"""Block diagrams drawn from the loop that is simulated (not by hand).

Every block shown comes from the :class:`invpend.sim.blocks.Loop`: the
controller and its gains, the saturation if there is one, the zero-order hold
and sampler if the controller is sampled, the disturbance and noise inputs if
they act.  Seed 001's figures 2 and 4 (LQR) and 3 and 5 (double PID) are the
models.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from ..errors import DesignError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..sim.blocks import Loop

BOX_H = 0.9
#: controller kinds run by the Python sampled loop (:mod:`invpend.sim.sampled`)
OPTIMISERS = ("mpc", "nmpc", "tvlqr")


class _Canvas:
    def __init__(self, width: float, height: float):
        # matplotlib here, not at the top: what the boxes show (gains_shown) is read without it
        from matplotlib.figure import Figure

        self.fig = Figure(figsize=(width * 0.8, height * 0.8))
        # the whole figure but the heading (no layout engine: it measured every text twice more
        # for a figure that is cropped to what is drawn anyway)
        self.ax = self.fig.add_axes((0.005, 0.005, 0.99, 1 - 0.45 / (height * 0.8)))
        self.ax.set_xlim(-0.5, width)
        self.ax.set_ylim(-0.5, height)
        self.ax.set_aspect("equal")
        self.ax.axis("off")
        self.blocks: list[str] = []
        self.top = 0.0  # the highest box's top edge
        self.bottom = float("inf")  # the lowest box's bottom edge

    def box(self, x, y, w, text, *, color="#e8f0fe", h=BOX_H, fontsize=8.5):
        from matplotlib.patches import FancyBboxPatch

        self.ax.add_patch(
            FancyBboxPatch(
                (x - w / 2, y - h / 2),
                w,
                h,
                boxstyle="round,pad=0.02",
                facecolor=color,
                edgecolor="#1a3d7c",
                linewidth=1.3,
            )
        )
        self.ax.text(x, y, text, ha="center", va="center", fontsize=fontsize)
        self.top = max(self.top, y + h / 2)
        self.bottom = min(self.bottom, y - h / 2)
        self.blocks.append(text.split("\n")[0])
        return (x - w / 2, x + w / 2, y)

    def summer(self, x, y, left: str = "", bottom: str = "", top: str = ""):
        """A summing junction with the sign of each input it has (left, bottom, top)."""
        from matplotlib.patches import Circle

        self.ax.add_patch(Circle((x, y), 0.22, facecolor="white", edgecolor="#1a3d7c", linewidth=1.3))
        self.ax.text(x, y, "Σ", ha="center", va="center", fontsize=9)
        for sign, (dx, dy) in ((left, (-0.38, 0.18)), (bottom, (0.18, -0.38)), (top, (0.18, 0.36))):
            if sign:
                self.ax.text(x + dx, y + dy, sign, ha="center", va="center", fontsize=9)
        self.blocks.append("sum")
        return (x - 0.22, x + 0.22, y)

    def arrow(self, points, label: str | None = None, where: int = 0, offset=(0, 0.15)):
        xs, ys = zip(*points)
        self.ax.plot(xs[:-1] + (xs[-1],), ys, color="k", linewidth=1.1)
        self.ax.annotate(
            "", xy=points[-1], xytext=points[-2], arrowprops=dict(arrowstyle="-|>", color="k", linewidth=1.1)
        )
        if label:
            (x0, y0), (x1, y1) = points[where], points[where + 1]
            self.ax.text(
                (x0 + x1) / 2 + offset[0],
                (y0 + y1) / 2 + offset[1],
                label,
                ha="center",
                va="bottom",
                fontsize=8.5,
                style="italic",
            )


def _fmt_gain(values) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in values) + "]"


def _plant_text(loop: Loop) -> str:
    p = loop.params
    kind = "nonlinear" if loop.plant == "nonlinear" else "linearised"
    law = "z' = f(z, F)" if loop.plant == "nonlinear" else "z' = A z + B F"
    return f"cart-pole ({kind})\n{law}\nM={p.M:g} m={p.m:g} b={p.b:g}\nl={p.l:g} I={p.I:g}"


def gains_shown(loop: Loop, design=None) -> dict:
    """What the diagram's boxes show, as plain values.

    Parameters
    ----------
    loop : invpend.sim.blocks.Loop
        The closed loop drawn.
    design : invpend.design.build.DesignRecord, optional
        The design record of the loop's controller (a scenario's ``design``): what was designed
        lives there only.  Needed for state feedback, an observer and the PIDs; an open loop
        and an optimiser (whose box says what it solves) draw without it.

    Returns
    -------
    dict
        Label, tracking, gains K [SI units of u over z], measured outputs, PID gains and the like.

    Raises
    ------
    DesignError
        Without ``design`` for a controller whose boxes show its gains.
    """
    if design is None:
        kind = loop.controller.kind
        if kind in _NAMES and kind != "none" and kind not in OPTIMISERS:
            raise DesignError(
                f"the diagram of a {_NAMES[kind]} controller shows its design record: pass design= (a scenario's"
                " .design) or gains="
            )
        return {}
    g = {k: getattr(design, k) for k in ("label", "tracking", "ki") if getattr(design, k) is not None}
    if design.K is not None:
        g["K"] = list(design.K)
    if design.measured is not None:
        g["measured"] = list(design.measured)
        g["delay_compensated"] = bool(design.discrete and design.delay)
    for key, pid in (("angle", design.angle_pid), ("cart", design.cart_pid)):
        if pid is not None:
            g[key] = {"kp": pid.kp, "ki": pid.ki, "kd": pid.kd, "tau": pid.tau}
    return g


def _observer_text(ctrl, gains) -> tuple[str, float]:
    """The estimator's update law as designed (continuous, or discrete with or without the one-sample
    delay), and a box width that leaves a margin around it."""
    measured = ", ".join({"theta": "θ", "x": "x"}.get(m, m) for m in gains.get("measured", []))
    if ctrl.discrete is None:
        law = "x̂' = A x̂ + B u + L (y − C x̂)"
    else:
        u = "u[k−1]" if gains.get("delay_compensated") else "u[k]"
        law = f"x̂[k+1] = Φ x̂[k] + Γ {u} + L (y[k] − C x̂[k])"
    kind = "discrete observer" if ctrl.discrete is not None else "observer"
    text = f"{kind}: {law}\nmeasures y = [{measured}]"
    return text, 0.078 * max(len(line) for line in text.split("\n")) + 0.6


def diagram_figure(loop: Loop, title: str = "", *, design=None, gains: dict | None = None) -> Figure:
    """The closed loop as a block diagram.

    Parameters
    ----------
    loop : invpend.sim.blocks.Loop
        The loop as simulated: the boxes are read from it.
    title : str
        The diagram's title.
    design : invpend.design.build.DesignRecord, optional
        The design record (see :func:`gains_shown`).
    gains : dict, optional
        What the boxes show, as :func:`gains_shown` gives it (instead of ``design``: plain values
        travel to the figure process where a design record holding python-control systems cannot).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    ctrl = loop.controller
    gains = gains_shown(loop, design) if gains is None else gains
    kind = ctrl.kind
    width, height = 17.0, 6.2
    cv = _Canvas(width, height)
    y = 4.2  # forward path
    yfb = 1.0  # feedback path
    x = 0.4  # the reference's arrow starts here
    if kind in ("state-feedback", "observer-feedback"):
        last, fb_target, fb_extra, u_tap = _state_feedback_part(cv, loop, gains, kind, y)
    elif kind in ("pid", "double-pid"):
        last, fb_target, fb_extra, u_tap = _pid_part(cv, gains, kind, y)
    elif kind in OPTIMISERS:  # a sampled optimiser or schedule: one box with what it solves
        cv.ax.text(x, y + 0.15, "r", fontsize=10, style="italic")
        box = cv.box(x + 2.6, y, 4.0, ctrl.gains.get("diagram", kind), h=1.5, fontsize=8)
        cv.arrow([(x, y), (box[0], y)])
        last, fb_target, fb_extra, u_tap = box[1], (x + 2.6, y - 0.75), None, None
    else:
        cv.ax.text(x + 0.2, y - 0.6, "no controller (open loop)", fontsize=9)
        last, fb_target, fb_extra, u_tap = x + 0.6, None, None, None
        cv.arrow([(x, y), (last, y)])
    out_x = _actuator_and_plant(cv, loop, last, y)
    if fb_target is not None:
        _feedback_path(cv, loop, gains, y, yfb, out_x, fb_target, fb_extra, u_tap)
    cv.ax.set_xlim(-0.3, out_x + 0.4)
    # down to the feedback path and what sits on it (0.9 below the path left a blank band under it), up to
    # the highest box (the swing-up's sits above the forward path), which was cut off
    low = min(yfb - (0.45 if fb_extra is not None else 0.0), cv.bottom) if fb_target is not None else y - 1.4
    cv.ax.set_ylim(low - 0.2, max(height - 0.3, cv.top + 0.1))
    name = "state feedback (LQR)" if kind == "state-feedback" and gains.get("label") == "LQR" else _NAMES[kind]
    head = f"Closed loop: {name}" + (" with swing-up" if loop.swing_up else "") + f", {loop.plant} plant"
    # y: where automatic placement puts it (the axes are off: no tick labels to clear), but without
    # laying the figure out to find that out
    cv.ax.set_title(head + (f" - {title}" if title else ""), fontsize=11, pad=14, y=1.0)
    return cv.fig


_NAMES = {
    "state-feedback": "state feedback",
    "observer-feedback": "output feedback (observer + state feedback)",
    "pid": "angle PID",
    "double-pid": "double PID",
    "none": "no controller",
    "mpc": "linear MPC (OSQP)",
    "nmpc": "nonlinear MPC (CasADi)",
    "tvlqr": "trajectory + time-varying LQR",
}
#: the signal fed back, by controller kind
_FED_BACK = {"mpc": "z", "nmpc": "z", "tvlqr": "z", "state-feedback": "z", "observer-feedback": "ẑ", "pid": "φ",
             "double-pid": "φ"}  # fmt: skip


def _state_feedback_part(cv: _Canvas, loop: Loop, gains: dict, kind: str, y: float):
    """Reference state, summer, gain (and the swing-up with its latched switch): the forward path's
    end, the feedback's target, no cart feedback, and where the observer taps u."""
    x = 0.4
    cv.ax.text(x, y + 0.15, "r", fontsize=10, style="italic")
    ref = cv.box(x + 1.5, y, 1.9, "reference state\nz_ref = [0, 0, r, 0]")
    cv.arrow([(x, y), (ref[0], y)])
    s1 = cv.summer(ref[1] + 0.7, y, left="+", bottom="−")
    cv.arrow([(ref[1], y), (s1[0], y)])
    k = cv.box(s1[1] + 2.8, y, 3.2, f"{gains.get('label', 'K')} gain:  u = K e\nK = {_fmt_gain(gains['K'])}")
    cv.arrow([(s1[1], y), (k[0], y)], "e = z_ref − ẑ" if kind == "observer-feedback" else "e = z_ref − z")
    last, fb_target = k[1], (s1[0] + 0.22, s1[2] - 0.22)
    u_tap = k[1] + 0.3
    if gains.get("tracking") == "integral":
        cv.ax.text(k[0] + 1.6, y - 0.75, f"− ki ∫(x − r) dt,  ki = {gains['ki']:.4g}", ha="center", fontsize=8)
    if loop.swing_up is not None:
        su = loop.swing_up
        sw_box = cv.box(
            k[0] + 1.6,
            y + 1.5,
            3.2,
            f"energy swing-up (Åström-Furuta)\nk={su.k:g} a_max={su.a_max:g} kx={su.kx:g} kv={su.kv:g}",
            color="#f5eef8",
        )
        sw = cv.box(
            last + 1.3,
            y,
            1.9,
            f"latched switch\n|θ| < {su.theta_switch:g}, |θ'| < {su.rate_switch:g}",
            color="#f5eef8",
        )
        cv.arrow([(last, y), (sw[0], y)])
        cv.arrow([(sw_box[1], y + 1.5), (sw[0] + 0.95, y + 1.5), (sw[0] + 0.95, y + BOX_H / 2)])
        last = sw[1]
    return last, fb_target, None, u_tap


def _pid_part(cv: _Canvas, gains: dict, kind: str, y: float):
    """The angle PID (and the double PID's cart PID) summed into u: the forward path's end, the
    feedback's target, the cart feedback's target, no observer tap."""
    x, fb_extra = 0.4, None
    a = gains["angle"]
    if kind == "double-pid":
        c = gains["cart"]
        cv.ax.text(x, y + 1.05, "r", fontsize=10, style="italic")
        s_x = cv.summer(x + 0.8, y + 0.9, left="+", bottom="−")
        cv.arrow([(x, y + 0.9), (s_x[0], y + 0.9)])
        cpid = cv.box(
            s_x[1] + 2.1,
            y + 0.9,
            2.8,
            f"cart PID: P, I on r − x, D on −x'\nKp={c['kp']:g} Ki={c['ki']:g} Kd={c['kd']:g}",
        )
        cv.arrow([(s_x[1], y + 0.9), (cpid[0], y + 0.9)], "r − x")
        fb_extra = (s_x[0] + 0.22, s_x[2] - 0.22)
    s_a = cv.summer(x + 1.6, y - 0.6, left="+", bottom="−")
    cv.ax.text(x + 1.0, y - 0.45, "0", fontsize=10)
    cv.arrow([(x + 1.0, y - 0.6), (s_a[0], y - 0.6)])
    apid = cv.box(s_a[1] + 1.7, y - 0.6, 2.8, f"angle PID (on φ = −θ)\nKp={a['kp']:g} Ki={a['ki']:g} Kd={a['kd']:g}")
    cv.arrow([(s_a[1], y - 0.6), (apid[0], y - 0.6)], "−φ")
    s_u = cv.summer(apid[1] + 0.7, y, bottom="+", top="+" if kind == "double-pid" else "")
    cv.arrow([(apid[1], y - 0.6), (s_u[0] + 0.22, y - 0.6), (s_u[0] + 0.22, y - 0.22)])
    if kind == "double-pid":
        cv.arrow([(cpid[1], y + 0.9), (s_u[0] + 0.22, y + 0.9), (s_u[0] + 0.22, y + 0.22)])
    last = s_u[1]
    fb_target = (s_a[0] + 0.22, s_a[2] - 0.22)
    return last, fb_target, fb_extra, None


def _actuator_and_plant(cv: _Canvas, loop: Loop, last: float, y: float) -> float:
    """Saturation, hold, motor, the disturbance summer and the plant; where the output arrow ends."""
    xpos = last + 0.6
    if math.isfinite(loop.u_max):
        unit = "V" if loop.motor is not None else "N"
        sat = cv.box(xpos + 0.8, y, 1.6, f"saturation\n±{loop.u_max:g} {unit}", color="#fdebd0")
        cv.arrow([(last, y), (sat[0], y)], "u")
        last, xpos = sat[1], sat[1] + 0.6
    if loop.sample_time is not None:
        zoh = cv.box(
            xpos + 0.8,
            y,
            1.6,
            f"zero-order hold\nTs = {loop.sample_time * 1000:g} ms" + ("\n+1 sample delay" if loop.delay else ""),
            color="#e8f8f5",
        )
        cv.arrow([(last, y), (zoh[0], y)], "u_k")
        last, xpos = zoh[1], zoh[1] + 0.6
    if loop.motor is not None:  # the voltage becomes a force through the DC motor and drive
        m = loop.motor
        mot = cv.box(xpos + 1.1, y, 2.2, f"DC motor + drive\nF = {m.force_gain:.4g} V\n− {m.damping:.4g} x'",
                     color="#fdebd0", h=1.3)  # fmt: skip
        cv.arrow([(last, y), (mot[0], y)], "V")
        last, xpos = mot[1], mot[1] + 0.6
    sd = cv.summer(xpos + 0.3, y, left="+", top="+")
    cv.arrow([(last, y), (sd[0], y)], "u" if not math.isfinite(loop.u_max) and loop.sample_time is None else None)
    dist = ", ".join(d.kind for d in loop.disturbances) or "none"
    cv.ax.text(sd[0] + 0.22, y + 1.45, f"disturbance d\n({dist})", ha="center", fontsize=8.5)
    cv.arrow([(sd[0] + 0.22, y + 1.15), (sd[0] + 0.22, y + 0.22)])
    plant = cv.box(sd[1] + 2.0, y, 2.6, _plant_text(loop), color="#fef9e7", h=1.5)
    cv.arrow([(sd[1], y), (plant[0], y)], "F")
    out_x = plant[1] + 2.2
    cv.arrow([(plant[1], y), (out_x, y)], "z = [θ, θ', x, x']", offset=(0.1, 0.15))
    return out_x


def _feedback_path(cv: _Canvas, loop: Loop, gains: dict, y, yfb, out_x, fb_target, fb_extra, u_tap) -> None:
    """From the plant's output back to the controller: sampler and noise, the observer, the cart feedback."""
    ctrl, kind = loop.controller, loop.controller.kind
    fx = out_x - 0.4
    pts = [(fx, y), (fx, yfb)]
    if loop.sample_time is not None or any(loop.noise_std):
        label = "sampler" if loop.sample_time is not None else "measurement"
        if any(loop.noise_std):
            label += f"\n+ noise (seed {loop.noise_seed})"
        centre = (fx + fb_target[0]) / 2
        if kind == "observer-feedback":  # right of the observer box
            centre = max(centre, fb_target[0] + 0.4 + _observer_text(ctrl, gains)[1] + 0.8 + 1.1)
        smp = cv.box(centre, yfb, 2.2, label, color="#e8f8f5")
        cv.arrow([(fx, y), (fx, yfb), (smp[1], yfb)])
        pts = [(smp[0], yfb)]
    else:
        pts = [(fx, y), (fx, yfb)]
    if kind == "observer-feedback":
        text, width = _observer_text(ctrl, gains)
        ob = cv.box(fb_target[0] + 0.4 + width / 2, yfb, width, text, color="#eaf2f8")
        cv.arrow(pts + [(ob[1], yfb)], "y", where=len(pts) - 1, offset=(0, 0.1))
        # the observer predicts with the force it commands: u from the forward path
        tap, top = u_tap, yfb + BOX_H / 2
        cv.ax.plot([tap], [y], "o", color="k", markersize=3)
        cv.arrow([(tap, y), (tap, top + 0.7), (ob[1] - 0.5, top + 0.7), (ob[1] - 0.5, top)], "u", where=1)
        pts = [(ob[0], yfb)]
    sig = _FED_BACK[kind]
    cv.arrow(pts + [(fb_target[0], yfb), fb_target], sig, where=len(pts) - 1, offset=(0, 0.1))
    if fb_extra is not None:
        cv.arrow([(pts[-1][0], yfb - 0.45), (fb_extra[0], yfb - 0.45), fb_extra], "x", offset=(0, 0.05))
        cv.ax.plot([pts[-1][0], pts[-1][0]], [yfb, yfb - 0.45], color="k", linewidth=1.1)
