"""The options of the Gymnasium environments (``gymnasium.make(id, **options)``)
as typed specs: every option, its default and its bounds, once.

One spec per task, each a subclass of :class:`EnvSpec` that changes only its
defaults and the choices it allows: :class:`BalanceEnvSpec`,
:class:`SwingUpEnvSpec`, :class:`GymnasiumEnvSpec`.  The bounds are those of the
scenario file's own keys where the option means the same (the plant's
``pendulum`` and ``set``, ``actuator.max_force``, ``limits.x`` and
``limits.theta``, ``sampling.time`` for the control period, the ``noise``
standard deviations), read from those fields rather than written again.
:func:`validate` turns the first problem into one line naming the option.
:mod:`invpend.envs.config` builds the environment's resolved options from it.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import Field, ValidationError, model_validator
from pydantic.fields import FieldInfo

from ..errors import InvpendError, ModelError
from ..params import PARAMETER_NAMES, PRESETS, Params, with_pendulum
from .base import HERE, Bool, Num, Spec, Vec4, fail, message
from .scenario_spec import Actuator, Limits, ModelSpec, Noise, ParameterSet, Sampling

#: Gymnasium's CartPole-v1 plant (gymnasium/envs/classic_control/cartpole.py):
#: masscart 1.0, masspole 0.1, length 0.5 ("actually half the pole's length"),
#: gravity 9.8, no friction; its equations are those of a uniform rod
#: (I = m (2 l)^2 / 12, J = I + m l^2 = 4/3 m l^2), so it runs with
#: pendulum="uniform-rod".
GYMNASIUM_CARTPOLE = Params(M=1.0, m=0.1, b=0.0, l=0.5, I=0.0, g=9.8)

#: the constraints' names, in the order the info arrays hold them, and the limit option each defaults to
CONSTRAINTS = {"track": "x_limit", "angle": "theta_limit", "force": "max_force"}
Constraint = Literal[tuple(CONSTRAINTS)]
#: Gymnasium's fall angle, 12 degrees [rad]
TWELVE_DEGREES = 12 * 2 * math.pi / 360


def bounds(field: FieldInfo) -> dict[str, float]:
    """The numeric bounds (gt, ge, lt, le) of a spec field.

    Parameters
    ----------
    field : pydantic.fields.FieldInfo
        A field of a spec (``Limits.model_fields["x"]``).

    Returns
    -------
    dict of str to float
        Its bounds by name.
    """
    out = {}
    for item in field.metadata:
        for key in ("gt", "ge", "lt", "le"):
            if getattr(item, key, None) is not None:
                out[key] = getattr(item, key)
    return out


def _like(model: type[Spec], name: str, default, description: str, *, allow_inf: bool = False):
    """A field with the bounds of ``model``'s field ``name``."""
    return Field(default, description=description, allow_inf_nan=allow_inf, **bounds(model.model_fields[name]))


#: a standard deviation, bounded as the scenario's noise; the pendulum model, as the scenario's plant
Std = Annotated[float, Field(**bounds(Noise.model_fields["x"]))]
Pendulum = ModelSpec.model_fields["pendulum"].annotation
Bound = Annotated[float, Field(gt=0.0, allow_inf_nan=True)]


