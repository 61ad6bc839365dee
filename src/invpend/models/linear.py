"""Linear models about the upright equilibrium, as python-control ``StateSpace``.

The matrices come from the closed forms of seed 000 eq. 9/10 (with friction b,
any inertia I), written in the ``problem4`` convention and converted to the
requested one.  They are the Jacobian of
:func:`invpend.models.nonlinear.state_derivative` at upright, which the tests
check by finite differences; where seed 001 prints something else (its damped
"general form"), the physics here wins: see invpend/data/seed-errata.md.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from .. import conventions as conv
from ..errors import ModelError
from ..params import Motor, Params
from .nonlinear import INPUTS

if TYPE_CHECKING:
    import control

#: Problem 4's matrices exactly as printed in seed 001 (state [theta, theta_dot, x, x_dot]).
PROBLEM4_A = np.array(
    [
        [0.0, 1.0, 0.0, 0.0],
        [41.63, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [-0.6099, 0.0, 0.0, 0.0],
    ]
)
PROBLEM4_B = np.array([[0.0], [-2.7584], [0.0], [0.6898]])
PROBLEM4_C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
PROBLEM4_D = np.zeros((2, 1))

INPUT_NAMES = {"force": "F", "acceleration": "a", "voltage": "V"}


@dataclasses.dataclass(frozen=True, eq=False)
class Matrices:
    """A, B, C, D with their names: what a command needs of a linear model, without python-control.

    The attribute names are ``StateSpace``'s, so code that reads a model works on either;
    :meth:`to_control` gives the ``control.StateSpace`` (importing python-control costs
    about a second, which a command that prints a Riccati solution must not pay).

    Parameters
    ----------
    A, B, C, D : ndarray
        State, input, output and feedthrough matrices, shapes (n, n), (n, p), (q, n), (q, p),
        in the units of the named signals (states [rad], [rad/s], [m], [m/s]; input [N]).
    state_labels, input_labels, output_labels : tuple of str
        Signal names, in order.
    name : str
        The model's name.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_labels: tuple[str, ...]
    input_labels: tuple[str, ...]
    output_labels: tuple[str, ...]
    name: str

    @property
    def nstates(self) -> int:
        """Number of states n."""
        return self.A.shape[0]

    @property
    def ninputs(self) -> int:
        """Number of inputs p."""
        return self.B.shape[1]

    @property
    def noutputs(self) -> int:
        """Number of outputs q."""
        return self.C.shape[0]

    def to_control(self) -> control.StateSpace:
        """The same model as a python-control ``StateSpace`` with the names (imports python-control)."""
        import control

        return control.ss(self.A, self.B, self.C, self.D, states=list(self.state_labels),
                          inputs=list(self.input_labels), outputs=list(self.output_labels), name=self.name)  # fmt: skip


