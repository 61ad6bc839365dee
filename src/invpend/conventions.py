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
    states : tuple of str
        State names in order.
    outputs : tuple of str
        Measured outputs, each one of ``states``.
    from_canonical : ndarray, shape (4, 4)
        ``z_self = from_canonical @ z_problem4`` (a signed permutation).
    angle : str
        Name of the pendulum angle state.
    angle_sign : int
        +1 if a positive angle leans towards +x, -1 if towards -x.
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
    try:
        return CONVENTIONS[name]
    except KeyError:
        raise ModelError(f"unknown convention {name!r}; known: {', '.join(CONVENTIONS)}") from None


def convert_state(z: np.ndarray, src: Convention, dst: Convention) -> np.ndarray:
    """Convert state vector(s) ``z`` (last axis = state) from ``src`` to ``dst``."""
    T = dst.from_canonical @ src.to_canonical
    return np.asarray(z, dtype=float) @ T.T
