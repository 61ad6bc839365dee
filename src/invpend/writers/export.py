"""Controller gains for firmware: JSON or a C header.

What a microcontroller needs to run a scenario's controller: the gains in the
state order and sign convention stated, the sample time, and for an observer
the matrices of its update.  Continuous designs are exported as they are and
say so; set ``controller.discrete = true`` (and ``sampling.time``) to export
a design made for the sample time.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..app.scenarios import Scenario
from ..conventions import PROBLEM4, UNITS, relation
from ..errors import InvpendError

#: what the controller's output u is, by the loop's input
INPUTS = {
    "force": "F [N], force on the cart",
    "acceleration": "a [m/s^2], cart acceleration",
    "voltage": "V [V], motor armature voltage (the DC motor and drive of plant.motor)",
}
INPUT_UNITS = {"force": "N", "acceleration": "m/s^2", "voltage": "V"}


def gains(scenario: Scenario) -> dict:
    """The controller of ``scenario`` as plain data, read from its design record.

    Parameters
    ----------
    scenario : invpend.app.scenarios.Scenario
        A parsed scenario (its controller designed once).

    Returns
    -------
    dict
        JSON-ready gains (K on the problem4 state [N/rad, N s/rad, N/m, N s/m], L, Ts [s], the
        PID gains, ...), state order and units, what ``invpend export-gains`` writes.
    """
    loop, d = scenario.loop, scenario.design
    c = loop.controller
    if d.type in ("mpc", "nmpc", "tvlqr"):
        raise InvpendError(f"controller type {d.type!r} solves an optimisation online: it has no gains to export")
    out: dict = {
        "scenario": scenario.name,
        "controller": d.type,
        "state_order": list(PROBLEM4.states),
        "state_units": [UNITS[s] for s in PROBLEM4.states],
        "convention": PROBLEM4.description,
        "input": INPUTS[loop.input],
        "input_unit": INPUT_UNITS[loop.input],
        "sample_time": loop.sample_time,
        "time": "discrete" if c.discrete is not None else "continuous",
        "force_limit": None if math.isinf(loop.u_max) or loop.input == "voltage" else loop.u_max,
    }
    if loop.motor is not None:  # the gains are volts per state unit; the firmware drives the motor's voltage
        m = loop.motor
        out["voltage_limit"] = None if math.isinf(loop.u_max) else loop.u_max
        out["motor"] = m.as_dict() | {
            "force_gain_N_per_V": m.force_gain,
            "damping_N_s_per_m": m.damping,
            "model": "F = (N Kt/(R r)) V - (N^2 Kt Ke/(R r^2)) x_dot (armature inductance neglected)",
        }
    delay_compensated = d.observer is not None and d.discrete and d.delay
    if d.K is not None:
        out["K"] = list(map(float, d.K))
        out["control_law"] = {
            "state-feedback": "u = -K z + Nbar r",
            "observer-feedback": "u = -K xhat + Nbar r",
        }[c.kind]
        out["r_gain"] = float(c.Dc[-1])
        out["Nbar"] = out["r_gain"]  # the reference gain, whatever the tracking method that set it
        out["tracking"] = d.tracking
        out["assumes_no_computation_delay"] = not loop.delay
        out["delay_compensated"] = bool(delay_compensated)
    if d.tracking == "integral":
        out["ki"] = d.ki
        out["control_law"] = "u = -K z + Nbar r - ki q,  q' = x - r"
    if d.observer is not None:
        out["L"] = np.asarray(d.L).tolist()
        out["measured"] = list(d.measured)
        if c.discrete is not None:
            Ts, Ad, Bd, Cd, Dd = c.discrete
            out["Ad"] = np.asarray(Ad).tolist()
            out["Bd"] = np.asarray(Bd).tolist()
            out["observer_update"] = (
                "xi[k+1] = Ad xi[k] + Bd [theta, theta_dot, x, x_dot, r] (only theta, x used), u[k] = Cd xi[k] + Dd w; "
                + ("xi = [xhat, u_prev], u[k] applied from k+1" if delay_compensated else "xi = xhat")
            )
            out["Cd"] = np.asarray(Cd).tolist()
            out["Dd"] = np.asarray(Dd).tolist()
        else:
            out["observer_update"] = "xhat' = Ac xhat + Bc [theta, theta_dot, x, x_dot, r] (only theta, x used)"
            out["Ac"] = np.asarray(c.Ac).tolist()
            out["Bc"] = np.asarray(c.Bc).tolist()
    if d.angle_pid is not None:
        out["angle"] = dataclasses.asdict(d.angle_pid)
        if d.cart_pid is not None:
            out["cart"] = dataclasses.asdict(d.cart_pid)
        out["control_law"] = (
            "u = -C_phi(s) phi" if d.cart_pid is None else "u = -C_phi(s) phi + C_x(s) (r - x), D on -x_dot"
        ) + f", {relation('phi')}"
    if d.swing_up is not None:
        p = loop.params
        out["swing_up"] = d.swing_up | {
            "energy": "E = 1/2 J theta_dot^2 + m g l (cos theta - 1), J = I + m l^2",
            "model": {"M": p.M, "m": p.m, "b": p.b, "l": p.l, "I": p.I, "g": p.g, "c": p.c, "J": p.pivot_inertia},
        }
    return out


def _cfloat(v: float) -> str:
    """A C float literal (0 -> 0.0f, 1e-05 -> 1e-05f)."""
    text = f"{float(v):.9g}"
    if not any(ch in text for ch in ".en"):
        text += ".0"
    return text + "f"


def _c_array(name: str, values, comment: str = "") -> str:
    a = np.atleast_1d(np.asarray(values, dtype=float))
    dims = "".join(f"[{n}]" for n in a.shape)

    def fmt(x) -> str:
        if x.ndim == 1:
            return "{" + ", ".join(_cfloat(v) for v in x) + "}"
        return "{" + ", ".join(fmt(r) for r in x) + "}"

    tail = f"  /* {comment} */" if comment else ""
    return f"static const float {name}{dims} = {fmt(a)};{tail}"


def c_header(data: dict) -> str:
    """The gains as a C header (float constants).

    Parameters
    ----------
    data : dict
        What :func:`gains` returns.

    Returns
    -------
    str
        A header with an include guard and one ``static const float`` per gain.
    """
    guard = "INVPEND_GAINS_H"
    lines = [
        f"/* Controller gains exported by invpend export-gains, scenario '{data['scenario']}'. */",
        f"/* state order: {', '.join(f'{s} [{u}]' for s, u in zip(data['state_order'], data['state_units']))} */",
        f"/* {data['convention']}; input {data['input']} */",
        f"/* {data['time']} design"
        + (f", sample time {data['sample_time']:g} s" if data["sample_time"] else "")
        + " */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "#define INVPEND_N_STATES 4",
        "static const char *const INVPEND_STATE_ORDER[4] = {" + ", ".join(f'"{s}"' for s in data["state_order"]) + "};",
        f'#define INVPEND_INPUT_UNIT "{data["input_unit"]}"  /* the unit of u, the gains\' output */',
    ]
    if data["sample_time"]:
        lines.append(f"#define INVPEND_TS {_cfloat(data['sample_time'])}  /* [s] */")
    if data.get("force_limit") is not None:
        lines.append(f"#define INVPEND_FORCE_LIMIT {_cfloat(data['force_limit'])}  /* [N] */")
    if data.get("voltage_limit") is not None:
        lines.append(f"#define INVPEND_VOLTAGE_LIMIT {_cfloat(data['voltage_limit'])}  /* [V] */")
    if "K" in data:
        lines.append(_c_array("INVPEND_K", data["K"], data["control_law"]))
        lines.append(
            f"static const float INVPEND_NBAR = {_cfloat(data['Nbar'])};  /* reference gain, tracking: "
            f"{data['tracking']} */"
        )
    if "ki" in data:
        lines.append(f"static const float INVPEND_KI = {_cfloat(data['ki'])};")
    if "L" in data:
        lines.append(_c_array("INVPEND_L", data["L"], f"observer gain, measured {', '.join(data['measured'])}"))
        for key in ("Ad", "Bd", "Cd", "Dd", "Ac", "Bc"):
            if key in data:
                lines.append(_c_array(f"INVPEND_{key.upper()}", data[key], data["observer_update"]))
    for loop_name in ("angle", "cart"):
        if loop_name in data:
            g = data[loop_name]
            for k in ("kp", "ki", "kd", "tau"):
                lines.append(f"static const float INVPEND_{loop_name.upper()}_{k.upper()} = {_cfloat(g[k])};")
    lines.append(f"#endif /* {guard} */")
    return "\n".join(lines) + "\n"
