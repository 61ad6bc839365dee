"""PID on the pendulum angle (seed 001's T1, T2) and the double PID.

Angle sign.  Seed 001's PID code builds its P_pend with a *positive*
numerator, m l s / q, which is seed 000's angle phi (positive towards -x),
while theta/F in the ``problem4`` convention has the opposite sign.  With the
seed's positive gains the loop is stable only on phi, so every PID here acts
on phi = -theta, with negative feedback u = -C(s) phi (equivalently
u = +C(s) theta).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from ..analysis import Mode, modes, stability
from ..conventions import sign_between
from ..errors import DesignError
from ..models import transfer
from ..specs.scenario_spec import CartPIDGains, PIDGains
from . import controllers

# the defaults are the scenario file's (typed once, in its spec)
_ANGLE, _CART = PIDGains(), CartPIDGains()

if TYPE_CHECKING:
    import control

ANGLE_NOTE = (
    "the PID acts on phi = -theta (seed 000's sign, positive leaning towards -x), "
    "with negative feedback u = -C(s) phi = C(s) theta"
)


@dataclasses.dataclass(frozen=True)
class PID:
    """C(s) = Kp + Ki/s + Kd s, or with a derivative filter Kd s / (tau s + 1).

    Parameters
    ----------
    kp, ki, kd : float
        Gains [N/rad, N/(rad s), N s/rad] for the angle loop.
    tau : float
        Derivative filter time constant [s]; 0 is the ideal derivative
        (improper C(s), as MATLAB's ``pid(Kp, Ki, Kd)``).
    """

    kp: float = _ANGLE.kp
    ki: float = _ANGLE.ki
    kd: float = _ANGLE.kd
    tau: float = _ANGLE.tau

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "tau"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise DesignError(f"PID gain {name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.tau < 0:
            raise DesignError(f"PID derivative filter tau must be >= 0, got {self.tau!r}")

    def describe(self) -> str:
        """``C(s) = Kp + Ki/s + Kd s`` with the numbers, as written by hand: a negative gain as
        a minus sign, a zero gain left out (``-10.5 - 3.5/s - 13.5 s``, ``80 + 20 s``)."""
        d = " s" + (f"/({self.tau:g} s + 1)" if self.tau else "")
        terms = [(v, unit) for v, unit in ((self.kp, ""), (self.ki, "/s"), (self.kd, d)) if v != 0.0]
        if not terms:
            return "C(s) = 0"
        text = f"{terms[0][0]:g}{terms[0][1]}"
        for v, unit in terms[1:]:
            text += f" {'-' if v < 0 else '+'} {abs(v):g}{unit}"
        return f"C(s) = {text}"

    def tf(self) -> control.TransferFunction:
        """C(s) as a python-control transfer function."""
        import control

        kp, ki, kd, tau = self.kp, self.ki, self.kd, self.tau
        if tau == 0.0:
            return control.tf([kd, kp, ki], [1.0, 0.0], name="C")
        # Kp + Ki/s + Kd s/(tau s + 1) over the common denominator s (tau s + 1)
        return control.tf([kd + kp * tau, kp + ki * tau, ki], [tau, 1.0, 0.0], name="C")


def _output_index(plant: control.StateSpace, names: tuple[str, ...], what: str) -> int:
    for name in names:
        if name in plant.output_labels:
            return plant.output_labels.index(name)
    raise DesignError(
        f"PID needs an output named {' or '.join(names)} ({what}); "
        f"the model's outputs are {', '.join(plant.output_labels)}"
    )


def angle_signal(plant: control.StateSpace) -> tuple[int, float]:
    """(output index, sign) such that phi = sign * y[index].

    Parameters
    ----------
    plant : control.StateSpace
        The linear single-input plant (force [N] or cart acceleration [m/s^2] input), with an
        angle output (``theta`` or ``phi``) and ``x``.

    Returns
    -------
    tuple of (int, float)
        The index of the angle output and the sign (+1.0 for phi, -1.0 for theta).
    """
    i = _output_index(plant, ("phi", "theta"), "the pendulum angle")
    return i, sign_between("phi", plant.output_labels[i])


def cart_signal(plant: control.StateSpace) -> int:
    """The index of the cart-position output ``x`` [m].

    Parameters
    ----------
    plant : control.StateSpace
        The linear single-input plant (force [N] or cart acceleration [m/s^2] input), with an
        angle output (``theta`` or ``phi``) and ``x``.

    Returns
    -------
    int
        The output index.
    """
    return _output_index(plant, ("x",), "the cart position")


@dataclasses.dataclass(frozen=True)
class AnglePID:
    """Seed 001's angle PID analysis.

    ``T1 = feedback(P_pend, C)`` (force disturbance to angle phi) and
    ``T2 = feedback(1, P_pend C) P_cart`` (force disturbance to cart
    position), unreduced exactly as the seed's MATLAB builds them, and their
    minimal forms.

    Parameters
    ----------
    pid : PID
        The controller C(s).
    P_pend : control.TransferFunction
        phi/F [rad/N] (seed 001's positive numerator m l s / q).
    P_cart : control.TransferFunction
        x/F [m/N].
    T1, T2 : control.TransferFunction
        Unreduced closed loops, force disturbance to phi [rad/N] and to x [m/N].
    T1_min, T2_min : control.TransferFunction
        Their minimal forms.
    note : str
        The angle-sign note (the PID acts on phi = -theta).
    """

    pid: PID
    P_pend: control.TransferFunction
    P_cart: control.TransferFunction
    T1: control.TransferFunction
    T2: control.TransferFunction
    T1_min: control.TransferFunction
    T2_min: control.TransferFunction
    note: str = ANGLE_NOTE

    @property
    def T1_poles(self) -> np.ndarray:
        """Poles of the minimal T1 [1/s], sorted."""
        return np.sort_complex(self.T1_min.poles())

    @property
    def T2_poles(self) -> np.ndarray:
        """Poles of the minimal T2 [1/s], sorted."""
        return np.sort_complex(self.T2_min.poles())

    @property
    def T1_stability(self) -> str:
        """:func:`invpend.analysis.stability` of T1's poles."""
        return stability(self.T1_poles)

    @property
    def T2_stability(self) -> str:
        """:func:`invpend.analysis.stability` of T2's poles."""
        return stability(self.T2_poles)

    def verdicts(self) -> dict[str, str]:
        """Plain-language stability verdicts for T1 and T2."""
        out = {"T1": _verdict("the pendulum angle", self.T1_min, self.T1_stability)}
        if self.T1_stability == "stable" and self.pid.ki != 0:
            out["T1"] += (
                "; P_pend's zero at s = 0 cancels the PID's integrator, so the loop also has a hidden pole "
                "at s = 0: the integral of the angle settles to a constant offset instead of returning to 0"
            )
        text = _verdict("the cart position", self.T2_min, self.T2_stability)
        if self.T2_stability == "marginally stable":
            text += (
                "; the PID sees only the angle, so nothing brings the cart back: "
                "after an impulse it stops away from where it started (see the offset), "
                "and under a constant force it drifts without bound"
            )
        out["T2"] = text
        return out


def impulse_final_value(tf: control.TransferFunction) -> float | None:
    """lim s->0 of s*G(s): the final value of the impulse response, when that
    limit exists (all poles stable but at most one simple pole at 0).

    Parameters
    ----------
    tf : control.TransferFunction
        A SISO transfer function G(s).

    Returns
    -------
    float or None
        The final value (in G's output unit per unit impulse), None where it does not exist.
    """
    num, den = transfer.polys(tf)
    poles = tf.poles()
    at_zero = np.abs(poles) <= 1e-9 * max(1.0, float(np.max(np.abs(poles))))
    others = poles[~at_zero]
    if np.any(others.real >= 0) or at_zero.sum() > 1:
        return None
    if at_zero.sum() == 0:
        return 0.0
    return float(num[-1] / den[-2]) if den[-1] == 0.0 else None


def _verdict(what: str, tf: control.TransferFunction, verdict: str) -> str:
    if verdict == "stable":
        return f"stable: {what} returns to zero after a disturbance"
    if verdict == "marginally stable":
        return f"not asymptotically stable (marginally: a pole on the imaginary axis) - {what} is not regulated"
    return f"unstable: {what} diverges"


def angle_pid(plant: control.StateSpace, pid: PID | None = None) -> AnglePID:
    """Build seed 001's T1 and T2 for ``plant`` and the PID (default seed gains).

    Parameters
    ----------
    plant : control.StateSpace
        The linear single-input plant (force [N] or cart acceleration [m/s^2] input), with an
        angle output (``theta`` or ``phi``) and ``x``.
    pid : PID, optional
        The angle PID; seed 001's Kp = 100, Ki = 1, Kd = 30 by default.

    Returns
    -------
    AnglePID
        T1 and T2, unreduced and minimal.
    """
    import control

    pid = pid or PID()
    if plant.ninputs != 1:
        raise DesignError(f"the angle PID needs a single-input plant, this one has {plant.ninputs} inputs")
    iphi, sign = angle_signal(plant)
    ix = cart_signal(plant)
    phi = transfer.minimal(transfer.siso(plant, iphi, 0))
    num, den = transfer.polys(phi)
    P_pend = control.tf(sign * num, den, name="P_pend")
    num, den = transfer.polys(transfer.minimal(transfer.siso(plant, ix, 0)))
    P_cart = control.tf(num, den, name="P_cart")
    C = pid.tf()
    T1 = control.feedback(P_pend, C)
    T2 = control.feedback(control.tf([1.0], [1.0]), P_pend * C) * P_cart
    return AnglePID(
        pid=pid,
        P_pend=P_pend,
        P_cart=P_cart,
        T1=transfer.clean(T1, monic=False),
        T2=transfer.clean(T2, monic=False),
        T1_min=transfer.minimal(T1),
        T2_min=transfer.minimal(T2),
    )


# ----------------------------------------------------------------------------
# double PID: angle loop plus cart-position loop (seed 001, figure 3)


@dataclasses.dataclass(frozen=True)
class DoublePIDGains:
    """Gains of the double PID, u = -C_phi(s) phi + C_x(s) (r - x) + d.

    The derivative of the cart loop acts on the measurement (no kick on a
    reference step).  The cart gains are negative: to move the cart towards
    +x the pendulum must first lean towards +x, so the cart is first pushed
    the other way (x/F has a zero in the right half plane).

    Parameters
    ----------
    angle : PID
        The angle loop on phi: kp [N/rad], ki [N/(rad s)], kd [N s/rad], tau [s].
    cart : PID
        The cart loop on r - x: kp [N/m], ki [N/(m s)], kd [N s/m], tau [s].
    """

    # the seed's angle gains; the cart gains come from tune_cart_gains() on the
    # problem4 and problem4-pid presets, rounded to 0.5: see the README
    angle: PID = dataclasses.field(default_factory=PID)
    cart: PID = dataclasses.field(default_factory=lambda: PID(**_CART.model_dump()))


@dataclasses.dataclass(frozen=True)
class DoublePID:
    """The linear double-PID closed loop.

    ``closed_loop`` has inputs ``r`` (cart position reference [m]) and ``d``
    (disturbance force [N]) and outputs ``phi`` [rad], ``x`` [m] and ``u``,
    the controller's force [N] (without d);
    its states are the plant's, the two integrators and any derivative filters.

    Parameters
    ----------
    gains : DoublePIDGains
        The gains of both loops.
    closed_loop : control.StateSpace
        The linear closed loop described above.
    """

    gains: DoublePIDGains
    closed_loop: control.StateSpace

    @property
    def poles(self) -> np.ndarray:
        """Every eigenvalue of the closed-loop realization."""
        return np.sort_complex(np.linalg.eigvals(np.asarray(self.closed_loop.A)))

    @property
    def reachable_poles(self) -> np.ndarray:
        """Poles the inputs r and d excite (PBH-controllable modes)."""
        return np.sort_complex(np.array([m.pole for m in modes(self.closed_loop) if m.controllable]))

    @property
    def hidden_modes(self) -> list[Mode]:
        """Modes r and d cannot excite.  With an integral on the angle there is
        always one at s = 0: the pendulum's equation m l x'' + J theta'' +
        c theta' = m g l theta holds whatever the force, so
        m l x' + J theta' + c theta - m g l int(theta) never changes and the
        angle integrator adds no new dynamics, only an offset shared by the
        two integrator states.  (Equivalently: P_pend = phi/F has a zero at
        s = 0 that cancels the integrator.)"""
        return [m for m in modes(self.closed_loop) if not m.controllable]

    @property
    def stability(self) -> str:
        """Verdict on the poles r and d excite."""
        return stability(self.reachable_poles)

    def hidden_mode_in_plant(self) -> bool:
        """True if a hidden mode moves any plant state (it then matters)."""
        n = self.closed_loop.nstates - len(
            [s for s in self.closed_loop.state_labels if s.startswith(("int_", "filt_"))]
        )
        return any(np.max(np.abs(m.vector[:n])) > 1e-9 for m in self.hidden_modes)


def double_pid(plant: control.StateSpace, gains: DoublePIDGains | None = None) -> DoublePID:
    """Close the double PID around a linear plant (force or acceleration input).

    Parameters
    ----------
    plant : control.StateSpace
        The linear single-input plant (force [N] or cart acceleration [m/s^2] input), with an
        angle output (``theta`` or ``phi``) and ``x``.
    gains : DoublePIDGains, optional
        The gains; the defaults of the scenario spec by default.

    Returns
    -------
    DoublePID
        The closed loop.
    """
    gains = gains or DoublePIDGains()
    if plant.ninputs != 1:
        raise DesignError("the double PID needs a single-input plant")
    states = tuple(plant.state_labels)
    ctrl = controllers.double_pid(gains, states)
    x_row = np.zeros(len(states))
    x_row[states.index("x")] = 1.0
    loop = controllers.close_loop(plant, ctrl, outputs={"phi": controllers.phi_row(states), "x": x_row})
    return DoublePID(gains, loop)


def slowest_reachable_pole(plant: control.StateSpace, gains: DoublePIDGains) -> float:
    """Largest real part among the double-PID closed-loop poles r, d excite.

    Parameters
    ----------
    plant : control.StateSpace
        The linear single-input plant (force [N] or cart acceleration [m/s^2] input), with an
        angle output (``theta`` or ``phi``) and ``x``.
    gains : DoublePIDGains
        The gains.

    Returns
    -------
    float
        The largest real part [1/s]; negative when the loop is stable.
    """
    return float(np.max(double_pid(plant, gains).reachable_poles.real))


def tune_cart_gains(
    plants: list[control.StateSpace],
    angle: PID | None = None,
    *,
    start: tuple[float, float, float] = (-10.0, -5.0, -10.0),
) -> PID:
    """Cart-loop gains (kp, ki, kd) that make the double PID fast on every
    plant at once: Nelder-Mead on the worst slowest reachable pole, from
    ``start`` (a local optimum: the objective is not convex, other starts
    find other gains).  This is how the default gains were found.

    Parameters
    ----------
    plants : list of control.StateSpace
        The plants to be fast on at once.
    angle : PID, optional
        The angle loop's gains (seed 001's by default).
    start : tuple of float
        Initial cart gains (kp [N/m], ki [N/(m s)], kd [N s/m]).

    Returns
    -------
    PID
        The cart-loop gains found.

    Raises
    ------
    DesignError
        If no gains stabilise every plant.
    """
    from scipy.optimize import minimize

    angle = angle or PID()

    def worst(g: np.ndarray) -> float:
        gains = DoublePIDGains(angle, PID(*map(float, g)))
        return max(slowest_reachable_pole(p, gains) for p in plants)

    best = minimize(
        worst,
        np.asarray(start, dtype=float),
        method="Nelder-Mead",
        options=dict(maxiter=2000, xatol=1e-4, fatol=1e-6),
    )
    if best.fun >= 0:
        raise DesignError("no cart gains found that stabilise the double PID on every plant")
    return PID(*map(float, best.x))
