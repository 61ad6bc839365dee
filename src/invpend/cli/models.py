"""The linear-model commands: ``model``, ``lqr``, ``pid``, ``derive`` and ``reproduce``."""

from __future__ import annotations

import sys
from pathlib import Path

from .. import readers
from ..errors import DesignError, ModelError
from ..params import build_params
from . import common


def cmd_model(ns) -> None:
    """``invpend model``: print the linear model (A, B, C, D, poles, ranks, transfer functions).

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from .. import analysis
    from ..models.build import build
    from ..writers import serialize

    model = build(common.options(ns))
    text = common.header(model) + "\n" + serialize.format_model(model.sys, analysis.structure(model.sys))
    common.emit(ns, common.model_dict(model), text)


def _q_matrix(ns, n: int):
    import numpy as np

    if ns.q_diag is not None:
        try:
            diag = [float(v) for v in ns.q_diag.split(",")]
        except ValueError:
            raise DesignError(f"--q-diag must be comma-separated numbers, got {ns.q_diag!r}") from None
        if len(diag) != n:
            raise DesignError(f"--q-diag needs {n} values (one per state), got {len(diag)}")
        return np.diag(diag)
    if ns.q is not None:
        return readers.load_weight(ns.q, "Q")
    return None


def _input_unit(model) -> str:
    """The unit of the model's input: N (force), m/s^2 (acceleration), V (motor voltage)."""
    return {"F": "N", "a": "m/s^2", "V": "V"}.get(model.lin.input_labels[0], "as the model's input")


def cmd_lqr(ns) -> None:
    """``invpend lqr``: design the LQR and print K, S and the closed-loop poles.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from ..design.lqr import lqr
    from ..models.build import build
    from ..writers import serialize

    model = build(common.options(ns))
    design = lqr(model.lin, Q=_q_matrix(ns, model.lin.nstates), R=[[ns.r]])
    # the model's transfer functions are `invpend model`'s answer: they need python-control
    data = common.model_dict(model, transfer_functions=False) | {
        "Q": serialize.matrix(design.Q),
        "R": serialize.matrix(design.R),
        "K": serialize.matrix(design.K),
        "S": serialize.matrix(design.S),
        "closed_loop_poles": serialize.complex_list(design.closed_loop_poles),
        "control_law": "u = -K x",
        "input_unit": _input_unit(model),
    }
    text = "\n".join(
        [
            common.header(model),
            f"states: {', '.join(model.lin.state_labels)};  control law u = -K x, u in {_input_unit(model)}",
            "Q =",
            serialize.format_matrix(design.Q),
            f"R = {ns.r:g}",
            "K =",
            serialize.format_matrix(design.K, digits=8),
            "S =",
            serialize.format_matrix(design.S, digits=6),
            f"closed-loop poles: {serialize.format_complex(design.closed_loop_poles)}",
        ]
    )
    common.emit(ns, data, text)


def cmd_pid(ns) -> None:
    """``invpend pid``: seed 001's angle PID, T1 and T2 with their stability verdicts.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from ..design.pid import PID, angle_pid, impulse_final_value
    from ..models import transfer
    from ..models.build import build
    from ..writers import serialize

    model = build(common.options(ns))
    given = {k: getattr(ns, k) for k in ("kp", "ki", "kd", "tau") if getattr(ns, k) is not None}
    pid = PID(**given)  # the rest from the defaults (the scenario spec's)
    result = angle_pid(model.sys, pid)
    coeff = transfer.coefficients
    offset = impulse_final_value(result.T2_min)
    inp = model.sys.input_labels[0]
    data = common.model_dict(model) | {
        "gains": {"kp": pid.kp, "ki": pid.ki, "kd": pid.kd, "tau": pid.tau},
        "angle_convention": result.note,
        "P_pend": coeff(result.P_pend),
        "P_cart": coeff(result.P_cart),
        "T1": coeff(result.T1),
        "T2": coeff(result.T2),
        "T1_minimal": coeff(result.T1_min),
        "T2_minimal": coeff(result.T2_min),
        "T1_poles": serialize.complex_list(result.T1_poles),
        "T2_poles": serialize.complex_list(result.T2_poles),
        "T1_stable": result.T1_stability == "stable",
        "T2_stable": result.T2_stability == "stable",
        "verdicts": result.verdicts(),
        "T2_impulse_final_offset_m": offset,
    }
    f = transfer.format_tf
    lines = [
        common.header(model),
        f"PID {result.pid.describe()}",
        f"angle: {result.note}",
        f"P_pend = phi/{inp} = {f(result.P_pend)}",
        f"P_cart = x/{inp}   = {f(result.P_cart)}",
        f"T1 = feedback(P_pend, C)            = {f(result.T1)}",
        f"   minimal {f(result.T1_min)}",
        f"   poles {serialize.format_complex(result.T1_poles)}: {result.verdicts()['T1']}",
        f"T2 = feedback(1, P_pend C) P_cart   = {f(result.T2)}",
        f"   minimal {f(result.T2_min)}",
        f"   poles {serialize.format_complex(result.T2_poles)}: {result.verdicts()['T2']}",
    ]
    if offset is not None and offset != 0.0:
        unit = {"F": "1 N s of force", "V": "1 V s of motor voltage"}.get(inp, "1 m/s of cart velocity")
        lines.append(f"   after a unit impulse ({unit}) the cart finally comes to rest at x = {offset:.4g} m")
    common.emit(ns, data, "\n".join(lines))


def cmd_reproduce(ns) -> None:
    """``invpend reproduce``: Problem 4 end to end, printed and written to ``--out``.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    import matplotlib

    matplotlib.use("Agg")
    from .. import plotting
    from ..documents import problem4
    from ..writers import outputs

    outputs.check_folder(Path(ns.out))
    study = problem4.reproduce()
    data = study.to_dict()
    r = study.responses
    figures = {
        "lqr_step.png": lambda: plotting.lqr_step_figure(r["lqr_step"]),
        "open_loop_step.png": lambda: plotting.open_loop_figure(r["open_loop_step"]),
        "pid_impulse.png": lambda: plotting.pid_impulse_figure(r["T1_impulse"], r["T2_impulse"], study.pid.verdicts()),
        "double_pid.png": lambda: plotting.double_pid_figure(r["double_pid_impulse"], r["double_pid_step"]),
    }
    writers = {"summary.json": outputs.json_writer(data)}
    writers |= {name: outputs.figure_writer(make) for name, make in figures.items()}
    written = outputs.write_all(Path(ns.out), writers)
    text = problem4.format_study(study) + "\nwritten:\n" + "\n".join(f"  {p}" for p in written)
    common.emit(ns, data, text)


def cmd_derive(ns) -> None:
    """``invpend derive``: the symbolic derivation as Markdown, LaTeX or text.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from ..documents import derivation as derivation_doc
    from ..models import symbolic
    from ..writers import outputs

    opts = common.options(ns)
    if opts.matrices is not None:
        raise ModelError("derive works from the physical parameters; --matrices cannot be used with it")
    if opts.input == "voltage":
        raise ModelError("derive derives the force- and acceleration-input models; the voltage input is not derived")
    params = build_params(opts.preset, opts.overrides, opts.pendulum, opts.preset_file)
    derivation = symbolic.derive(opts.convention, opts.input, opts.pendulum)
    text, _ = derivation_doc.render(derivation, params, ns.format)
    if ns.out is None:
        sys.stdout.write(text)
        return
    path = outputs.write_file(Path(ns.out), text)
    sys.stderr.write(f"written: {path}\n")