class EnvSpec(Spec):
    """The options of an environment, Balance's defaults (``invpend/CartPoleBalance-v0``)."""

    task: ClassVar[str] = "balance"

    preset: Literal[(*PRESETS, "gymnasium")] = Field("problem4", description="parameter preset")
    params: ParameterSet = Field(
        ParameterSet(), description="parameter overrides of the preset, e.g. {'b': 0.2}, or a Params [SI units]"
    )
    pendulum: Pendulum = Field("inertia", description=ModelSpec.model_fields["pendulum"].description)
    dt: Num = _like(Sampling, "time", 0.02, "control period [s]: the force is held over it")
    integrator: Literal["exact", "euler", "semi-implicit"] = Field(
        "exact", description="exact (DOP853 at the engine's tolerances), or Gymnasium's euler / semi-implicit"
    )
    max_force: Num = _like(Actuator, "max_force", 10.0, "force limit F_max [N]")
    x_limit: float = _like(Limits, "x", 0.8, "track half-length [m] (inf: none)", allow_inf=True)
    theta_limit: float = _like(Limits, "theta", TWELVE_DEGREES, "fall angle [rad] (inf: none)", allow_inf=True)
    reward: Literal["alive", "quadratic"] = Field("alive", description="+1 a step, or -(o'Qo + R F^2) dt")
    Q: Annotated[tuple[Vec4, ...], Field(min_length=4, max_length=4)] = Field(
        tuple(tuple(float(i == j) for j in range(4)) for i in range(4)),
        description="quadratic reward's weight on [x, x_dot, theta, theta_dot]: 4x4, or 4 numbers (its diagonal)",
    )
    R: Num = Field(1.0, ge=0.0, description="quadratic reward's weight on the force [1/N^2]")
    obs_noise: Annotated[tuple[Std, ...], Field(min_length=4, max_length=4)] = Field(
        (0.0, 0.0, 0.0, 0.0), description="sensor noise standard deviations [m, m/s, rad, rad/s], or one for all"
    )
    action_delay: Bool = Field(False, description="each step applies the previous step's action")
    randomize: dict[Literal[PARAMETER_NAMES], tuple[Num, Num]] = Field(
        {}, description="{name: (low, high)}: parameters drawn uniformly at each reset [SI units]"
    )
    action: Literal["force", "normalized"] = Field(
        "force", description="the force [N], or normalized: [-1, 1] times max_force (what RL libraries expect)"
    )
    obs_dtype: Literal["float32", "float64"] = Field("float64", description="the observations' dtype")
    constraints: dict[Constraint, Bound] = Field(
        {}, description="constraints reported in info: True (all), names, or {name: bound [m, rad, N] or None}"
    )
    on_violation: Literal["cost", "terminate"] = Field("cost", description="a violation costs, or also terminates")
    end_stop_penalty: Num = Field(0.0, ge=0.0, description="reward taken at each step against an end stop (SwingUp)")

    @model_validator(mode="before")
    @classmethod
    def _plain(cls, data: Any) -> Any:
        """The short forms as the one form each field holds: numpy arrays as lists, a dtype
        by its name, a Params as every parameter given, Q's diagonal as Q, one standard
        deviation for all four, the constraints as {name: bound} (a bound not given is the
        env's own limit)."""
        if not isinstance(data, dict):
            return data
        data = {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in data.items()}
        if isinstance(data.get("params"), Params):
            if "preset" in data:
                raise fail("give either preset or a Params object as params, not both")
            data["params"] = dataclasses.asdict(data["params"])
        dtype = data.get("obs_dtype")
        if dtype is not None and not isinstance(dtype, str):
            try:
                data["obs_dtype"] = np.dtype(dtype).name
            except TypeError:
                pass
        Q = data.get("Q")
        if isinstance(Q, list | tuple) and len(Q) == 4 and all(isinstance(q, numbers.Real) for q in Q):
            data["Q"] = [[float(Q[i]) if i == j else 0.0 for j in range(4)] for i in range(4)]
        elif Q is None:
            data.pop("Q", None)
        if isinstance(data.get("obs_noise"), numbers.Real):
            data["obs_noise"] = (data["obs_noise"],) * 4
        c = data.get("constraints")
        if c is None or c is False:
            data.pop("constraints", None)
        elif c is True or (isinstance(c, list | tuple) and all(isinstance(n, str) for n in c)):
            c = dict.fromkeys(CONSTRAINTS if c is True else c)
        if isinstance(c, dict):
            data["constraints"] = {
                name: (data.get(CONSTRAINTS[name], cls.model_fields[CONSTRAINTS[name]].default) if b is None else b)
                if name in CONSTRAINTS
                else b
                for name, b in c.items()
            }
        return data

    @model_validator(mode="after")
    def _consistent(self):
        if not np.allclose(self.Q, np.transpose(self.Q)):
            raise fail("Q must be 4 numbers (its diagonal) or a symmetric 4x4 matrix, in observation order")
        for name, (lo, hi) in self.randomize.items():
            if not lo <= hi:
                raise fail(f"randomize[{name!r}] must have low <= high, got ({lo:g}, {hi:g})")
            if name == "I" and self.pendulum != "inertia":
                raise fail(f"pendulum {self.pendulum} sets I itself; randomise I only with pendulum='inertia'")
        if self.end_stop_penalty and self.task != "swingup":
            raise fail("end_stop_penalty applies to SwingUp only (the other tracks end the episode at their ends)")
        try:
            base = self.base()
            for name, ends in self.randomize.items():
                for v in ends:  # both ends are valid parameters
                    base.replace(**{name: v})
            with_pendulum(base, self.pendulum)
        except InvpendError as exc:
            raise fail(str(exc)) from None
        return self

    def base(self) -> Params:
        """The plant before the pendulum model: the preset with the overrides."""
        base = GYMNASIUM_CARTPOLE if self.preset == "gymnasium" else PRESETS[self.preset]
        return base.replace(**self.params.overrides())

    def constraint_bounds(self) -> tuple[tuple[str, float], ...]:
        """``(name, bound)`` of the constraints asked, in :data:`CONSTRAINTS` order."""
        return tuple((name, self.constraints[name]) for name in CONSTRAINTS if name in self.constraints)


