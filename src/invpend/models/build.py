"""One place that turns model options into a model."""

from __future__ import annotations

import dataclasses
import functools
from typing import TYPE_CHECKING

import numpy as np

from .. import conventions as conv
from .. import readers
from ..errors import ModelError
from ..params import MOTOR_NAMES, Motor, Params, build_motor, build_params
from . import linear

if TYPE_CHECKING:
    import control


@dataclasses.dataclass(frozen=True)
class ModelOptions:
    """The model options every CLI command shares.

    Parameters
    ----------
    preset : str
        Parameter preset (a key of :data:`invpend.params.PRESETS`).
    overrides : dict of str to float
        ``--set`` values: parameters M m b l I g c, and motor constants R Kt Ke N r with
        ``input="voltage"``, in SI units.
    pendulum : str
        ``inertia``, ``point-mass`` or ``uniform-rod`` (:func:`invpend.params.with_pendulum`).
    convention : str
        State convention of the model (:mod:`invpend.conventions`).
    input : str
        ``force`` [N], ``acceleration`` [m/s^2] or ``voltage`` [V] (needs a motor).
    matrices : str or None
        ``problem4`` (seed 001's A, B, C, D as printed) or a TOML/JSON file of matrices; None to
        linearise the parameters.
    preset_file : str or None
        A preset TOML (as ``invpend identify`` writes) applied after the preset.
    """

    preset: str = "problem4"
    overrides: dict[str, float] = dataclasses.field(default_factory=dict)
    pendulum: str = "inertia"
    convention: str = "problem4"
    input: str = "force"
    matrices: str | None = None
    preset_file: str | None = None


@dataclasses.dataclass(frozen=True)
class Model:
    """A linear model and where it came from (``params`` is None for explicit matrices).

    ``lin`` holds the plain arrays; ``sys`` is the same model as a ``control.StateSpace``,
    made (and python-control imported) the first time it is asked for.

    Parameters
    ----------
    lin : invpend.models.linear.Matrices
        A, B, C, D with state, input and output names.
    params : Params or None
        The parameters it was linearised from.
    options : ModelOptions
        The options that built it.
    source : str
        Where it came from, one line for summaries.
    motor : Motor or None
        The DC motor of a voltage-input model.
    """

    lin: linear.Matrices
    params: Params | None
    options: ModelOptions
    source: str
    motor: Motor | None = None

    @functools.cached_property
    def sys(self) -> control.StateSpace:
        """The model as a python-control ``StateSpace``, with named signals (built once)."""
        return self.lin.to_control()


def convert(sys: linear.Matrices, dst: str) -> linear.Matrices:
    """Re-express a model whose states are a known convention's in ``dst``.

    Parameters
    ----------
    sys : invpend.models.linear.Matrices
        A model whose state names are one convention's states, in order.
    dst : str
        The convention to express it in.

    Returns
    -------
    invpend.models.linear.Matrices
        The model in ``dst``'s state order and angle sign; the standard outputs [angle, x] are
        renamed, other outputs kept.
    """
    states = tuple(sys.state_labels)
    src = next((c for c in conv.CONVENTIONS.values() if c.states == states), None)
    if src is None:
        raise ModelError(f"states {', '.join(states)} are not a known convention's; cannot convert")
    target = conv.get(dst)
    T = target.from_canonical @ src.to_canonical
    C, D = np.asarray(sys.C), np.asarray(sys.D)
    standard = C.shape == src.output_matrix.shape and np.array_equal(C, src.output_matrix) and not D.any()
    if standard:  # the convention's own measurements [angle, x]: name them in the new convention
        C, outputs = target.output_matrix, list(target.outputs)
    else:  # the user's measurements, unchanged, in the new state coordinates
        C, outputs = C @ T.T, list(sys.output_labels)
    return linear.Matrices(T @ np.asarray(sys.A) @ T.T, T @ np.asarray(sys.B), C, D, tuple(target.states),
                           tuple(sys.input_labels), tuple(outputs), f"{sys.name}_{target.name}")  # fmt: skip


def build(options: ModelOptions) -> Model:
    """Model from options: explicit matrices, or linearised parameters.

    Parameters
    ----------
    options : ModelOptions
        The model options.

    Returns
    -------
    Model
        The linear model with its source.

    Raises
    ------
    ModelError
        For options that contradict each other (matrices with ``--set``, a voltage input without
        a motor, ...).
    """
    if options.matrices is not None:
        extra = options.overrides or options.preset_file or options.pendulum != "inertia"
        if extra or options.input != "force":
            raise ModelError(
                "--matrices gives the model itself; it cannot be combined with "
                "--set, --preset-file, --pendulum or --input"
            )
        if options.matrices == "problem4":
            sys = linear.problem4_matrices()
            if options.convention != "problem4":
                sys = convert(sys, options.convention)
            return Model(sys, None, options, "Problem 4's A, B, C, D as printed in seed 001")
        data = readers.load_matrices(options.matrices)
        sys = linear.validated(
            data["A"],
            data["B"],
            data["C"],
            data.get("D"),
            states=data.get("states"),
            inputs=data.get("inputs"),
            outputs=data.get("outputs"),
        )
        if options.convention != "problem4":
            sys = convert(sys, options.convention)
        return Model(sys, None, options, f"matrices from {options.matrices}")
    mech = {k: v for k, v in options.overrides.items() if k not in MOTOR_NAMES}
    params = build_params(options.preset, mech, options.pendulum, options.preset_file)
    motor = None
    if options.input == "voltage":
        motor = build_motor(options.preset_file, {k: v for k, v in options.overrides.items() if k in MOTOR_NAMES})
        if motor is None:
            raise ModelError("--input voltage needs a motor: a [motor] table (R, Kt, Ke, N, r) in --preset-file")
    elif len(mech) != len(options.overrides):
        raise ModelError("motor constants (R, Kt, Ke, N, r) need --input voltage")
    sys = linear.matrices(params, convention=options.convention, input=options.input, motor=motor)
    source = options.preset_file if options.preset_file else f"preset {options.preset}"
    return Model(
        sys,
        params,
        options,
        f"linearised about upright: {source}, pendulum {options.pendulum}, "
        f"{options.input} input, convention {options.convention}",
        motor,
    )
