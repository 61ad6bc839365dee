"""The scenario file as a typed spec: every table, key, default and bound, once.

:class:`ScenarioSpec` is what a scenario TOML file means: plant, controller
(a union tagged by ``type``), observer, tracking, disturbances, sampling,
noise, limits, simulation and analysis.  It is frozen and validated once;
:func:`invpend.design.build.build` turns it into a controller and a design
record, :func:`invpend.app.scenarios.parse` into the loop that runs.
``invpend simulate --schema`` prints :func:`json_schema`.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from ..conventions import state_from_names
from ..errors import InvpendError
from ..params import MOTOR_NAMES, PARAMETER_NAMES, PENDULUMS, PRESETS, Motor, Params, build_motor, build_params
from .base import (
    HERE,
    MAX_FORCE,
    MAX_TIME,
    Bool,
    Int,
    Num,
    Spec,
    Str,
    Vec2,
    Vec4,
    check_tagged_keys,
    fail,
    schema_of,
    variant_keys,
)
from .defaults import ATOL, PULSE_WIDTH, RTOL, SWING_UP

Pole = Num | Vec2
Poles = Annotated[tuple[Pole, ...], Field(min_length=4, max_length=4)]
Matrix4 = Annotated[tuple[Vec4, ...], Field(min_length=4, max_length=4)]
TIME = dict(ge=0.0, le=MAX_TIME)
FORCE = dict(ge=-MAX_FORCE, le=MAX_FORCE)
#: output samples of one run (trajectory.csv rows)
MAX_SAMPLES = 2e6


# ---- plant ---------------------------------------------------------------------


class ParameterSet(Spec):
    """Parameter overrides [SI units]; each given one replaces the preset's value."""

    M: Num | None = Field(None, description="cart mass [kg]")
    m: Num | None = Field(None, description="pendulum mass [kg]")
    b: Num | None = Field(None, description="cart friction [N s/m]")
    l: Num | None = Field(None, description="pivot to centre of mass [m]")
    I: Num | None = Field(None, description="pendulum inertia about its centre of mass [kg m^2]")
    g: Num | None = Field(None, description="gravity [m/s^2]")
    c: Num | None = Field(None, description="pivot friction [N m s/rad]")

    def overrides(self) -> dict[str, float]:
        """The parameters given, by name, in SI units (M [kg] ... c [N m s/rad])."""
        return {k: v for k, v in self if v is not None}


assert tuple(ParameterSet.model_fields) == PARAMETER_NAMES  # the table names every parameter


class ModelSpec(Spec):
    """A physical model: a preset, overrides, the pendulum's shape."""

    preset: Literal[tuple(PRESETS)] = Field("problem4", description="parameter preset")
    set: ParameterSet = Field(ParameterSet(), description="parameter overrides, e.g. {b = 0.2}")
    pendulum: Literal[PENDULUMS] = Field("inertia", description="how I is taken: as given, point mass, uniform rod")

    @model_validator(mode="after")
    def _valid_parameters(self):
        try:
            self.params()
        except InvpendError as exc:
            raise fail(f"{HERE}: {exc}") from None
        return self

    def params(self) -> Params:
        """The parameters this model stands for."""
        return build_params(self.preset, self.set.overrides(), self.pendulum, getattr(self, "preset_file", None))


class MotorSpec(Spec):
    """A DC motor driving the cart through a gearbox and a pinion or belt pulley (plant.input = 'voltage').

    The cart feels F = (N Kt/(R r)) V - (N^2 Kt Ke/(R r^2)) x': a voltage gain and extra cart damping
    (armature inductance neglected, ideal gearbox, rigid belt; see invpend.params.Motor).  Each key given
    replaces the preset file's [motor] value; all five are needed between them."""

    R: Num | None = Field(None, gt=0.0, description="armature resistance [ohm]")
    Kt: Num | None = Field(None, gt=0.0, description="torque constant [N m/A]")
    Ke: Num | None = Field(None, ge=0.0, description="back-EMF constant [V s/rad]")
    N: Num | None = Field(None, gt=0.0, description="gear ratio, motor turns per pinion turn [-]")
    r: Num | None = Field(None, gt=0.0, description="pinion or pulley radius [m]")

    def overrides(self) -> dict[str, float]:
        """The motor constants given, by name (SI: [ohm], [N m/A], [V s/rad], [-], [m]).

        Returns
        -------
        dict of str to float
        """
        return {k: v for k, v in self if v is not None}


