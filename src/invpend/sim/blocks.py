"""The closed loop as data: :class:`Loop` (plant, controller, saturation, disturbances, noise,
reference, sampling, swing-up, motor), checked as it is built.

What a loop is made of, apart from running it (:func:`invpend.sim.loop.simulate`): the diagram,
the sampled loop and the figure processes read it without the engine.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..design.controllers import Controller
from ..errors import ModelError
from ..params import Motor, Params
from ..specs import defaults  # not the spec: a loop is unpickled without pydantic (the figure processes)


@dataclasses.dataclass(frozen=True)
class Disturbance:
    """A horizontal force on the cart [N].

    kind "step": ``magnitude`` from ``start`` on; "pulse": ``magnitude`` on
    [start, start + width); "impulse": a pulse of ``area`` [N s] and ``width``
    (default 1 ms); "series": ``values[i]`` on [times[i], times[i+1]) (zero-order
    hold, the last value held to the end).

    Parameters
    ----------
    kind : {"step", "pulse", "impulse", "series"}
        The shape.
    start : float
        When it begins [s].
    magnitude : float
        The force of a step or pulse [N].
    width : float
        Duration of a pulse or impulse [s].
    area : float
        Impulse of an impulse [N s].
    times : tuple of float
        Breakpoints of a series [s], increasing.
    values : tuple of float
        The force from each breakpoint on [N].
    """

    kind: str
    start: float = 0.0
    magnitude: float = 0.0
    width: float = defaults.PULSE_WIDTH
    area: float = 0.0
    times: tuple[float, ...] = ()
    values: tuple[float, ...] = ()

    def pieces(self) -> list[tuple[float, float, float]]:
        """(t_from [s], t_to [s], force [N]) pieces; t_to may be inf."""
        if self.kind == "step":
            return [(self.start, math.inf, self.magnitude)]
        if self.kind == "pulse":
            return [(self.start, self.start + self.width, self.magnitude)]
        if self.kind == "impulse":
            return [(self.start, self.start + self.width, self.area / self.width)]
        if self.kind == "series":
            ends = list(self.times[1:]) + [math.inf]
            return list(zip(self.times, ends, self.values))
        raise ModelError(f"unknown disturbance kind {self.kind!r}")


@dataclasses.dataclass(frozen=True)
class SwingUp:
    """Energy-based swing-up (Astrom and Furuta 2000), latched hand-over to the
    loop's controller.

    The cart acceleration is k E sign(theta' cos theta), limited to ``a_max``
    [m/s^2], minus ``kx`` x + ``kv`` x' to keep the cart on the track; E is
    the pendulum's energy relative to upright at rest.  When the wrapped angle
    is within ``theta_switch`` [rad] of upright and ``|theta'|`` < ``rate_switch``
    [rad/s] the loop's controller takes over for good.

    Parameters
    ----------
    k : float
        Energy gain [m/(s^2 J)]: cart acceleration per joule of energy error.
    a_max : float
        Largest cart acceleration [m/s^2].
    kx : float
        Cart-position gain [1/s^2].
    kv : float
        Cart-velocity gain [1/s].
    theta_switch : float
        Hand-over angle from upright [rad].
    rate_switch : float
        Hand-over angular rate [rad/s].
    """

    # the defaults are the scenario file's (typed once, in invpend.specs.defaults)
    k: float = defaults.SWING_UP["k"]
    a_max: float = defaults.SWING_UP["a_max"]
    kx: float = defaults.SWING_UP["kx"]
    kv: float = defaults.SWING_UP["kv"]
    theta_switch: float = defaults.SWING_UP["theta_switch"]
    rate_switch: float = defaults.SWING_UP["rate_switch"]


@dataclasses.dataclass(frozen=True)
class Loop:
    """The closed loop (see the module docstring).

    Parameters
    ----------
    params : Params
        The plant (SI units).
    controller : Controller or sampled controller
        An LTI :class:`~invpend.design.controllers.Controller` on [z, r] (run by the engine), or an
        object with ``Ts``, ``reset()`` and ``__call__(t, z, r)`` (MPC, NMPC, a tracker: run by
        :mod:`invpend.sim.sampled`).
    input : {"force", "acceleration", "voltage"}
        What the controller commands: the force [N], the cart acceleration [m/s^2] or the motor
        voltage [V] (with ``motor``).
    plant : {"nonlinear", "linear"}
        The plant simulated: the nonlinear equations or their linearisation about upright.
    u_max : float
        Actuator saturation ``|u|`` <= u_max, in the input's unit ([N], or [V] for the motor) (inf: none).
    sample_time : float or None
        Sample time of a digital controller [s] (sample, compute, zero-order hold); None for
        continuous control.
    delay : bool
        One sample of computation delay.
    disturbances : tuple of Disturbance
        Forces on the cart [N].
    reference : tuple of (float, float)
        Cart-position reference steps, (time [s], position [m]).
    noise_std : tuple of 4 float
        Standard deviations of the measurement noise at the samples, problem4 order
        (theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]).
    noise_seed : int
        Seed of the noise.
    theta_limit : float
        The run stops ("fell") when ``|theta|`` exceeds this [rad].
    x_limit : float
        The run stops ("left the track") when ``|x|`` exceeds this [m].
    swing_up : SwingUp or None
        Energy swing-up before the controller takes over.
    motor : Motor or None
        The DC motor of the voltage input (and only of it).
    """

    params: Params
    controller: Controller
    input: str = "force"
    plant: str = "nonlinear"
    u_max: float = math.inf
    sample_time: float | None = None
    delay: bool = False
    disturbances: tuple[Disturbance, ...] = ()
    reference: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    noise_std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    noise_seed: int = 0
    theta_limit: float = math.pi / 2
    x_limit: float = math.inf
    swing_up: SwingUp | None = None
    #: the DC motor of the voltage input (``input="voltage"``; ``u_max`` is then in volts)
    motor: Motor | None = None

    def __post_init__(self) -> None:
        """Check every field: a misspelt option is an error, not a silent default."""
        _check_loop(self)

    def replace(self, **changes) -> Loop:
        """A copy with some fields changed (checked again).

        Parameters
        ----------
        **changes : object
            New values by field name.

        Returns
        -------
        Loop
            The copy.
        """
        return dataclasses.replace(self, **changes)

    def schedule(self, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Breakpoints and the (disturbance, reference) values in force after each.

        One sorted sweep: each piece adds its force at its start and removes it
        at its end (O(n log n) in the number of pieces).

        Parameters
        ----------
        duration : float
            The simulated time [s]; breakpoints at or after it are left out.

        Returns
        -------
        breakpoints : ndarray
            Times [s], sorted, the first 0.
        disturbance : ndarray
            The disturbance force from each breakpoint on [N].
        reference : ndarray
            The cart reference from each breakpoint on [m].
        """
        pieces = np.array([p for d in self.disturbances for p in d.pieces()], dtype=float).reshape(-1, 3)
        ref = np.array(sorted(self.reference), dtype=float).reshape(-1, 2)
        cand = np.concatenate([[0.0], pieces[:, 0], pieces[:, 1], ref[:, 0]])
        bp = np.unique(cand[(cand >= 0.0) & (cand < duration)])
        # disturbance: sum of forces of the pieces with start <= t < end
        starts, ends, forces = pieces[:, 0], pieces[:, 1], pieces[:, 2]
        order_s, order_e = np.argsort(starts), np.argsort(ends)
        cum_s = np.concatenate([[0.0], np.cumsum(forces[order_s])])
        cum_e = np.concatenate([[0.0], np.cumsum(forces[order_e])])
        on = cum_s[np.searchsorted(starts[order_s], bp, side="right")]
        off = cum_e[np.searchsorted(ends[order_e], bp, side="right")]
        dist = on - off
        # reference: the last step at or before t (0 before the first)
        idx = np.searchsorted(ref[:, 0], bp, side="right") - 1
        refv = np.where(idx >= 0, ref[np.clip(idx, 0, None), 1], 0.0) if ref.size else np.zeros_like(bp)
        return bp, dist, refv

    def final_reference(self) -> float:
        """The cart reference in force at the end (the last step in time) [m]."""
        return _ref_at(self.reference, math.inf)

    def force_plant(self) -> tuple[Params, str, float]:
        """The plant as the engine runs it: (parameters, "force" or "acceleration", input gain).

        The voltage-driven plant is the force-driven one with the back-EMF's damping added
        to b and the force gain V -> F (:class:`invpend.params.Motor`):
        F = force_gain V - damping x', so (``motor.effective(params)``, "force",
        ``motor.force_gain`` [N/V]); the other inputs are themselves with gain 1.

        Returns
        -------
        params : Params
            The force- (or acceleration-) input plant.
        input : str
            "force" or "acceleration".
        gain : float
            Plant input per controller output: [N/V] for the voltage input, else 1.
        """
        if self.input == "voltage":
            return self.motor.effective(self.params), "force", self.motor.force_gain
        return self.params, self.input, 1.0