def _canonical_matrices(params: Params, input: str) -> tuple[np.ndarray, np.ndarray]:
    """A, B in the problem4 state [theta, theta_dot, x, x_dot]."""
    M, m, b, l, g, c = params.M, params.m, params.b, params.l, params.g, params.c
    J = params.pivot_inertia
    ml = m * l
    if input == "force":
        # seed 000 eq. 9 with phi = -theta; Delta = I(M+m) + M m l^2; c adds -c theta'
        # to the pendulum's equation
        d = params.delta
        A = np.array(
            [
                [0.0, 1.0, 0.0, 0.0],
                [(M + m) * m * g * l / d, -(M + m) * c / d, 0.0, ml * b / d],
                [0.0, 0.0, 0.0, 1.0],
                [-(ml**2) * g / d, ml * c / d, 0.0, -J * b / d],
            ]
        )
        B = np.array([[0.0], [-ml / d], [0.0], [J / d]])
    elif input == "acceleration":
        # seed 000 eq. 7/13 for any I: (I + m l^2) phi'' = m l x'' + m g l phi
        A = np.array(
            [
                [0.0, 1.0, 0.0, 0.0],
                [ml * g / J, -c / J, 0.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [0.0, 0.0, 0.0, 0.0],
            ]
        )
        B = np.array([[0.0], [-ml / J], [0.0], [1.0]])
    else:
        raise ModelError(f"unknown input {input!r}; known: {', '.join(INPUTS)}")
    return A, B


def linearize(
    params: Params, *, convention: str = "problem4", input: str = "force", motor: Motor | None = None
) -> control.StateSpace:
    """The linear model about upright (:func:`matrices` as a ``control.StateSpace``).

    Parameters
    ----------
    params : Params
        The cart-pole (SI units).
    convention : {"problem4", "seed000"}
        State order and angle sign (:mod:`invpend.conventions`).
    input : {"force", "acceleration"}
        Force on the cart [N] (seed 000 eq. 10) or cart acceleration [m/s^2]
        (seed 000 eq. 13, derived here for any I), or ``"voltage"`` [V] with
        ``motor``: the force model of :meth:`Motor.effective` (b plus the
        back-EMF damping) with B times :attr:`Motor.force_gain`.
    motor : Motor, optional
        Needed by, and only by, the voltage input.

    Returns
    -------
    control.StateSpace
        With named states, input (``F``, ``a`` or ``V``) and outputs.
    """
    return matrices(params, convention=convention, input=input, motor=motor).to_control()


def matrices(
    params: Params, *, convention: str = "problem4", input: str = "force", motor: Motor | None = None
) -> Matrices:
    """The linear model about upright as plain arrays (see :func:`linearize`).

    Parameters
    ----------
    params : Params
        The cart-pole (SI units).
    convention : str
        State order and angle sign (:mod:`invpend.conventions`).
    input : {"force", "acceleration", "voltage"}
        Force [N], cart acceleration [m/s^2] or motor voltage [V] (with ``motor``).
    motor : Motor, optional
        The DC motor, for the voltage input only.

    Returns
    -------
    Matrices
        A, B, C, D with named states, input and outputs.
    """
    c = conv.get(convention)
    if input == "voltage":
        if motor is None:
            raise ModelError("the voltage input needs a motor (a [motor] table in --preset-file)")
        A0, B0 = _canonical_matrices(motor.effective(params), "force")
        B0 = B0 * motor.force_gain
    elif motor is not None:
        raise ModelError(f"a motor needs the voltage input, not {input!r}")
    else:
        A0, B0 = _canonical_matrices(params, input)
    T = c.from_canonical
    A = T @ A0 @ T.T
    B = T @ B0
    C = c.output_matrix
    D = np.zeros((C.shape[0], 1))
    return Matrices(A, B, C, D, tuple(c.states), (INPUT_NAMES[input],), tuple(c.outputs), f"cartpole_{c.name}_{input}")


def problem4_model() -> control.StateSpace:
    """Problem 4's A, B, C, D exactly as printed in seed 001."""
    return problem4_matrices().to_control()


def problem4_matrices() -> Matrices:
    """Problem 4's A, B, C, D exactly as printed in seed 001, as plain arrays."""
    return validated(
        PROBLEM4_A,
        PROBLEM4_B,
        PROBLEM4_C,
        PROBLEM4_D,
        states=list(conv.PROBLEM4.states),
        inputs=["F"],
        outputs=list(conv.PROBLEM4.outputs),
        name="problem4_printed",
    )


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _matrix(name: str, value, shape: tuple[int | None, int | None]) -> np.ndarray:
    rows = value if isinstance(value, list | tuple) else None
    flat = [] if rows is None else [v for r in rows for v in (r if isinstance(r, list | tuple) else [r])]
    if isinstance(value, np.ndarray):
        flat = list(value.ravel())
        if value.dtype.kind not in "fiu":
            flat = [None]
    elif rows is None or not all(_is_number(v) or isinstance(v, np.number) for v in flat):
        raise ModelError(f"matrix {name} must be a list of rows of numbers")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"matrix {name} must be a list of rows of numbers") from None
    if arr.ndim == 1 and name in ("B", "C", "D") and arr.size:
        arr = arr.reshape((-1, 1) if name in ("B", "D") else (1, -1))
    if arr.ndim != 2:
        raise ModelError(f"matrix {name} must be 2-D (a list of rows), got {arr.ndim}-D")
    for axis, want in enumerate(shape):
        if want is not None and arr.shape[axis] != want:
            raise ModelError(
                f"matrix {name} has shape {arr.shape[0]}x{arr.shape[1]}, "
                f"expected {'rows' if axis == 0 else 'columns'} = {want}"
            )
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"matrix {name} contains a non-finite entry")
    return arr