assert tuple(MotorSpec.model_fields) == MOTOR_NAMES  # the table names every motor constant


class PlantSpec(ModelSpec):
    """The simulated plant."""

    preset_file: Str | None = Field(
        None, description="a preset TOML (invpend identify writes one), path as given; its values replace the preset's"
    )

    input: Literal["force", "acceleration", "voltage"] = Field(
        "force", description="what the controller commands: force [N], cart acceleration [m/s^2], motor voltage [V]"
    )
    motor: MotorSpec | None = Field(
        None, description="the DC motor and drive of the voltage input {R, Kt, Ke, N, r} (or the preset file's [motor])"
    )
    model: Literal["nonlinear", "linear"] = Field("nonlinear", description="simulate the nonlinear or linearised plant")

    @model_validator(mode="after")
    def _valid_motor(self):
        if self.input != "voltage":
            if self.motor is not None:
                raise fail(f"{HERE}.motor drives the voltage input: set {HERE}.input = 'voltage'")
            return self
        try:
            if self.motor_model() is None:
                raise fail(
                    f"{HERE}.input = 'voltage' needs a motor: {HERE}.motor = {{R, Kt, Ke, N, r}} "
                    "or a [motor] table in the preset file"
                )
        except InvpendError as exc:
            raise fail(f"{HERE}: {exc}") from None
        return self

    def motor_model(self) -> Motor | None:
        """The motor of the voltage input (plant.motor over the preset file's [motor]).

        Returns
        -------
        Motor or None
            None for the force and acceleration inputs.
        """
        if self.input != "voltage":
            return None
        return build_motor(self.preset_file, self.motor.overrides() if self.motor is not None else None)


# ---- controllers ---------------------------------------------------------------


class KalmanObserver(Spec):
    """Steady-state Kalman filter on y = [theta, x]."""

    type: Literal["kalman"] = "kalman"
    qn_diag: Vec4 = Field((1.0, 1.0, 1.0, 1.0), description="process noise intensities (diagonal)")
    rn_diag: Vec2 = Field((1e-4, 1e-4), description="measurement noise intensities (diagonal)")


class PlacedObserver(Spec):
    """Observer by pole placement on y = [theta, x]."""

    type: Literal["place"]
    poles: Poles = Field(description="4 observer poles, s-plane, each a number or [re, im]")


Observer = Annotated[KalmanObserver | PlacedObserver, Field(discriminator="type")]
OBSERVER_KEYS = variant_keys(KalmanObserver, PlacedObserver, tag="type")

Tracking = Literal["reference-state", "nbar", "none", "integral"]


class _StateFeedback(Spec):
    """What every state-feedback design takes besides its gain."""

    design: ModelSpec | None = Field(None, description="design on another model than the plant")
    tracking: Tracking = Field(
        "reference-state",
        description="reference-state: u = -K (z - z_ref); nbar: u = -K z + Nbar r; "
        "none: u = -K z + r (the seed's); integral: augmented LQR with qi",
    )
    discrete: Bool = Field(False, description="designed at sampling.time (dlqr, discrete observer)")
    observer: Observer | None = Field(None, description="output feedback from y = [theta, x] only")

    @field_validator("observer", mode="before")
    @classmethod
    def _observer_keys(cls, v):
        return check_tagged_keys(v, "type", "kalman", OBSERVER_KEYS, "observer")

    @model_validator(mode="after")
    def _consistent(self):
        if self.tracking == "integral" and (self.discrete or self.observer is not None):
            raise fail(f"{HERE}: integral tracking is available for continuous full-state feedback only")
        if self.tracking == "integral" and self.type != "lqr":
            raise fail(f"{HERE}: integral tracking needs type = 'lqr' (an augmented LQR design)")
        if self.discrete and self.observer is None and self.tracking != "reference-state":
            raise fail(f"{HERE}: a discrete design uses tracking = 'reference-state'")
        if self.observer is not None and self.tracking != "reference-state":
            raise fail(f"{HERE}: with an observer, tracking is 'reference-state'")
        return self