def _is_number(v) -> bool:
    return isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool)


def is_sampled_controller(c) -> bool:
    """A controller the Python sampled loop runs (:mod:`invpend.sim.sampled`): an MPC, NMPC, tracker.

    Parameters
    ----------
    c : object
        A controller.

    Returns
    -------
    bool
        True if it has ``Ts``, ``reset()`` and is callable.
    """
    return hasattr(c, "Ts") and callable(getattr(c, "reset", None)) and callable(c)


def _check_loop(loop: Loop) -> None:
    def bad(field: str, what: str, value) -> ModelError:
        return ModelError(f"Loop.{field} must be {what}, got {value!r}")

    if not isinstance(loop.params, Params):
        raise bad("params", "an invpend Params", type(loop.params).__name__)
    if not isinstance(loop.controller, Controller) and not is_sampled_controller(loop.controller):
        raise bad(
            "controller",
            "an invpend.design.controllers.Controller or a sampled controller (Ts, reset(), called as (t, z, r))",
            type(loop.controller).__name__,
        )
    for field, choices in (("input", ("force", "acceleration", "voltage")), ("plant", ("nonlinear", "linear"))):
        if getattr(loop, field) not in choices:
            raise bad(field, f"one of {', '.join(choices)}", getattr(loop, field))
    if loop.motor is not None and not isinstance(loop.motor, Motor):
        raise bad("motor", "an invpend Motor or None", type(loop.motor).__name__)
    if (loop.input == "voltage") != (loop.motor is not None):
        raise ModelError("Loop.motor goes with the voltage input and only with it (input='voltage', motor=Motor(...))")
    for field in ("u_max", "theta_limit", "x_limit"):
        v = getattr(loop, field)
        if not _is_number(v) or math.isnan(v) or not v > 0:
            raise bad(field, "a number > 0 (inf: no limit)", v)
    ts = loop.sample_time
    if ts is not None and not (_is_number(ts) and math.isfinite(ts) and ts > 0):
        raise ModelError(f"Loop.sample_time: the sample time must be a finite number > 0 or None, got {ts!r}")
    if not isinstance(loop.delay, bool | np.bool_):
        raise bad("delay", "true or false", loop.delay)
    if not all(isinstance(d, Disturbance) for d in loop.disturbances):
        raise bad("disturbances", "a tuple of Disturbance", loop.disturbances)
    for d in loop.disturbances:
        if d.kind not in ("step", "pulse", "impulse", "series"):
            raise bad("disturbances", "of kind step, pulse, impulse or series", d.kind)
    ref = loop.reference
    if not all(len(r) == 2 and all(_is_number(v) and math.isfinite(v) for v in r) for r in ref):
        raise bad("reference", "a tuple of finite (time, x) pairs", ref)
    std = loop.noise_std
    if len(std) != 4 or not all(_is_number(v) and math.isfinite(v) and v >= 0 for v in std):
        raise bad("noise_std", "4 finite standard deviations >= 0 (theta, theta_dot, x, x_dot)", std)
    if not isinstance(loop.noise_seed, int | np.integer) or isinstance(loop.noise_seed, bool) or loop.noise_seed < 0:
        raise bad("noise_seed", "an integer >= 0", loop.noise_seed)
    if loop.swing_up is not None and not isinstance(loop.swing_up, SwingUp):
        raise bad("swing_up", "a SwingUp or None", loop.swing_up)


def _ref_at(reference, t: float) -> float:
    value = 0.0
    for t0, r in sorted(reference):
        if t0 <= t:
            value = r
    return value
