"""TOML scenario files -> :class:`Scenario`: the spec, its design and the loop that runs.

A scenario describes one closed-loop simulation: the plant (parameters and
model options), the controller and its gains or weights, the initial state,
the reference, disturbances, noise, saturation, sampling, duration and output
rate.  The file parses into a frozen :class:`~invpend.specs.scenario_spec.ScenarioSpec`
(every key checked: an unknown key, a wrong type or an out-of-range value is a
:class:`ScenarioError` naming the key), :func:`invpend.design.build.build`
designs its controller once, and the :class:`~invpend.sim.blocks.Loop` is
assembled from both.  Examples ship with the package (``invpend simulate
--list``); see ``data/scenarios/*.toml``.

In code, without a file::

    from invpend.specs.scenario_spec import LQR, InitialState, ScenarioSpec
    sc = from_spec(ScenarioSpec(controller=LQR(q_diag=(10, 1, 10, 1), r=0.1), initial=InitialState(theta=0.2)))
    sc.design.K, sc.loop  # the gain designed once; the loop to simulate from sc.z0
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..design.build import build
from ..sim.blocks import Disturbance, Loop, SwingUp
from ..specs.base import MAX_FORCE, MAX_TIME, ScenarioError, validate
from ..specs.files import package_files, read_toml
from ..specs.scenario_spec import CONTROLLERS, ScenarioSpec

if TYPE_CHECKING:  # not imported at run time: they need python-control and numba, listing scenarios does not
    from ..design.build import DesignRecord
    from ..sim.blocks import Loop

__all__ = [
    "CONTROLLERS",
    "MAX_FORCE",
    "MAX_TIME",
    "Scenario",
    "ScenarioError",
    "ScenarioSpec",
    "from_spec",
    "load",
    "package_files",
    "parse",
    "read_toml",
    "shipped",
    "spec",
]


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated scenario: its spec, its controller's design record, and the loop to run.

    ``loop`` is the :class:`invpend.sim.blocks.Loop` to run from ``z0`` for
    ``duration`` seconds; everything else is read from ``spec`` and ``design``.

    Parameters
    ----------
    spec : ScenarioSpec
        The validated file.
    design : invpend.design.build.DesignRecord
        What the controller's design computed, once.
    loop : invpend.sim.blocks.Loop
        Plant, controller, schedule and options, ready to simulate.
    """

    spec: ScenarioSpec
    design: DesignRecord
    loop: Loop

    @property
    def name(self) -> str:
        """The scenario's name (the file's, or its stem)."""
        return self.spec.name

    @property
    def description(self) -> str:
        """The file's one-paragraph description."""
        return self.spec.description

    @property
    def z0(self) -> np.ndarray:
        """Initial state, problem4 order [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]]."""
        return self.spec.initial.z0()

    @property
    def duration(self) -> float:
        """Simulated time [s]."""
        return self.spec.simulation.duration

    @property
    def output_dt(self) -> float:
        """Output interval of the trajectory [s]."""
        return self.spec.simulation.output_dt

    @property
    def rtol(self) -> float:
        """Relative tolerance of the integrator."""
        return self.spec.simulation.rtol

    @property
    def atol(self) -> float:
        """Absolute tolerance of the integrator (in the states' units)."""
        return self.spec.simulation.atol

    @property
    def design_params(self):
        """The :class:`invpend.params.Params` the controller was designed on (may differ from the plant's)."""
        return self.design.design_params

    @property
    def analysis(self):
        """The file's ``[analysis]`` table: which studies to run besides the simulation."""
        return self.spec.analysis

    def replace(self, **changes) -> Scenario:
        """A copy with some of ``spec``, ``design``, ``loop`` replaced (not designed again).

        Parameters
        ----------
        **changes : object
            New values by field name.

        Returns
        -------
        Scenario
            The copy.
        """
        return dataclasses.replace(self, **changes)


def spec(data: dict, *, name: str = "scenario") -> ScenarioSpec:
    """The scenario spec of ``data`` (the parsed TOML), validated; ``name`` if the file names none.

    Parameters
    ----------
    data : dict
        The parsed TOML.
    name : str
        The scenario's name if ``data`` has none.

    Returns
    -------
    ScenarioSpec
        The validated spec.

    Raises
    ------
    ScenarioError
        Naming the first bad key.
    """
    if isinstance(data, dict) and "name" not in data:
        data = {"name": name, **data}
    return validate(ScenarioSpec, data, top="the scenario")


def from_spec(s: ScenarioSpec) -> Scenario:
    """Design the controller of ``s`` and assemble its loop.

    Parameters
    ----------
    s : ScenarioSpec
        A validated scenario spec.

    Returns
    -------
    Scenario
        The spec with its controller, design record and loop.
    """
    ctrl, record = build(s)
    loop = Loop(
        params=s.plant.params(),
        controller=ctrl,
        input=s.plant.input,
        plant=s.plant.model,
        u_max=s.u_max(),
        sample_time=s.sampling.time,
        delay=s.sampling.delay,
        disturbances=tuple(Disturbance(**d.model_dump()) for d in s.disturbance),
        reference=s.reference.schedule(),
        noise_std=s.noise.std(),
        noise_seed=s.noise.seed,
        theta_limit=s.theta_limit(),
        x_limit=s.x_limit(),
        swing_up=SwingUp(**record.swing_up) if record.swing_up is not None else None,
        motor=record.motor,
    )
    return Scenario(s, record, loop)


def parse(data: dict, *, name: str = "scenario") -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML), design it and build its loop.

    Parameters
    ----------
    data : dict
        The parsed TOML.
    name : str
        The scenario's name if ``data`` has none.

    Returns
    -------
    Scenario
        The spec, its design record and its loop.
    """
    return from_spec(spec(data, name=name))


def shipped() -> dict[str, Path]:
    """The example scenarios shipped with invpend, by name."""
    return package_files("scenarios")


def load(path_or_name: str | Path) -> Scenario:
    """Load a scenario file, or a shipped scenario by name.

    Parameters
    ----------
    path_or_name : str or pathlib.Path
        A TOML file, or a name from :func:`shipped`.

    Returns
    -------
    Scenario
        The spec, its design record and its loop.

    Raises
    ------
    ScenarioError
        With the file's name and the first problem.
    """
    data, path = read_toml(path_or_name, shipped(), "scenario", "shipped scenarios")
    if not isinstance(data.get("controller"), dict) or "type" not in data["controller"]:
        # an empty file (or one with only a name) would otherwise run a default LQR from rest
        raise ScenarioError(
            f"{path.name}: a scenario must say at least its controller: [controller] type = "
            f"one of {', '.join(CONTROLLERS)}"
        )
    try:
        return parse(data, name=path.stem)
    except ScenarioError as exc:
        raise ScenarioError(f"{path.name}: {exc}") from None