class _Weights(Spec):
    """LQR weights: J = integral of z' Q z + R u^2."""

    q_diag: Vec4 | None = Field(None, description="diagonal of Q (default: Q = I)")
    q: Matrix4 | None = Field(None, description="the full 4x4 Q")
    r: Num = Field(1.0, gt=0.0, description="input weight R")

    @field_validator("q", mode="before")
    @classmethod
    def _rows(cls, v):
        if isinstance(v, list) and all(isinstance(r, list) for r in v) and len({len(r) for r in v}) > 1:
            raise fail(f"{HERE} has rows of different lengths")
        return v

    @model_validator(mode="after")
    def _one_q(self):
        if self.q_diag is not None and self.q is not None:
            raise fail(f"{HERE}: give q_diag or q, not both")
        return self

    def Q(self) -> np.ndarray:
        if self.q_diag is not None:
            return np.diag(self.q_diag)
        return np.array(self.q, dtype=float) if self.q is not None else np.eye(4)


class LQR(_StateFeedback, _Weights):
    """LQR state feedback."""

    type: Literal["lqr"] = "lqr"
    qi: Num = Field(1.0, gt=0.0, description="weight on the integral of x - r (tracking = 'integral')")

    @model_validator(mode="after")
    def _qi_needs_integral(self):
        # a qi other than the default with another tracking is a misunderstanding; the default
        # itself is what the summary's echo shows, and the echo parses back
        if self.tracking != "integral" and self.qi != type(self).model_fields["qi"].default:
            raise fail(f"{HERE}.qi is the integral weight: it needs tracking = 'integral'")
        return self


def _poles(v):
    ok = isinstance(v, list) and len(v) == 4
    ok = ok and all(
        (isinstance(e, int | float) and not isinstance(e, bool))
        or (
            isinstance(e, list)
            and len(e) == 2
            and all(isinstance(x, int | float) and not isinstance(x, bool) for x in e)
        )
        for e in v
    )
    if not ok:
        raise fail(f"{HERE} must be 4 poles, each a number or [re, im]")
    return v


def complex_poles(poles) -> np.ndarray:
    """Poles as the file writes them (a number, or [re, im]) as complex numbers.

    Parameters
    ----------
    poles : sequence of float or tuple of float
        The poles [1/s].

    Returns
    -------
    ndarray of complex
        The same poles.
    """
    return np.array([complex(*p) if isinstance(p, tuple) else complex(p) for p in poles])


class Placed(_StateFeedback):
    """State feedback by pole placement."""

    type: Literal["place"]
    poles: Poles = Field(description="4 closed-loop poles, s-plane, each a number or [re, im]")
    allow_unstable: Bool = Field(
        False, description="poles (or observer poles) in the right half-plane on purpose: an unstable loop to study"
    )

    @field_validator("poles", mode="before")
    @classmethod
    def _check_poles(cls, v):
        return _poles(v)


class Gain(_StateFeedback):
    """A given state-feedback gain."""

    type: Literal["gain"]
    K: Vec4 = Field(description="the state-feedback gain, u = -K (z - z_ref)")


class PIDGains(Spec):
    """C(s) = kp + ki/s + kd s (or kd s / (tau s + 1)) on phi = -theta: seed 001's angle PID."""

    kp: Num = Field(100.0, description="proportional gain [N/rad]")
    ki: Num = Field(1.0, description="integral gain [N/(rad s)]")
    kd: Num = Field(30.0, description="derivative gain [N s/rad]")
    tau: Num = Field(0.0, ge=0.0, description="derivative filter time constant [s] (0: ideal)")


class CartPIDGains(Spec):
    """The cart loop of the double PID: P, I on r - x, D on -x' (gains tuned for problem4, see the README)."""

    kp: Num = Field(-10.5, description="proportional gain [N/m]")
    ki: Num = Field(-3.5, description="integral gain [N/(m s)]")
    kd: Num = Field(-13.5, description="derivative gain [N s/m]")
    tau: Num = Field(0.0, ge=0.0, description="derivative filter time constant [s] (0: ideal)")


class PIDController(PIDGains):
    """Seed 001's angle PID, u = -C(s) phi."""

    type: Literal["pid"]
    design: ModelSpec | None = Field(None, description="accepted for symmetry; a PID needs no model")


