"""Which files a scenario run writes: decided here, once.

``invpend simulate`` writes every :class:`Output` of :func:`outputs`; the
report shows the figures marked ``in_report``, with the same captions.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable


@dataclasses.dataclass(frozen=True)
class Output:
    """One file of a run: its name, what it shows, how to make it.

    ``make`` returns the text (kind "text"), the JSON-ready data ("json") or
    the matplotlib figure ("figure").

    Parameters
    ----------
    name : str
        File name in the result folder.
    caption : str
        What it shows (the report's caption).
    kind : {"text", "json", "figure"}
        What ``make`` returns.
    make : callable
        Makes the content, only when written.
    in_report : bool
        Whether the report shows it.
    tight : bool
        Crop a figure to its drawn content.
    """

    name: str
    caption: str
    kind: str
    make: Callable[[], object]
    in_report: bool = False
    tight: bool = False


def outputs(result, summary: dict | None = None) -> list[Output]:
    """The files of a :class:`invpend.sim.runner.Run`, in the order written (``summary`` if computed).

    Parameters
    ----------
    result : invpend.sim.runner.Run
        The finished run.
    summary : dict, optional
        Its summary if already computed (else ``summary.json`` computes it).

    Returns
    -------
    list of Output
        ``trajectory.csv``, ``summary.json``, the figures and the diagram that apply.
    """
    from ..plotting import simulation as psim
    from ..plotting.diagram import diagram_figure

    sc, tr = result.scenario, result.trajectory
    name = sc.name
    diagram = _once(lambda: diagram_figure(sc.loop, name, design=sc.design))  # one figure, PNG and SVG
    out = [
        Output("trajectory.csv", "t, every state by name, controller states, u, d", "text", result.csv),
        Output("summary.json", "the summary", "json", (lambda: summary) if summary is not None else result.summary),
        Output(
            "response.png",
            f"{name}: the nonlinear closed loop" if sc.loop.plant == "nonlinear" else f"{name}: the closed loop",
            "figure",
            lambda: psim.trajectory_figure(tr, name),
            in_report=True,
        ),
        Output("diagram.png", f"{name}: block diagram", "figure", diagram, tight=True),
        Output("diagram.svg", f"{name}: block diagram", "figure", diagram, tight=True),
    ]
    if hasattr(tr, "solver_csv"):  # an optimiser in the sampled loop: its record per sample
        out.append(
            Output(
                "solver.csv", "per sample: time, command, solver status, solve and step times", "text", tr.solver_csv
            )
        )
    if result.caught_pair is not None:
        out.append(
            Output(
                "caught_angle.png",
                f"{name}: just inside and just outside the largest caught angle",
                "figure",
                lambda: psim.caught_angle_figure(*result.caught_pair, result.max_caught_angle, name),
            )
        )
    if tr.loop.controller.kind == "observer-feedback":
        make = lambda: psim.estimate_figure(tr, name)  # noqa: E731
        out.append(Output("estimate.png", f"{name}: true and estimated states", "figure", make))
    if result.tracking is not None:
        out.append(
            Output(
                "tracking.png",
                f"{name}: tracking by each method",
                "figure",
                lambda: psim.tracking_figure(result.tracking, name),
            )
        )
    if result.sample_time is not None:
        out.append(
            Output(
                "sample_time.png",
                f"{name}: the emulated LQR as the sample time grows",
                "figure",
                lambda: psim.sample_time_figure(result.sample_time, name),
            )
        )
    if result.linear is not None:
        out.append(
            Output(
                "compare.png",
                f"{name}: linear versus nonlinear plant",
                "figure",
                lambda: psim.comparison_figure(tr, result.linear, name),
                in_report=True,
            )
        )
    return out


def writers(items: list[Output]) -> dict:
    """The all-or-nothing writers of :mod:`invpend.files.outputs` for these outputs.

    Parameters
    ----------
    items : list of Output
        The outputs.

    Returns
    -------
    dict of str to callable
        File name to ``write(path)``, for :func:`invpend.files.outputs.write_all`.
    """
    from . import outputs as files

    made = {}
    for o in items:
        if o.kind == "text":
            made[o.name] = files.text_writer(o.make())
        elif o.kind == "json":
            made[o.name] = files.json_writer(o.make())
        else:
            made[o.name] = files.figure_writer(o.make, tight=o.tight)
    return made


def _once(make: Callable[[], object]) -> Callable[[], object]:
    cache: list = []

    def get():
        if not cache:
            cache.append(make())
        return cache[0]

    return get