def from_matrices(A, B, C, D=None, *, states=None, inputs=None, outputs=None, name="explicit") -> control.StateSpace:
    """A validated ``StateSpace`` from explicit matrices, with names.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, p)
        Input matrix.
    C : array_like, shape (q, n)
        Output matrix.
    D : array_like, shape (q, p), optional
        Feedthrough; zeros by default.
    states, inputs, outputs : list of str, optional
        Signal names; ``x1..``, ``u1..`` and, for one-hot rows of C, the state measured (else
        ``y1..``) by default.
    name : str
        The model's name.

    Returns
    -------
    control.StateSpace
        The model.
    """
    return validated(A, B, C, D, states=states, inputs=inputs, outputs=outputs, name=name).to_control()


def validated(A, B, C, D=None, *, states=None, inputs=None, outputs=None, name="explicit") -> Matrices:
    """Explicit matrices, checked and named (see :func:`from_matrices`).

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, p)
        Input matrix.
    C : array_like, shape (q, n)
        Output matrix.
    D : array_like, shape (q, p), optional
        Feedthrough; zeros by default.
    states, inputs, outputs : list of str, optional
        Signal names; ``x1..``, ``u1..`` and, for one-hot rows of C, the state measured (else
        ``y1..``) by default.
    name : str
        The model's name.

    Returns
    -------
    Matrices
        The model.

    Raises
    ------
    ModelError
        For a non-numeric or non-finite entry, wrong shapes or bad names.
    """
    A = _matrix("A", A, (None, None))
    n = A.shape[0]
    if A.shape[1] != n:
        raise ModelError(f"matrix A must be square, got {A.shape[0]}x{A.shape[1]}")
    B = _matrix("B", B, (n, None))
    C = _matrix("C", C, (None, n))
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else _matrix("D", D, (C.shape[0], B.shape[1]))
    states = _names("states", states, n, "x")
    inputs = _names("inputs", inputs, B.shape[1], "u")
    if outputs is None:
        outputs = [_selected_state(row, states) or f"y{i + 1}" for i, row in enumerate(C)]
        if len(set(outputs)) != len(outputs):
            outputs = None
    outputs = _names("outputs", outputs, C.shape[0], "y")
    return Matrices(A, B, C, D, tuple(states), tuple(inputs), tuple(outputs), name)


def _names(kind: str, names, count: int, prefix: str) -> list[str]:
    if names is None:
        return [f"{prefix}{i + 1}" for i in range(count)]
    if not isinstance(names, list | tuple):
        raise ModelError(f"{kind} must be a list of {count} names, got {names!r}")
    names = list(names)
    if len(names) != count or not all(isinstance(n, str) and n for n in names):
        raise ModelError(f"{kind} must be {count} non-empty names, got {names!r}")
    if len(set(names)) != len(names):
        raise ModelError(f"{kind} names must be distinct, got {names!r}")
    return names


def _selected_state(row: np.ndarray, states: list[str]) -> str | None:
    """The state a one-hot output row measures, else None."""
    nonzero = np.flatnonzero(row)
    if len(nonzero) == 1 and row[nonzero[0]] == 1.0:
        return states[nonzero[0]]
    return None