class DoublePID(Spec):
    """Angle PID plus cart PID, u = -C_phi(s) phi + C_x(s) (r - x)."""

    type: Literal["double-pid"]
    design: ModelSpec | None = Field(None, description="accepted for symmetry; a PID needs no model")
    angle: PIDGains = Field(PIDGains(), description="the angle loop {kp, ki, kd, tau}")
    cart: CartPIDGains = Field(CartPIDGains(), description="the cart loop {kp, ki, kd, tau}")


class SwingUpController(_Weights):
    """Energy-based swing-up (Astrom and Furuta), latched hand-over to an LQR designed with q_diag/q, r."""

    type: Literal["swing-up"]
    design: ModelSpec | None = Field(None, description="design the catching LQR on another model than the plant")
    k: Num = Field(
        SWING_UP["k"], gt=0.0, le=1e4, description="energy gain: cart acceleration k E sign(theta' cos theta)"
    )
    a_max: Num = Field(SWING_UP["a_max"], gt=0.0, le=1e3, description="largest swing-up cart acceleration [m/s^2]")
    kx: Num = Field(
        SWING_UP["kx"], ge=0.0, le=1e4, description="cart position feedback keeping it on the track [1/s^2]"
    )
    kv: Num = Field(SWING_UP["kv"], ge=0.0, le=1e4, description="cart velocity feedback [1/s]")
    theta_switch: Num = Field(
        SWING_UP["theta_switch"], gt=0.0, le=math.pi / 2, description="hand over when |theta| is below [rad]"
    )
    rate_switch: Num = Field(SWING_UP["rate_switch"], gt=0.0, le=1e3, description="and |theta'| below [rad/s]")

    def settings(self) -> dict[str, float]:
        """The swing-up law's settings (what :class:`invpend.sim.blocks.SwingUp` takes)."""
        return {k: getattr(self, k) for k in ("k", "a_max", "kx", "kv", "theta_switch", "rate_switch")}


class MPCController(_Weights):
    """Linear MPC (OSQP) at sampling.time: stage weights as the LQR's, terminal cost the DARE solution;
    the input bound is actuator.max_force (max_voltage) (hard), the cart and angle bounds soft (slack)."""

    type: Literal["mpc"]
    design: ModelSpec | None = Field(None, description="design on another model than the plant")
    horizon: Int = Field(20, ge=1, le=1000, description="number of predicted moves N")
    x_max: Num | None = Field(None, gt=0.0, description="soft cart bound [m] (default limits.x)")
    theta_max: Num | None = Field(None, gt=0.0, description="soft angle bound [rad] (default none)")
    eps: Num = Field(1e-5, ge=1e-14, le=1e-1, description="OSQP's absolute and relative tolerance")


class NMPCWeightsSpec(Spec):
    """Stage weights of the NMPC cost; the terminal state counts terminal_factor times."""

    theta: Num = Field(10.0, ge=0.0, le=1e6, description="on 1 - cos(theta), theta [rad] (dimensionless weight)")
    rate: Num = Field(0.1, ge=0.0, le=1e6, description="on theta'^2 [s^2/rad^2]")
    x: Num = Field(5.0, ge=0.0, le=1e6, description="on (x - r)^2 [1/m^2], x and r [m]")
    v: Num = Field(0.1, ge=0.0, le=1e6, description="on x'^2 [s^2/m^2]")
    u: Num = Field(0.01, ge=0.0, le=1e6, description="on u^2 [1/N^2], u the force [N]")
    terminal_factor: Num = Field(20.0, ge=0.0, le=1e6, description="weight of the terminal state")


class NMPCController(Spec):
    """Nonlinear MPC (CasADi, IPOPT; multiple shooting, RK4 on accelerations_core) at sampling.time,
    swings up and balances within actuator.max_force and x_max."""

    type: Literal["nmpc"]
    design: ModelSpec | None = Field(None, description="the prediction model, if not the plant")
    horizon: Int = Field(30, ge=2, le=500, description="number of predicted samples N")
    x_max: Num | None = Field(None, gt=0.0, description="hard cart bound in the prediction [m] (default limits.x)")
    substeps: Int = Field(1, ge=1, le=20, description="RK4 steps per sample in the prediction")
    max_iter: Int = Field(15, ge=1, le=1000, description="IPOPT iterations per sample (warm-started)")
    weights: NMPCWeightsSpec = Field(NMPCWeightsSpec(), description="the cost's weights")


