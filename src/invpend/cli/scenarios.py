"""The scenario commands: ``simulate``, ``diagram``, ``animate``, ``report``, ``export-gains``, ``studio``."""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InputFileError
from . import common


def cmd_simulate(ns) -> None:
    """``invpend simulate``: run a scenario and write its result folder.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    if ns.schema:
        from ..specs.scenario_spec import json_schema
        from ..writers.outputs import dumps

        sys.stdout.write(dumps(json_schema()))
        return
    if ns.list:
        from ..app import scenarios

        shipped = scenarios.shipped()
        for name in shipped:  # the descriptions only: no need to design every controller
            data, _ = scenarios.read_toml(name, shipped, "scenario", "shipped scenarios")
            sys.stdout.write(f"{name:<18} {data.get('description', '')}\n")
        return
    if ns.scenario is None:
        raise InputFileError("simulate needs a scenario file or name (see invpend simulate --list)")
    from ..plotting.renderer import Renderer
    from ..writers import outputs, run_outputs

    out = None if ns.out is None else Path(ns.out)
    if out is not None:
        outputs.check_folder(out)
    # the figures are drawn in other processes, forked before anything heavy is imported here
    # (matplotlib is imported there) while this one imports numba and runs the loop; the block
    # diagram, known from the scenario, goes first
    with Renderer.start() as renderer:
        from ..app import runner, scenarios

        scenario = scenarios.load(ns.scenario)
        if out is None:  # the scenario's own folder: not ./out, where `invpend reproduce` writes
            out = outputs.default_folder(scenario.name)
            outputs.check_folder(out)
        run_outputs.writers(run_outputs.scenario_outputs(scenario), renderer)
        result = runner.run(scenario)
        summary = result.summary()
        written = outputs.write_all(out, run_outputs.writers(run_outputs.outputs(result, summary), renderer))
    text = runner.format_summary(result, summary)
    common.emit(ns, summary, text + "\nwritten:\n" + "\n".join(f"  {p}" for p in written))


def cmd_diagram(ns) -> None:
    """``invpend diagram``: draw a scenario's closed loop as a block diagram.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    import matplotlib

    matplotlib.use("Agg")
    from ..app import scenarios
    from ..plotting.diagram import diagram_figure
    from ..writers import outputs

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
    from ..app import scenarios
    from ..plotting.animation import animate
    from ..sim.loop import simulate
    from ..writers import outputs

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
    from ..app import scenarios
    from ..documents import report
    from ..writers.outputs import check_folder

    check_folder(Path(ns.out))
    for name in ns.scenario or ():
        scenarios.load(name)  # fail early, before any work, on a bad scenario
    written = report.write(Path(ns.out), ns.scenario, quiet=ns.quiet)
    sys.stdout.write("written:\n" + "\n".join(f"  {p}" for p in written) + "\n")


def cmd_export_gains(ns) -> None:
    """``invpend export-gains``: write a scenario's gains as JSON or a C header.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    from ..app import scenarios
    from ..writers import export, outputs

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
    from ..studio import serve

    serve(host=ns.host, port=ns.port, scenario=ns.scenario, show=not ns.no_show)  # Ctrl-C: main's one line, 130
