"""invpend's command line: parse, build objects, call the library, write files.

User errors print one line on stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import InvpendError

COMMAND_PRESETS = {"pid": "problem4-pid"}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, status 2
        self.exit(2, f"invpend: error: {message}\n")


def _model_options(p: argparse.ArgumentParser, *, json_flag: bool = True) -> None:
    g = p.add_argument_group("model options")
    g.add_argument("--preset", default=None, help="problem4 (default) or problem4-pid (I = 0.014)")
    g.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a parameter: M m b l I g c, or motor R Kt Ke N r (repeatable), e.g. --set b=0",
    )
    g.add_argument(
        "--preset-file",
        default=None,
        metavar="FILE",
        help="parameters (and a [motor]) from a preset TOML, e.g. the one invpend identify writes",
    )
    g.add_argument("--pendulum", default="inertia", choices=["inertia", "point-mass", "uniform-rod"])
    g.add_argument("--convention", default="problem4", choices=["problem4", "seed000"])
    g.add_argument(
        "--input", default="force", choices=["force", "acceleration", "voltage"], help="voltage: the motor's, [V]"
    )
    g.add_argument(
        "--matrices",
        default=None,
        metavar="problem4|FILE",
        help="use Problem 4's printed A, B, C, D, or read them from a TOML/JSON file",
    )
    if json_flag:
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def parser() -> argparse.ArgumentParser:
    """The ``invpend`` argument parser, every subcommand with its options (the CLI reference is made from it).

    Returns
    -------
    argparse.ArgumentParser
        The parser.
    """
    from . import __version__

    top = _Parser(prog="invpend", description="Model and control the cart-pole inverted pendulum.")
    top.add_argument("--version", action="version", version=f"invpend {__version__}")
    sub = top.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("model", help="linear model, poles, controllability, transfer functions")
    _model_options(p)

    p = sub.add_parser("lqr", help="LQR design: K, S, closed-loop poles")
    _model_options(p)
    w = p.add_mutually_exclusive_group()
    w.add_argument("--q-diag", default=None, metavar="a,b,c,d", help="diagonal of Q")
    w.add_argument("--q", default=None, metavar="FILE", help="Q from a TOML/JSON file (key Q)")
    p.add_argument("--r", type=float, default=1.0, metavar="R", help="input weight R > 0 (default 1)")

    p = sub.add_parser("pid", help="seed 001's angle PID: T1, T2, poles, stability")
    _model_options(p)
    p.add_argument("--kp", type=float, default=None, help="proportional gain (default: seed 001's angle PID)")
    p.add_argument("--ki", type=float, default=None, help="integral gain (default: seed 001's)")
    p.add_argument("--kd", type=float, default=None, help="derivative gain (default: seed 001's)")
    p.add_argument("--tau", type=float, default=None, help="derivative filter time constant [s] (default: ideal)")

    p = sub.add_parser("derive", help="symbolic derivation (Newton-Euler and Lagrange) as a document")
    _model_options(p, json_flag=False)
    p.add_argument("--format", default="markdown", choices=["markdown", "latex", "text"])
    p.add_argument("--out", default=None, metavar="FILE", help="write to FILE instead of stdout")

    p = sub.add_parser("simulate", help="closed-loop simulation of a scenario on the nonlinear plant")
    p.add_argument("scenario", nargs="?", help="a scenario TOML file, or the name of a shipped one")
    p.add_argument("--list", action="store_true", help="list the shipped scenarios")
    p.add_argument("--schema", action="store_true", help="print the JSON Schema of a scenario file")
    p.add_argument("--out", default="out", metavar="DIR", help="output folder (default ./out)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")

    p = sub.add_parser("diagram", help="block diagram of a scenario's closed loop (PNG or SVG)")
    p.add_argument("scenario", help="a scenario TOML file, or the name of a shipped one")
    p.add_argument("--out", required=True, metavar="FILE", help="FILE.png or FILE.svg")

    p = sub.add_parser("animate", help="animate a scenario's run (GIF, or MP4 with ffmpeg)")
    p.add_argument("scenario", help="a scenario TOML file, or the name of a shipped one")
    p.add_argument("--out", required=True, metavar="FILE", help="FILE.gif or FILE.mp4")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second of video (default 25)")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second of video (default 1)")
    p.add_argument("--duration", type=float, default=None, help="animate only the first DURATION seconds")
    p.add_argument("--no-plots", action="store_true", help="the cart-pole only, without the theta(t), x(t) plots")
    p.add_argument("--dpi", type=int, default=80)
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    p = sub.add_parser("report", help="one self-contained HTML report of the whole study, and a Markdown twin")
    p.add_argument(
        "--scenario",
        action="append",
        default=None,
        metavar="FILE",
        help="a scenario to include (repeatable; default: lqr, pid-impulse, double-pid-step, lqr-saturated, swing-up, "
        "and mpc-constrained with the mpc extra)",
    )
    p.add_argument("--out", default="out/report", metavar="DIR", help="output folder (default ./out/report)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    p = sub.add_parser("sweep", help="many runs: region of attraction, robustness, gain grids")
    p.add_argument("spec", nargs="?", help="a sweep TOML file, or the name of a shipped one (roa, robustness, gains)")
    p.add_argument("--list", action="store_true", help="list the shipped sweep specs")
    p.add_argument("--schema", action="store_true", help="print the JSON Schema of a sweep file")
    p.add_argument("--out", default="out/sweep", metavar="DIR", help="output folder (default ./out/sweep)")
    p.add_argument("--workers", type=int, default=None, help="run on a local Dask cluster of N worker processes")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on the Dask scheduler at ADDRESS")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument(
        "--format",
        default=None,
        choices=["csv", "parquet"],
        help="results.csv, or a Parquet dataset results/ (one file per chunk, written as chunks finish; "
        "the default above 200000 runs; needs invpend[parquet])",
    )
    p.add_argument("--chunk", type=int, default=None, metavar="N", help="runs per chunk (task, Parquet file)")
    p.add_argument(
        "--resume", action="store_true", help="finish a killed Parquet sweep in --out: run only the missing chunks"
    )

    p = sub.add_parser(
        "mpc-study", help="constrained and optimal control compared: swing-ups, region of attraction, solve times"
    )
    p.add_argument("--out", default="out/mpc-study", metavar="DIR", help="output folder (default ./out/mpc-study)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")

    p = sub.add_parser("export-gains", help="a scenario's controller gains for firmware (C header or JSON)")
    p.add_argument("scenario", help="a scenario TOML file, or the name of a shipped one")
    p.add_argument("--format", default="json", choices=["c", "json"])
    p.add_argument("--out", default=None, metavar="FILE", help="write to FILE instead of stdout")

    p = sub.add_parser("studio", help="design and tune the controller live in a browser (needs invpend[studio])")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=5006, help="port (default 5006)")
    p.add_argument("--scenario", default=None, metavar="FILE|NAME", help="start from a scenario file or shipped name")
    p.add_argument("--no-show", action="store_true", help="do not open a browser")

    p = sub.add_parser("identify", help="fit M, m, b, l, I, c (and motor constants) to measured experiments")
    p.add_argument("experiments", nargs="+", metavar="EXPERIMENT", help="CSV or Parquet files, one experiment each")
    p.add_argument("--fit", required=True, metavar="NAMES", help="parameters to fit, comma-separated, e.g. M,b,l,I")
    p.add_argument(
        "--fix", action="append", default=[], metavar="KEY=VALUE", help="a known (measured) value, repeatable"
    )
    p.add_argument(
        "--initial",
        default="fit",
        choices=["fit", "data"],
        help="each experiment's initial state: fitted (default) or taken from the first samples",
    )
    p.add_argument(
        "--holdout", type=float, default=0.25, help="last fraction of each experiment kept for validation (0.25)"
    )
    p.add_argument("--out", default=None, metavar="DIR", help="write summary, figures and the preset TOML here")
    _model_options(p)

    p = sub.add_parser("reproduce", help="Problem 4 end to end: summary, summary.json and figures")
    p.add_argument("--out", default="out", metavar="DIR", help="output folder (default ./out)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of text")
    from .tune import command as tune_command

    tune_command.add_parser(sub)
    return top


def _options(ns):
    from .models.build import ModelOptions
    from .params import parse_assignments

    return ModelOptions(
        preset=ns.preset or COMMAND_PRESETS.get(ns.command, "problem4"),
        overrides=parse_assignments(ns.set),
        pendulum=ns.pendulum,
        convention=ns.convention,
        input=ns.input,
        matrices=ns.matrices,
        preset_file=ns.preset_file,
    )


def _model_dict(model, *, transfer_functions: bool = True) -> dict:
    from . import analysis
    from .files import serialize

    out = {"source": model.source}
    if model.params is not None:
        out["parameters"] = model.params.as_dict()
    if model.motor is not None:
        out["motor"] = model.motor.as_dict() | {
            "force_gain_N_per_V": model.motor.force_gain,
            "damping_N_s_per_m": model.motor.damping,
        }
    sys = model.sys if transfer_functions else model.lin
    out |= serialize.model_dict(sys, analysis.structure(sys), transfer_functions=transfer_functions)
    return out


def _emit(ns, data: dict, text: str) -> None:
    if ns.json:
        from .files.outputs import dumps

        sys.stdout.write(dumps(data))
    else:
        sys.stdout.write(text.rstrip() + "\n")


def _header(model) -> str:
    lines = [f"model: {model.source}"]
    if model.params is not None:
        lines.append(f"parameters: {model.params.describe()}")
    if model.motor is not None:
        lines.append(f"motor: {model.motor.describe()}; input V [V]")
    return "\n".join(lines)


def cmd_model(ns) -> None:
    """``invpend model``: print the linear model (A, B, C, D, poles, ranks, transfer functions).

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from . import analysis
    from .files import serialize
    from .models.build import build

    model = build(_options(ns))
    text = _header(model) + "\n" + serialize.format_model(model.sys, analysis.structure(model.sys))
    _emit(ns, _model_dict(model), text)