class TVLQRController(_Weights):
    """A direct-collocation swing-up (CasADi, IPOPT) tracked by time-varying LQR (weights q_diag/q, r)
    at sampling.time, then the upright LQR."""

    type: Literal["tvlqr"]
    design: ModelSpec | None = Field(None, description="collocate and design on another model than the plant")
    objective: Literal["effort", "time"] = Field("effort", description="minimum effort in trajectory_duration, or time")
    trajectory_duration: Num = Field(2.0, gt=0.0, le=60.0, description="[s] (objective 'time': the initial guess)")
    knots: Int = Field(60, ge=4, le=2000, description="collocation intervals")
    x_max: Num | None = Field(None, gt=0.0, description="cart bound of the trajectory [m] (default limits.x)")


#: controllers run by the Python sampled loop (optimisers and schedules)
OPTIMISERS = ("mpc", "nmpc", "tvlqr")


class NoController(Spec):
    """No controller: the open loop."""

    type: Literal["none"]
    design: ModelSpec | None = Field(None, description="accepted for symmetry; nothing is designed")


Controller = Annotated[
    LQR
    | Placed
    | Gain
    | PIDController
    | DoublePID
    | SwingUpController
    | MPCController
    | NMPCController
    | TVLQRController
    | NoController,
    Field(discriminator="type"),
]
CONTROLLER_KEYS = variant_keys(
    LQR,
    Placed,
    Gain,
    PIDController,
    DoublePID,
    SwingUpController,
    MPCController,
    NMPCController,
    TVLQRController,
    NoController,
    tag="type",
)
CONTROLLERS = tuple(CONTROLLER_KEYS)


# ---- the rest of the loop ------------------------------------------------------


class InitialState(Spec):
    """The initial state by name, either convention's angle (theta, or phi = -theta); unnamed states are 0."""

    theta: Num | None = Field(None, ge=-1e3, le=1e3, description="angle from upright, towards +x [rad]")
    theta_dot: Num | None = Field(None, ge=-1e3, le=1e3, description="[rad/s]")
    x: Num | None = Field(None, ge=-1e3, le=1e3, description="cart position [m]")
    x_dot: Num | None = Field(None, ge=-1e3, le=1e3, description="cart velocity [m/s]")
    phi: Num | None = Field(None, ge=-1e3, le=1e3, description="seed 000's angle [rad]")
    phi_dot: Num | None = Field(None, ge=-1e3, le=1e3, description="[rad/s]")

    @model_validator(mode="after")
    def _one_angle(self):
        for a, b in (("theta", "phi"), ("theta_dot", "phi_dot")):
            if getattr(self, a) is not None and getattr(self, b) is not None:
                raise fail(f"{HERE}: give {a} or {b}, not both")
        return self

    def z0(self) -> np.ndarray:
        """[theta, theta_dot, x, x_dot] (problem4 convention)."""
        return state_from_names({k: v for k, v in self if v is not None})


class Reference(Spec):
    """The cart-position reference: a constant x, or steps."""

    x: Num | None = Field(None, description="constant reference [m] (none given: 0)")
    steps: Annotated[tuple[Vec2, ...], Field(min_length=1)] | None = Field(
        None, description="[[time, x], ...]: the reference from each time on"
    )

    @field_validator("steps", mode="before")
    @classmethod
    def _pairs(cls, v):
        if v is None:
            return v
        ok = isinstance(v, list | tuple) and v and all(isinstance(s, list | tuple) and len(s) == 2 for s in v)
        if not ok:
            raise fail(f"{HERE} must be a list of [time, x] pairs")
        return v

    @model_validator(mode="after")
    def _steps(self):
        if self.x is not None and self.steps is not None:
            raise fail(f"{HERE}: give x or steps, not both")
        if self.steps is not None:
            if not all(0 <= a <= MAX_TIME for a, _ in self.steps):
                # a step at infinity never acts: there is no run in which it means something
                raise fail(f"{HERE}.steps: times must be in [0, {MAX_TIME:g}] s and positions finite")
            times = [t for t, _ in self.steps]
            if any(t < 0 for t in times) or any(b <= a for a, b in zip(times, times[1:])):
                raise fail(f"{HERE}.steps times must be >= 0 and strictly increasing")
        return self

    def schedule(self) -> tuple[tuple[float, float], ...]:
        """The reference as (time [s], cart position [m]) steps: ``steps``, or ``x`` from t = 0."""
        return tuple(self.steps) if self.steps is not None else ((0.0, self.x if self.x is not None else 0.0),)


