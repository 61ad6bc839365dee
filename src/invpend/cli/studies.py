"""The study commands: ``mpc-study`` and ``identify``."""

from __future__ import annotations

from pathlib import Path

from ..errors import ModelError
from ..params import MOTOR_NAMES, build_motor, build_params, parse_assignments
from . import common


def cmd_mpc_study(ns) -> None:
    """``invpend mpc-study``: compare the MPC, NMPC and trajectory-tracking controllers.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from ..design.mpc import require

    require("osqp")
    require("casadi")
    import matplotlib

    matplotlib.use("Agg")
    from ..app import scenarios
    from ..documents import mpc_study as st
    from ..plotting import mpc as pm
    from ..writers import outputs

    swing = st.swing_up_comparison()
    roa = st.roa_comparison()
    constrained = st.constrained_runs()
    sc = scenarios.load("nmpc-swing-up")
    timed = {"linear MPC (mpc-constrained)": constrained["linear MPC"], "NMPC (nmpc-swing-up)": swing.runs["NMPC"]}
    summary = st.nan_to_none(
        {
            "swing_up": swing.table,
            "region_of_attraction": st.roa_summary(roa),
            "solve_times": st.solve_time_summary(timed),
            "nmpc_sample_time_s": sc.loop.sample_time,
        }
    )
    table = st.markdown_table(swing)
    writers = {
        "summary.json": outputs.json_writer(summary),
        "swing_up.md": outputs.text_writer(table),
        "swing_up.png": outputs.figure_writer(lambda: pm.swing_up_comparison_figure(swing)),
        "robustness.png": outputs.figure_writer(lambda: pm.robustness_figure(swing)),
        "roa.png": outputs.figure_writer(lambda: pm.roa_figure(roa)),
        "constraints.png": outputs.figure_writer(
            lambda: pm.constraint_trace_figure(
                constrained,
                title="Constraint satisfaction on the nonlinear plant (mpc-constrained)",
                force_note="the MPC plans within the bound, the LQR is clipped: here they coincide",
            )
        ),
        "solve_times.png": outputs.figure_writer(lambda: pm.solve_time_figure(timed)),
    }
    written = outputs.write_all(Path(ns.out), writers)
    lines = ["swing-up from hanging down (nominal plant; mass columns: cart, pendulum and its inertia scaled):", table]
    r = summary["region_of_attraction"]
    lines.append(
        "region of attraction from rest, 5 N, +-0.3 m: "
        + ", ".join(f"{k} {v * 100:.0f} %" for k, v in r["caught_fraction"].items())
    )
    for name, t in summary["solve_times"].items():
        lines.append(
            f"{name}: time per sample median {t['median_s'] * 1e3:.3g} ms, p95 {t['p95_s'] * 1e3:.3g} ms, "
            f"{t['over_sample_time']} of {t['samples']} over Ts = {t['sample_time_s'] * 1e3:g} ms"
        )
    common.emit(ns, summary, "\n".join(lines) + "\nwritten:\n" + "\n".join(f"  {p}" for p in written))


def cmd_identify(ns) -> None:
    """``invpend identify``: fit the parameters to measured experiments.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from ..identify import data, fit, report

    opts = common.options(ns)
    if opts.matrices is not None or opts.input == "acceleration" or opts.convention != "problem4":
        raise ModelError("identify fits physical parameters: no --matrices, --input acceleration or --convention")
    experiments = data.read_all(ns.experiments)
    names = tuple(n.strip() for n in ns.fit.split(",") if n.strip())
    fixed = parse_assignments(ns.fix, "--fix")
    mech = {k: v for k, v in opts.overrides.items() if k not in MOTOR_NAMES}

    params = build_params(opts.preset, mech, opts.pendulum, opts.preset_file)
    motor = None
    if experiments[0].input == "voltage":
        motor_fixed = {k: v for k, v in fixed.items() if k in MOTOR_NAMES}
        motor_set = {k: v for k, v in opts.overrides.items() if k in MOTOR_NAMES}
        motor = build_motor(opts.preset_file, motor_set | motor_fixed)
    result = fit.identify(
        experiments,
        fit=names,
        params=params,
        motor=motor,
        fixed=fixed,
        pendulum=opts.pendulum,
        initial=ns.initial,
        holdout=ns.holdout,
    )
    summary = report.to_dict(result)
    text = report.format_text(result)
    if ns.out is not None:
        import matplotlib

        matplotlib.use("Agg")
        from ..plotting import identification as pid
        from ..writers import outputs

        out = Path(ns.out)
        preset_path = str(out / "identified.toml")
        writers = {
            "summary.json": outputs.json_writer(summary),
            "identified.toml": outputs.text_writer(report.preset_toml(result, ns.experiments)),
            "robustness.toml": outputs.text_writer(report.robustness_toml(result, preset_path)),
            "residuals.png": outputs.figure_writer(lambda: pid.residual_figure(result)),
        }
        for i, e in enumerate(experiments):
            writers[f"fit_{i + 1}_{Path(e.name).stem}.png"] = outputs.figure_writer(
                lambda i=i: pid.fit_figure(result, i)
            )
        written = outputs.write_all(out, writers)
        text += "\nwritten:\n" + "\n".join(f"  {p}" for p in written)
    common.emit(ns, summary, text)