def _q_matrix(ns, n: int):
    import numpy as np

    from .errors import DesignError
    from .files import readers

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
    from .design.lqr import lqr
    from .files import serialize
    from .models.build import build

    model = build(_options(ns))
    design = lqr(model.lin, Q=_q_matrix(ns, model.lin.nstates), R=[[ns.r]])
    # the model's transfer functions are `invpend model`'s answer: they need python-control
    data = _model_dict(model, transfer_functions=False) | {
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
            _header(model),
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
    _emit(ns, data, text)


def cmd_pid(ns) -> None:
    """``invpend pid``: seed 001's angle PID, T1 and T2 with their stability verdicts.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from .design.pid import PID, angle_pid, impulse_final_value
    from .files import serialize
    from .models import transfer
    from .models.build import build

    model = build(_options(ns))
    given = {k: getattr(ns, k) for k in ("kp", "ki", "kd", "tau") if getattr(ns, k) is not None}
    pid = PID(**given)  # the rest from the defaults (the scenario spec's)
    result = angle_pid(model.sys, pid)
    coeff = transfer.coefficients
    offset = impulse_final_value(result.T2_min)
    inp = model.sys.input_labels[0]
    data = _model_dict(model) | {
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
        _header(model),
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
    _emit(ns, data, "\n".join(lines))


def cmd_reproduce(ns) -> None:
    """``invpend reproduce``: Problem 4 end to end, printed and written to ``--out``.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    import matplotlib

    matplotlib.use("Agg")
    from . import plotting
    from .documents import problem4
    from .files import outputs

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
    _emit(ns, data, text)


def cmd_derive(ns) -> None:
    """``invpend derive``: the symbolic derivation as Markdown, LaTeX or text.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from .documents import derivation as derivation_doc
    from .errors import ModelError
    from .files import outputs
    from .models import symbolic
    from .params import build_params

    opts = _options(ns)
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


def cmd_simulate(ns) -> None:
    """``invpend simulate``: run a scenario and write its result folder.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    if ns.schema:
        from .files.outputs import dumps
        from .specs.scenario_spec import json_schema

        sys.stdout.write(dumps(json_schema()))
        return
    if ns.list:
        from .specs import scenarios

        shipped = scenarios.shipped()
        for name in shipped:  # the descriptions only: no need to design every controller
            data, _ = scenarios.read_toml(name, shipped, "scenario", "shipped scenarios")
            sys.stdout.write(f"{name:<18} {data.get('description', '')}\n")
        return
    if ns.scenario is None:
        from .errors import InputFileError

        raise InputFileError("simulate needs a scenario file or name (see invpend simulate --list)")
    from .files import outputs, run_outputs
    from .plotting.renderer import Renderer

    outputs.check_folder(Path(ns.out))
    # the figures are drawn in other processes, forked before anything heavy is imported here
    # (matplotlib is imported there) while this one imports numba and runs the loop; the block
    # diagram, known from the scenario, goes first
    with Renderer.start() as renderer:
        from .sim import runner
        from .specs import scenarios

        scenario = scenarios.load(ns.scenario)
        run_outputs.writers(run_outputs.scenario_outputs(scenario), renderer)
        result = runner.run(scenario)
        summary = result.summary()
        written = outputs.write_all(Path(ns.out), run_outputs.writers(run_outputs.outputs(result, summary), renderer))
    text = runner.format_summary(result, summary)
    _emit(ns, summary, text + "\nwritten:\n" + "\n".join(f"  {p}" for p in written))


def cmd_diagram(ns) -> None:
    """``invpend diagram``: draw a scenario's closed loop as a block diagram.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    import matplotlib

    matplotlib.use("Agg")
    from .errors import InputFileError
    from .files import outputs
    from .plotting.diagram import diagram_figure
    from .specs import scenarios

    out = Path(ns.out)
    if out.suffix.lower() not in (".png", ".svg"):
        raise InputFileError(f"--out must end in .png or .svg, got {ns.out!r}")
    sc = scenarios.load(ns.scenario)
    writer = outputs.figure_writer(lambda: diagram_figure(sc.loop, sc.name, design=sc.design), tight=True)
    path = outputs.write_all(out.parent if str(out.parent) else Path("."), {out.name: writer})[0]
    sys.stderr.write(f"written: {path}\n")


def cmd_animate(ns) -> None:
    """``invpend animate``: animate a scenario's run as a GIF or MP4.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    import matplotlib

    matplotlib.use("Agg")
    from .errors import InputFileError
    from .files import outputs
    from .plotting.animation import animate
    from .sim.loop import simulate
    from .specs import scenarios

    out = Path(ns.out)
    if out.suffix.lower() not in (".gif", ".mp4"):
        raise InputFileError(f"--out must end in .gif or .mp4, got {ns.out!r}")
    if ns.duration is not None and not ns.duration > 0:
        raise InputFileError(f"--duration must be > 0, got {ns.duration!r}")
    for name, value in (("--fps", ns.fps), ("--speed", ns.speed), ("--dpi", ns.dpi)):
        if not value > 0:
            raise InputFileError(f"{name} must be > 0, got {value!r}")
    outputs.check_folder(out.parent if str(out.parent) else Path("."))
    sc = scenarios.load(ns.scenario)
    T = sc.duration if ns.duration is None else min(ns.duration, sc.duration)
    traj = simulate(sc.loop, sc.z0, duration=T, output_dt=min(sc.output_dt, ns.speed / ns.fps if ns.fps > 0 else 1))
    kw = dict(fps=ns.fps, speed=ns.speed, plots=not ns.no_plots, title=sc.name, dpi=ns.dpi, quiet=ns.quiet)
    path = outputs.write_all(out.parent if str(out.parent) else Path("."), {out.name: lambda p: animate(traj, p, **kw)})
    sys.stderr.write(f"written: {path[0]}\n")


def cmd_report(ns) -> None:
    """``invpend report``: write the HTML and Markdown report.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from .documents import report
    from .files.outputs import check_folder
    from .specs import scenarios

    check_folder(Path(ns.out))
    for name in ns.scenario or ():
        scenarios.load(name)  # fail early, before any work, on a bad scenario
    written = report.write(Path(ns.out), ns.scenario, quiet=ns.quiet)
    sys.stdout.write("written:\n" + "\n".join(f"  {p}" for p in written) + "\n")


def _close_dask(client, cluster) -> None:
    """Close the sweep's Dask client and local cluster; a slow shutdown does not fail the command.

    The results are in the parent by now (and chunk files on disk), so a cluster that does not
    close in time under load (distributed's close raises TimeoutError then) is left to exit with
    this process instead of turning a finished sweep into a traceback.
    """
    for closable in (client, cluster):
        if closable is None:
            continue
        try:
            closable.close(timeout=30)
        except (TimeoutError, OSError, RuntimeError):
            pass


def cmd_sweep(ns) -> None:
    """``invpend sweep``: run a sweep file (threads or a Dask cluster) and summarise it.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    if ns.schema:
        from .files.outputs import dumps
        from .specs.sweep_spec import json_schema

        sys.stdout.write(dumps(json_schema()))
        return
    from .sim import sweeps

    if ns.list:
        for name, path in sweeps.shipped().items():
            data, _ = sweeps.load_spec(path)
            sys.stdout.write(f"{name:<12} {data.get('description', '')}\n")
        return
    if ns.spec is None:
        from .errors import InputFileError

        raise InputFileError("sweep needs a spec file or name (see invpend sweep --list)")
    sweeps.check_client_args(ns.workers, ns.scheduler)
    from .files.outputs import check_folder

    check_folder(Path(ns.out))
    data, name = sweeps.load_spec(ns.spec)
    job = sweeps.plan(data, name)
    fmt = ns.format or ("parquet" if job.runs > sweeps.CSV_MAX or ns.resume else "csv")
    if fmt == "csv" and job.runs > sweeps.CSV_MAX:
        raise InvpendError(f"a sweep of {job.runs} runs (over {sweeps.CSV_MAX}) writes Parquet: --format parquet")
    if ns.chunk is not None and ns.chunk < 1:
        raise InvpendError(f"--chunk must be >= 1, got {ns.chunk}")
    if ns.resume and fmt != "parquet":
        raise InvpendError("--resume continues a Parquet sweep: --format parquet")
    folder = None
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise InvpendError("--format parquet needs pyarrow: pip install 'invpend[parquet]'") from None
        folder = Path(ns.out) / sweeps.RESULTS
        if Path(ns.out).exists() and not Path(ns.out).is_dir():
            raise InvpendError(f"--out {ns.out!r} exists and is not a folder")
    import matplotlib

    matplotlib.use("Agg")
    from tqdm import tqdm

    from .files import outputs
    from .plotting import sweeps as psw

    client = cluster = None
    if ns.workers is not None or ns.scheduler is not None:
        try:
            import logging

            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise InvpendError("--workers and --scheduler need Dask: pip install 'invpend[dask]'") from None
        try:
            if ns.scheduler is not None:
                client = Client(ns.scheduler, timeout=10)
            else:
                # On 127.0.0.1 only.  No dashboard; the scheduler's HTTP server (health, metrics), which it
                # starts anyway, on a free port of 127.0.0.1 rather than 8787 (taken: a warning).
                # distributed's own log lines stay off the terminal: at close under load a worker slow to exit
                # is "still alive after 4.0 seconds, killing", and one whose scheduler closed first logs its
                # failed heartbeat as an ERROR with a traceback.  A chunk that fails still fails the sweep:
                # its exception comes back through its future.
                # The workers ignore SIGINT (sim/_dask_worker.py): the terminal's Ctrl-C reaches the whole
                # process group, and the command alone stops the sweep (keeps what finished, exit 130).
                cluster = LocalCluster(
                    n_workers=ns.workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                    silence_logs=logging.CRITICAL,
                    preload=["invpend.sim._dask_worker"],
                )
                client = Client(cluster)
        except (OSError, ValueError, TimeoutError) as exc:
            raise InvpendError(f"cannot reach the Dask scheduler {ns.scheduler!r}: {exc}") from None
    try:
        with tqdm(
            total=job.runs,
            unit="run",
            desc=job.spec_name,
            file=sys.stderr,
            disable=ns.quiet or not sys.stderr.isatty(),
        ) as bar:
            result = sweeps.run(
                job, progress=bar, client=client, folder=folder, resume=ns.resume, spec_data=data, chunk=ns.chunk
            )
        if result.interrupted and not result.finished:
            raise KeyboardInterrupt  # nothing finished: nothing to keep
    finally:
        _close_dask(client, cluster)
    summary = sweeps.summarize(result)
    figure = {"roa": psw.roa_figure, "robustness": psw.robustness_figure, "gains": psw.gains_figure}[job.kind]
    writers = {"summary.json": outputs.json_writer(summary)}
    if folder is None:
        writers = {"results.csv": lambda path: sweeps.write_csv(result, path)} | writers
    if result.finished:
        writers[f"{job.kind}.png"] = outputs.figure_writer(lambda: figure(result, summary))
    written = outputs.write_all(Path(ns.out), writers)
    if folder is not None:
        written.insert(0, folder)
    text = sweeps.format_summary(summary)
    _emit(ns, summary, text + "\nwritten:\n" + "\n".join(f"  {p}" for p in written))
    if result.interrupted:  # what finished is kept; the exit status still says Ctrl-C
        more = "; --resume runs the rest" if folder is not None else ""
        sys.stderr.write(f"invpend: interrupted: kept the {result.finished} of {job.runs} runs that finished{more}\n")
        return INTERRUPTED


def cmd_mpc_study(ns) -> None:
    """``invpend mpc-study``: compare the MPC, NMPC and trajectory-tracking controllers.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from .design.mpc import require

    require("osqp")
    require("casadi")
    import matplotlib

    matplotlib.use("Agg")
    from .documents import mpc_study as st
    from .files import outputs
    from .plotting import mpc as pm
    from .specs import scenarios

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
    _emit(ns, summary, "\n".join(lines) + "\nwritten:\n" + "\n".join(f"  {p}" for p in written))


def cmd_export_gains(ns) -> None:
    """``invpend export-gains``: write a scenario's gains as JSON or a C header.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from .files import export, outputs
    from .specs import scenarios

    data = export.gains(scenarios.load(ns.scenario))
    text = export.c_header(data) if ns.format == "c" else outputs.dumps(data)
    if ns.out is None:
        sys.stdout.write(text)
    else:
        sys.stderr.write(f"written: {outputs.write_file(Path(ns.out), text)}\n")


def cmd_studio(ns) -> None:
    """``invpend studio``: serve the browser studio on this machine.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from .studio import serve

    serve(host=ns.host, port=ns.port, scenario=ns.scenario, show=not ns.no_show)  # Ctrl-C: main's one line, 130


def cmd_identify(ns) -> None:
    """``invpend identify``: fit the parameters to measured experiments.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from .errors import ModelError
    from .identify import data, fit, report
    from .params import MOTOR_NAMES, build_motor, parse_assignments

    opts = _options(ns)
    if opts.matrices is not None or opts.input == "acceleration" or opts.convention != "problem4":
        raise ModelError("identify fits physical parameters: no --matrices, --input acceleration or --convention")
    experiments = data.read_all(ns.experiments)
    names = tuple(n.strip() for n in ns.fit.split(",") if n.strip())
    fixed = parse_assignments(ns.fix, "--fix")
    mech = {k: v for k, v in opts.overrides.items() if k not in MOTOR_NAMES}
    from .params import build_params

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
        from .files import outputs
        from .plotting import identification as pid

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
    _emit(ns, summary, text)


def tune_run(ns) -> int:
    """``invpend tune`` (issue 28's command, :mod:`invpend.tune.command`).

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        The exit status.
    """
    from .tune.command import run

    return run(ns)


COMMANDS = {
    "tune": tune_run,
    "studio": cmd_studio,
    "identify": cmd_identify,
    "sweep": cmd_sweep,
    "report": cmd_report,
    "animate": cmd_animate,
    "export-gains": cmd_export_gains,
    "derive": cmd_derive,
    "simulate": cmd_simulate,
    "mpc-study": cmd_mpc_study,
    "diagram": cmd_diagram,
    "model": cmd_model,
    "lqr": cmd_lqr,
    "pid": cmd_pid,
    "reproduce": cmd_reproduce,
}


#: the exit status of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it)
INTERRUPTED = 130


def main(argv: list[str] | None = None) -> int:
    """Run one command: 0 done, 2 a user error (one line), 130 interrupted (one line).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``invpend``; ``sys.argv[1:]`` when None.

    Returns
    -------
    int
        The exit status.
    """
    import os
    import warnings

    if "numpy" not in sys.modules:
        # the commands' linear algebra is 4x4 to a few hundred: BLAS threads only cost (OpenBLAS's
        # spin while waiting for work: 0.27 s of CPU in `simulate lqr`, taken from its figure processes)
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    try:
        with warnings.catch_warnings(record=True) as caught:
            # numerical warnings (overflow in scipy, a failed QZ iteration) are not shown: a user
            # error gets its one line, a finished command a one-line note that they happened
            warnings.simplefilter("always")
            ns = parser().parse_args(argv)
            status = COMMANDS[ns.command](ns) or 0
    except InvpendError as exc:
        sys.stderr.write(f"invpend: error: {exc}\n")
        return 2
    except KeyboardInterrupt:  # Ctrl-C: the writers have removed their temporary files
        sys.stderr.write("invpend: interrupted\n")
        return INTERRUPTED
    except SystemError as exc:
        # Ctrl-C while a numba-compiled call runs: the interrupt surfaces when the call returns, and
        # CPython reports it as "returned a result with an exception set", the KeyboardInterrupt its cause
        if not isinstance(exc.__cause__ or exc.__context__, KeyboardInterrupt):
            raise
        sys.stderr.write("invpend: interrupted\n")
        return INTERRUPTED
    except BrokenPipeError:  # the reader went away (invpend ... | head): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    numeric = [w for w in caught if issubclass(w.category, RuntimeWarning | UserWarning)]
    if numeric and status == 0:
        first = numeric[0]
        sys.stderr.write(
            f"invpend: note: {len(numeric)} numerical warning(s) while computing; first: "
            f"{first.category.__name__}: {str(first.message).splitlines()[0]}\n"
        )
    if argv is None:  # the process ends next: its last collection would walk every object the
        import gc  # imports made (about 0.1 s after numba and scipy), for nothing

        gc.freeze()
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