class _Pulse(Spec):
    @model_validator(mode="after")
    def _representable(self):
        if not self.start + self.width > self.start:
            raise fail(f"{HERE}.width is too short to represent at start = {self.start:g} s")
        return self


class Step(Spec):
    """A constant force from start on."""

    kind: Literal["step"]
    start: Num = Field(0.0, **TIME, description="[s]")
    magnitude: Num = Field(0.0, **FORCE, description="[N]")


class Pulse(_Pulse):
    """A force on [start, start + width)."""

    kind: Literal["pulse"]
    start: Num = Field(0.0, **TIME, description="[s]")
    magnitude: Num = Field(0.0, **FORCE, description="[N]")
    width: Num = Field(PULSE_WIDTH, gt=0.0, le=MAX_TIME, description="[s]")


class Impulse(_Pulse):
    """A short pulse of a given area."""

    kind: Literal["impulse"]
    start: Num = Field(0.0, **TIME, description="[s]")
    area: Num = Field(0.0, **FORCE, description="[N s]")
    width: Num = Field(PULSE_WIDTH, gt=0.0, le=MAX_TIME, description="[s]")

    @model_validator(mode="after")
    def _force(self):
        if abs(self.area / self.width) > MAX_FORCE:
            raise fail(f"{HERE}: area / width exceeds {MAX_FORCE:g} N; widen the pulse")
        return self


class Series(Spec):
    """values[i] on [times[i], times[i+1]), zero-order hold, the last held to the end."""

    kind: Literal["series"]
    times: tuple[Num, ...] = Field((), description="increasing times [s]")
    values: tuple[Num, ...] = Field((), description="forces [N]")

    @model_validator(mode="after")
    def _series(self):
        if any(abs(v) > MAX_FORCE for v in self.values) or any(not 0 <= t <= MAX_TIME for t in self.times):
            raise fail(f"{HERE}: series times must be in [0, {MAX_TIME:g}] s, |values| <= {MAX_FORCE:g} N")
        if not self.times or len(self.times) != len(self.values):
            raise fail(f"{HERE}: a series needs times and values of the same length")
        if any(b <= a for a, b in zip(self.times, self.times[1:])):
            raise fail(f"{HERE}.times must increase")
        return self


Disturbance = Annotated[Step | Pulse | Impulse | Series, Field(discriminator="kind")]


class Actuator(Spec):
    """The actuator: the input's saturation (force [N], or voltage [V] for the motor plant)."""

    max_force: Num | None = Field(None, gt=0.0, description="saturation +-F_max [N] (default: none)")
    max_voltage: Num | None = Field(
        None, gt=0.0, description="saturation +-V_max [V] of the voltage input (plant.input = 'voltage'; default: none)"
    )


class Sampling(Spec):
    """A digital controller: sample time and computation delay (none: continuous control)."""

    time: Num | None = Field(None, gt=0.0, description="digital controller: sample, compute, zero-order hold [s]")
    delay: Bool = Field(False, description="one sample of computation delay")

    @model_validator(mode="after")
    def _delay(self):
        if self.delay and self.time is None:
            raise fail("sampling.delay needs sampling.time")
        return self


class Noise(Spec):
    """Seeded Gaussian noise on what the sampled controller measures (standard deviations)."""

    seed: Int = Field(0, ge=0, description="random seed")
    theta: Num = Field(0.0, ge=0.0, description="[rad]")
    theta_dot: Num = Field(0.0, ge=0.0, description="[rad/s]")
    x: Num = Field(0.0, ge=0.0, description="[m]")
    x_dot: Num = Field(0.0, ge=0.0, description="[m/s]")

    def std(self) -> tuple[float, float, float, float]:
        """Standard deviations in problem4 state order: theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]."""
        return (self.theta, self.theta_dot, self.x, self.x_dot)


class Limits(Spec):
    """When a run stops early: the pendulum fell, or the cart left the track."""

    theta: Num | None = Field(
        None,
        gt=0.0,
        description="the run stops ('fell') when |theta| exceeds this [rad] (default pi/2; swing-up: none)",
    )
    x: Num | None = Field(None, gt=0.0, description="the run stops ('left the track') when |x| exceeds this [m]")