class BalanceEnvSpec(EnvSpec):
    """``invpend/CartPoleBalance-v0``'s options: Problem 4's plant, 20 ms, 10 N, +-0.8 m, 12 degrees."""

    task: ClassVar[str] = "balance"


class SwingUpEnvSpec(EnvSpec):
    """``invpend/CartPoleSwingUp-v0``'s options: dm_control's 10 ms period, no fall angle, the smooth reward."""

    task: ClassVar[str] = "swingup"

    dt: Num = _like(Sampling, "time", 0.01, "control period [s]: the force is held over it")
    theta_limit: float = _like(Limits, "theta", math.inf, "fall angle [rad] (inf: none)", allow_inf=True)
    reward: Literal["smooth"] = Field("smooth", description="dm_control's smooth swing-up reward")


class GymnasiumEnvSpec(EnvSpec):
    """``invpend/GymnasiumCartPole-v1``'s options: Gymnasium's CartPole-v1 plant, Euler step, +-2.4 m."""

    task: ClassVar[str] = "gymnasium"

    preset: Literal[(*PRESETS, "gymnasium")] = Field("gymnasium", description="parameter preset")
    pendulum: Pendulum = Field("uniform-rod", description=ModelSpec.model_fields["pendulum"].description)
    integrator: Literal["exact", "euler", "semi-implicit"] = Field(
        "euler", description="Gymnasium's euler / semi-implicit, or exact (DOP853 at the engine's tolerances)"
    )
    x_limit: float = _like(Limits, "x", 2.4, "track half-length [m] (inf: none)", allow_inf=True)
    reward: Literal["alive", "sutton-barto"] = Field("alive", description="+1 a step, or Sutton and Barto's 0 / -1")
    sutton_barto_reward: Bool | None = Field(None, description="Gymnasium's keyword: True is reward='sutton-barto'")
    action: Literal["discrete"] = Field("discrete", description="Gymnasium's 0 / 1: -force / +force")
    obs_dtype: Literal["float32", "float64"] = Field("float32", description="the observations' dtype")

    @model_validator(mode="before")
    @classmethod
    def _sutton_barto(cls, data: Any) -> Any:
        """Gymnasium's keyword as the reward it names."""
        if isinstance(data, dict) and isinstance(data.get("sutton_barto_reward"), bool):
            flag = data["sutton_barto_reward"]
            want = "sutton-barto" if flag else "alive"
            if data.get("reward", want) != want:
                raise fail(f"sutton_barto_reward={flag} contradicts reward={data['reward']!r}: give one of them")
            data = {**data, "reward": want}
        return data


#: the options' spec of each task, by its name in the environment ids
ENV_SPECS: dict[str, type[EnvSpec]] = {"balance": BalanceEnvSpec, "swingup": SwingUpEnvSpec,
                                       "gymnasium": GymnasiumEnvSpec}  # fmt: skip


def validate(task: str, options: dict) -> EnvSpec:
    """The options of ``task``'s environment, validated, or one :class:`ModelError` line.

    Parameters
    ----------
    task : str
        ``balance``, ``swingup`` or ``gymnasium``.
    options : dict
        The make options.

    Returns
    -------
    EnvSpec
        The validated options, defaults filled in.
    """
    model = ENV_SPECS[task]
    try:
        return model.model_validate(options)
    except ValidationError as exc:
        first = min(exc.errors(include_url=False), key=lambda e: {"extra_forbidden": 0, "invpend": 1}.get(e["type"], 2))
        raise ModelError(message(first, model, "options").replace(HERE, "options")) from None
