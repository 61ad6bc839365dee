"""Which files a scenario run writes: decided here, once.

``invpend simulate`` writes every :class:`Output` of :func:`outputs`; the
report shows the figures marked ``in_report``, with the same captions.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from ..plotting.diagram import gains_shown
from ..plotting.renderer import Plot
from . import outputs as files


@dataclasses.dataclass(frozen=True)
class Output:
    """One file of a run: its name, what it shows, how to make it.

    ``make`` returns the text (kind "text"), the JSON-ready data ("json") or
    the matplotlib figure ("figure": a :class:`invpend.plotting.renderer.Plot`, which the
    figure process can be sent).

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


def scenario_outputs(scenario) -> list[Output]:
    """The files that depend on the scenario alone (the block diagram, PNG and SVG of one figure):
    known, and drawn, before the loop has run.

    Parameters
    ----------
    scenario : invpend.app.scenarios.Scenario
        The scenario as loaded (its loop and design record).

    Returns
    -------
    list of Output
        ``diagram.png`` and ``diagram.svg``.
    """
    # the boxes' contents as plain values: a design record may hold python-control systems
    gains = gains_shown(scenario.loop, scenario.design)
    diagram = Plot("diagram", "diagram_figure", (scenario.loop, scenario.name), {"gains": gains})
    return [
        Output("diagram.png", f"{scenario.name}: block diagram", "figure", diagram, tight=True),
        Output("diagram.svg", f"{scenario.name}: block diagram", "figure", diagram, tight=True),
    ]


def outputs(result, summary: dict | None = None) -> list[Output]:
    """The files of a :class:`invpend.app.runner.Run`, in the order written (``summary`` if computed).

    Parameters
    ----------
    result : invpend.app.runner.Run
        The finished run.
    summary : dict, optional
        Its summary if already computed (else ``summary.json`` computes it).

    Returns
    -------
    list of Output
        ``trajectory.csv``, ``summary.json``, the figures and the diagram that apply.
    """
    sc, tr = result.scenario, result.trajectory
    name = sc.name
    out = [
        Output("trajectory.csv", "t, every state by name, controller states, u, d", "text", result.csv),
        Output("summary.json", "the summary", "json", (lambda: summary) if summary is not None else result.summary),
        Output(
            "response.png",
            f"{name}: the nonlinear closed loop" if sc.loop.plant == "nonlinear" else f"{name}: the closed loop",
            "figure",
            Plot("simulation", "trajectory_figure", (tr, name)),
            in_report=True,
        ),
        *scenario_outputs(sc),
    ]
    if hasattr(tr, "solver_csv"):  # an optimiser in the sampled loop: its record per sample
        out += [
            Output(
                "solver.csv",
                "per sample: time, command, solver status, solve and step times, slack, iterations",
                "text",
                tr.solver_csv,
            ),
            Output(
                "solver.png",
                f"{name}: solve times against the sample time, real-time margin, iterations and status",
                "figure",
                Plot("mpc", "solver_figure", (tr, name)),
                in_report=True,
            ),
            Output(
                "constraints.png",
                f"{name}: force and cart position against their limits",
                "figure",
                Plot("mpc", "constraint_trace_figure", ({name: tr},), {"title": f"{name}: constraint satisfaction"}),
                in_report=True,
            ),
        ]
    if result.caught_pair is not None:
        out.append(
            Output(
                "caught_angle.png",
                f"{name}: just inside and just outside the largest caught angle",
                "figure",
                Plot("simulation", "caught_angle_figure", (*result.caught_pair, result.max_caught_angle, name)),
            )
        )
    if tr.loop.controller.kind == "observer-feedback":
        make = Plot("simulation", "estimate_figure", (tr, name))
        out.append(Output("estimate.png", f"{name}: true and estimated states", "figure", make))
    if result.tracking is not None:
        out.append(
            Output(
                "tracking.png",
                f"{name}: tracking by each method",
                "figure",
                Plot("simulation", "tracking_figure", (result.tracking, name)),
            )
        )
    if result.sample_time is not None:
        out.append(
            Output(
                "sample_time.png",
                f"{name}: the emulated LQR as the sample time grows",
                "figure",
                Plot("simulation", "sample_time_figure", (result.sample_time, name)),
            )
        )
    if result.linear is not None:
        out.append(
            Output(
                "compare.png",
                f"{name}: linear versus nonlinear plant",
                "figure",
                Plot("simulation", "comparison_figure", (tr, result.linear, name)),
                in_report=True,
            )
        )
    return out


def writers(items: list[Output], renderer=None) -> dict:
    """The all-or-nothing writers of :mod:`invpend.writers.outputs` for these outputs.

    With a :class:`invpend.plotting.renderer.Renderer` the figures are sent to it first (outputs
    sharing one ``make`` are one figure saved in each format), so that they are drawn while
    the text files are made here; without one they are drawn when written.

    Parameters
    ----------
    items : list of Output
        The outputs.
    renderer : invpend.plotting.renderer.Renderer, optional
        Where the figures are drawn.

    Returns
    -------
    dict of str to callable
        File name to ``write(path)``, for :func:`invpend.writers.outputs.write_all`.
    """
    figures: dict[int, list[Output]] = {}
    for o in items:
        if o.kind == "figure":
            figures.setdefault(id(o.make), []).append(o)
    made = {}
    for group in figures.values():
        if renderer is None:
            make = _once(group[0].make)
            made |= {o.name: files.figure_writer(make, tight=o.tight) for o in group}
        else:
            formats = [(o.name.rsplit(".", 1)[-1], o.tight) for o in group]
            job = renderer.submit(group[0].make, formats, key=tuple(o.name for o in group))
            made |= {o.name: job.writer(i) for i, o in enumerate(group)}
    for o in items:
        if o.kind == "text":
            made[o.name] = files.text_writer(o.make())
        elif o.kind == "json":
            made[o.name] = files.json_writer(o.make())
    return {o.name: made[o.name] for o in items}


def _once(make: Callable[[], object]) -> Callable[[], object]:
    cache: list = []

    def get():
        if not cache:
            cache.append(make())
        return cache[0]

    return get