class Simulation(Spec):
    """How long to simulate, the output grid and the integrator's tolerances."""

    duration: Num = Field(10.0, gt=0.0, le=MAX_TIME, description="simulated time [s]")
    output_dt: Num = Field(1e-3, gt=0.0, description="output interval [s]")
    rtol: Num = Field(RTOL, ge=1e-14, le=1e-2, description="relative integration tolerance")
    atol: Num = Field(ATOL, ge=1e-16, le=1.0, description="absolute integration tolerance")

    @model_validator(mode="after")
    def _output(self):
        if self.output_dt > self.duration:
            raise fail("simulation.output_dt must not exceed simulation.duration")
        if self.duration / self.output_dt > MAX_SAMPLES:  # 1e6 s at 1 ms would be 1e9 rows of trajectory.csv
            raise fail(
                f"simulation.duration / simulation.output_dt = {self.duration / self.output_dt:.3g} output samples; "
                f"at most {MAX_SAMPLES:g}: raise output_dt"
            )
        return self


class Analysis(Spec):
    """Studies to run besides the simulation itself."""

    max_caught_angle: Bool = Field(False, description="bisection for the largest initial angle caught from rest")
    compare_linear: Bool = Field(True, description="the same loop around the linearised plant")
    tracking_comparison: Bool = Field(False, description="the LQR with no tracking, Nbar and integral action")
    max_sample_time: Bool = Field(False, description="largest stabilising Ts of the emulated LQR, performance vs Ts")


