"""State conventions: which state comes first, which way a positive angle leans.

Written down once.  invpend computes internally in the ``problem4`` convention
and converts at the boundary.

``problem4`` (seed 001, Problem 4)
    state ``[theta, theta_dot, x, x_dot]``, output ``[theta, x]``.  ``theta`` is
    the angle of the pendulum from the upward vertical, 0 = upright, positive
    when the pendulum leans towards +x (the direction of a positive force).
    This is the sign that gives Problem 4's B = [0, -2.7584, 0, 0.6898]: a
    push to the right makes the pendulum fall back to the left.

``seed000`` (seed 000, eq. 10)
    state ``[x, x_dot, phi, phi_dot]``, output ``[x, phi]``.  Seed 000 measures
    theta from the *downward* vertical with y pointing down and writes
    theta = phi + pi, so its centre of mass is at x - l sin(phi): a positive
    ``phi`` leans towards -x, i.e. ``phi = -theta``.

``gymnasium`` (Gymnasium's ``CartPole-v1``, the ``invpend.envs`` observations)
    state ``[x, x_dot, theta, theta_dot]``, output ``[x, theta]``.  Gymnasium's
    cart-pole equations (``gymnasium/envs/classic_control/cartpole.py``) are
    the ``problem4`` equations for a uniform rod: a positive ``theta`` leans
    towards +x (the direction action 1 pushes), so only the order differs
    from ``problem4``; seed 000's ``phi`` has the opposite sign.

``x`` is the cart position [m], positive in the direction of a positive
force, in every convention.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .errors import ModelError

UNITS = {
    "theta": "rad",
    "theta_dot": "rad/s",
    "phi": "rad",
    "phi_dot": "rad/s",
    "x": "m",
    "x_dot": "m/s",
    "F": "N",
    "a": "m/s^2",
}

SYMBOLS = {
    "theta": r"$\theta$",
    "theta_dot": r"$\dot\theta$",
    "phi": r"$\varphi$",
    "phi_dot": r"$\dot\varphi$",
    "x": r"$x$",
    "x_dot": r"$\dot x$",
}


@dataclasses.dataclass(frozen=True)
class Convention:
    """A state order and angle sign.

    Attributes
    ----------
    name : str
        The convention's name (``problem4``, ``seed000``, ``gymnasium``).
    states : tuple of str
        State names in order; units from :data:`UNITS` (``theta`` [rad], ``x`` [m], ...).
    outputs : tuple of str
        Measured outputs, each one of ``states``.
    from_canonical : ndarray, shape (4, 4)
        ``z_self = from_canonical @ z_problem4`` (a signed permutation).
    angle : str
        Name of the pendulum angle state.
    angle_sign : int
        +1 if a positive angle leans towards +x, -1 if towards -x.
    description : str
        One line saying the order and the sign, for summaries.
    """

    name: str
    states: tuple[str, ...]
    outputs: tuple[str, ...]
    from_canonical: np.ndarray
    angle: str
    angle_sign: int
    description: str

    @property
    def to_canonical(self) -> np.ndarray:
        """``z_problem4 = to_canonical @ z_self``: the inverse of :attr:`from_canonical`, shape (4, 4)."""
        # a signed permutation is orthogonal
        return self.from_canonical.T

    @property
    def output_matrix(self) -> np.ndarray:
        """C selecting ``outputs`` from ``states``."""
        C = np.zeros((len(self.outputs), len(self.states)))
        for row, name in enumerate(self.outputs):
            C[row, self.states.index(name)] = 1.0
        return C

    def index(self, state: str) -> int:
        """Position of a state in :attr:`states`.

        Parameters
        ----------
        state : str
            A state name of this convention.

        Returns
        -------
        int
            Its index, 0 to 3.

        Raises
        ------
        ModelError
            If this convention has no such state.
        """
        try:
            return self.states.index(state)
        except ValueError:
            raise ModelError(
                f"unknown state {state!r} in convention {self.name}; known: {', '.join(self.states)}"
            ) from None


PROBLEM4 = Convention(
    name="problem4",
    states=("theta", "theta_dot", "x", "x_dot"),
    outputs=("theta", "x"),
    from_canonical=np.eye(4),
    angle="theta",
    angle_sign=+1,
    description="state [theta, theta_dot, x, x_dot]; theta from upright, positive towards +x",
)

SEED000 = Convention(
    name="seed000",
    states=("x", "x_dot", "phi", "phi_dot"),
    outputs=("x", "phi"),
    from_canonical=np.array(
        [
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [-1.0, 0.0, 0.0, 0.0],
            [0.0, -1.0, 0.0, 0.0],
        ]
    ),
    angle="phi",
    angle_sign=-1,
    description="state [x, x_dot, phi, phi_dot]; phi = -theta, positive towards -x (seed 000)",
)

GYMNASIUM = Convention(
    name="gymnasium",
    states=("x", "x_dot", "theta", "theta_dot"),
    outputs=("x", "theta"),
    from_canonical=np.array(
        [
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
        ]
    ),
    angle="theta",
    angle_sign=+1,
    description="state [x, x_dot, theta, theta_dot]; theta from upright, positive towards +x (Gymnasium's CartPole)",
)

CONVENTIONS = {c.name: c for c in (PROBLEM4, SEED000, GYMNASIUM)}


def get(name: str) -> Convention:
    """The convention of a name.

    Parameters
    ----------
    name : str
        ``problem4``, ``seed000`` or ``gymnasium`` (a key of :data:`CONVENTIONS`).

    Returns
    -------
    Convention
        The convention.

    Raises
    ------
    ModelError
        For an unknown name.
    """
    try:
        return CONVENTIONS[name]
    except KeyError:
        raise ModelError(f"unknown convention {name!r}; known: {', '.join(CONVENTIONS)}") from None


def convert_state(z: np.ndarray, src: Convention, dst: Convention) -> np.ndarray:
    """Convert state vector(s) ``z`` (last axis = state) from ``src`` to ``dst``.

    Parameters
    ----------
    z : array_like, shape (..., 4)
        States in ``src``'s order and sign, components in [rad], [rad/s], [m], [m/s].
    src, dst : Convention
        The conventions to convert from and to.

    Returns
    -------
    ndarray, shape (..., 4)
        The same states in ``dst``'s order and sign.
    """
    T = dst.from_canonical @ src.to_canonical
    return np.asarray(z, dtype=float) @ T.T


def _selectors() -> dict[str, tuple[int, float]]:
    """Every state name of every convention as (index, sign) into the problem4 state."""
    out = {}
    for c in CONVENTIONS.values():
        for row, name in zip(c.from_canonical, c.states):
            i = int(np.argmax(np.abs(row)))
            if out.setdefault(name, (i, float(row[i]))) != (i, float(row[i])):  # one name, one meaning
                raise ModelError(f"state {name!r} means two different things in the conventions")
    return out


def selector(name: str) -> tuple[int, float]:
    """``(i, s)`` with state ``name`` (of any convention) = s * z[i] of the problem4 state z;
    e.g. ``selector("phi") == (0, -1.0)``: phi = -theta.

    Parameters
    ----------
    name : str
        A state name of any convention (``theta``, ``phi_dot``, ``x``, ...).

    Returns
    -------
    tuple of (int, float)
        The index into the problem4 state and the sign, +1.0 or -1.0.
    """
    try:
        return _SELECTORS[name]
    except KeyError:
        raise ModelError(f"unknown state {name!r}; known: {', '.join(_SELECTORS)}") from None


def relation(name: str) -> str:
    """The state ``name`` in problem4 terms, as text: ``relation("phi") == "phi = -theta"``.

    Parameters
    ----------
    name : str
        A state name of any convention.

    Returns
    -------
    str
        ``"<name> = [-]<problem4 state>"``.
    """
    i, s = selector(name)
    return f"{name} = {'-' if s < 0 else ''}{PROBLEM4.states[i]}"


def sign_between(a: str, b: str) -> float:
    """``s`` with a = s * b, for two names of the same physical state (``sign_between("phi", "theta") == -1``).

    Parameters
    ----------
    a, b : str
        State names of any conventions, naming the same physical state.

    Returns
    -------
    float
        +1.0 or -1.0.
    """
    (i, sa), (j, sb) = selector(a), selector(b)
    if i != j:
        raise ModelError(f"{a} and {b} are not the same state")
    return sa * sb


def state_column(z: np.ndarray, name: str) -> np.ndarray:
    """State ``name`` (of any convention) from problem4 states ``z`` (last axis = state), exactly.

    Parameters
    ----------
    z : array_like, shape (..., 4)
        Problem4 states [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
    name : str
        A state name of any convention.

    Returns
    -------
    ndarray, shape (...)
        That state, in its unit (:data:`UNITS`), sign flipped where the convention's sign differs.
    """
    i, s = selector(name)
    col = np.asarray(z)[..., i]
    return -col if s < 0 else col


def state_from_names(values: dict[str, float]) -> np.ndarray:
    """The problem4 state [theta, theta_dot, x, x_dot] from states given by name, in either
    convention (theta or phi, ...); states not named are 0.

    Parameters
    ----------
    values : dict of str to float
        Values by state name, in the state's unit: ``theta``/``phi`` [rad],
        ``theta_dot``/``phi_dot`` [rad/s], ``x`` [m], ``x_dot`` [m/s].

    Returns
    -------
    ndarray, shape (4,)
        The problem4 state.

    Raises
    ------
    ModelError
        For an unknown name, or two names of the same state.
    """
    z = np.zeros(4)
    seen: dict[int, str] = {}
    for name, v in values.items():
        if name not in _SELECTORS:
            raise ModelError(f"unknown initial state {name!r}; known: {', '.join(_SELECTORS)}")
        i, s = selector(name)
        if i in seen:
            raise ModelError(f"give {seen[i]} or {name}, not both")
        seen[i] = name
        z[i] = -v if s < 0 else v
    return z


_SELECTORS = _selectors()