class ScenarioSpec(Spec):
    """A scenario file: one closed-loop simulation and what to study about it."""

    name: Str = Field("scenario", description="the scenario's name (default: the file's)")
    description: Str = Field("", description="one line on what it shows")
    plant: PlantSpec = Field(PlantSpec(), description="the simulated plant")
    controller: Controller = Field(LQR(), description="the controller; type selects its keys")
    initial: InitialState = Field(InitialState(), description="the initial state")
    reference: Reference = Field(Reference(), description="the cart-position reference")
    disturbance: tuple[Disturbance, ...] = Field((), description="forces on the cart ([[disturbance]] tables)")
    noise: Noise = Field(Noise(), description="measurement noise")
    actuator: Actuator = Field(Actuator(), description="the motor")
    sampling: Sampling = Field(Sampling(), description="a sampled (digital) controller")
    simulation: Simulation = Field(Simulation(), description="duration, output and tolerances")
    limits: Limits = Field(Limits(), description="when a run stops")
    analysis: Analysis = Field(Analysis(), description="studies run with the scenario")

    @field_validator("controller", mode="before")
    @classmethod
    def _controller_keys(cls, v):
        return check_tagged_keys(v, "type", "lqr", CONTROLLER_KEYS, "controller")

    @field_validator("disturbance", mode="before")
    @classmethod
    def _disturbances(cls, v):
        v = [v] if isinstance(v, dict) else v
        if not isinstance(v, list | tuple):
            raise fail("disturbance must be a table or an array of tables ([[disturbance]])")
        return v

    @model_validator(mode="after")
    def _consistent(self):
        c, Ts, kind = self.controller, self.sampling.time, self.controller.type
        voltage = self.plant.input == "voltage"
        if voltage and self.actuator.max_force is not None:
            raise fail("the voltage input is limited in volts: actuator.max_voltage, not actuator.max_force")
        if not voltage and self.actuator.max_voltage is not None:
            raise fail("actuator.max_voltage limits the voltage input: it needs plant.input = 'voltage'")
        if voltage and kind in ("nmpc", "tvlqr"):
            raise fail(
                f"controller type {kind!r} predicts with a force or acceleration input; the voltage plant takes "
                "lqr, place, gain, pid, double-pid, swing-up, mpc or none"
            )
        if getattr(c, "discrete", False) and Ts is None:
            raise fail("controller.discrete needs sampling.time")
        if kind == "swing-up":
            if Ts is not None:
                raise fail("swing-up runs with a continuous controller: drop sampling.time")
            if self.plant.model != "nonlinear":
                raise fail("swing-up needs the nonlinear plant (plant.model = 'nonlinear')")
            theta = self.limits.theta
            if theta is not None and theta < math.pi + abs(self.initial.z0()[0]):
                raise fail("limits.theta must let the pendulum swing: at least pi plus the initial angle")
        if kind in OPTIMISERS:
            if Ts is None:
                raise fail(f"controller type {kind!r} needs sampling.time (its sample time)")
            if kind != "mpc" and self.plant.model != "nonlinear":
                raise fail(f"controller type {kind!r} runs on the nonlinear plant (plant.model)")
            if kind != "mpc" and (self.actuator.max_force is None or (self.limits.x is None and c.x_max is None)):
                raise fail(f"controller type {kind!r} needs actuator.max_force and limits.x (or controller.x_max)")
            if kind == "tvlqr" and self.plant.input != "force":
                raise fail("controller type 'tvlqr' needs the force input (plant.input = 'force')")
        if self.disturbance and self.plant.input == "acceleration":
            # with the motor, a disturbance is a force on the cart besides the motor's
            raise fail("disturbance forces need the force or voltage input (plant.input)")
        if any(self.noise.std()) and Ts is None:
            raise fail("noise needs a sampled controller (sampling.time): it is added at the sample instants")
        a = self.analysis
        if (a.tracking_comparison or a.max_sample_time) and kind != "lqr":
            raise fail("analysis.tracking_comparison and analysis.max_sample_time need controller.type = 'lqr'")
        if (
            a.max_sample_time
            and kind == "lqr"
            and (c.discrete or c.observer is not None or c.tracking != "reference-state")
        ):
            raise fail(
                "analysis.max_sample_time studies a continuous full-state LQR "
                "(tracking 'reference-state') run at growing Ts"
            )
        if self.sampling.delay and getattr(c, "observer", None) is not None and not c.discrete:
            raise fail(
                "sampling.delay with a continuous observer is not supported (its estimator would use u[k] while the "
                "plant gets u[k-1]): set controller.discrete = true for a delay-compensating digital design"
            )
        return self

    @model_validator(mode="after")
    def _not_a_slip(self):
        """Refuse what can only be a mistake: a disturbance that starts when the run is over, poles
        placed in the right half-plane (unless ``controller.allow_unstable``)."""
        end = self.simulation.duration
        for i, d in enumerate(self.disturbance, 1):
            start = d.times[0] if d.kind == "series" else d.start
            if start >= end:
                raise fail(
                    f"disturbance {i} ({d.kind}) starts at {start:g} s, when the run is over "
                    f"(simulation.duration = {end:g} s): it would never act"
                )
        c = self.controller
        if c.type == "place" and not c.allow_unstable:
            observer = c.observer.poles if getattr(c.observer, "type", None) == "place" else ()
            for where, poles in (("controller.poles", c.poles), ("controller.observer.poles", observer)):
                right = [
                    f"{p.real:g}" + (f"{p.imag:+g}j" if p.imag else "") for p in complex_poles(poles) if p.real > 0
                ]
                if right:
                    raise fail(
                        f"{where}: {', '.join(right)} in the right half-plane "
                        "(an unstable loop); place them with a negative real part, or set "
                        "controller.allow_unstable = true to study an unstable loop"
                    )
        return self

    # ---- what the loop takes, resolved ----

    def design_model(self) -> ModelSpec:
        """The model the controller is designed on: controller.design, or the plant."""
        return getattr(self.controller, "design", None) or self.plant

    def theta_limit(self) -> float:
        """The angle at which the run stops [rad]: limits.theta, else pi/2 (inf for swing-up, nmpc, tvlqr)."""
        if self.limits.theta is not None:
            return self.limits.theta
        return math.inf if self.controller.type in ("swing-up", "nmpc", "tvlqr") else math.pi / 2

    def u_max(self) -> float:
        """The input's limit: actuator.max_voltage [V] for the voltage input, else max_force [N] (inf: none)."""
        limit = self.actuator.max_voltage if self.plant.input == "voltage" else self.actuator.max_force
        return math.inf if limit is None else limit

    def x_limit(self) -> float:
        """The cart position at which the run stops [m]: limits.x, else inf."""
        return math.inf if self.limits.x is None else self.limits.x


def json_schema() -> dict:
    """The JSON Schema of a scenario file (draft 2020-12), for editors and ``invpend simulate --schema``."""
    return schema_of(ScenarioSpec, "invpend scenario file")
