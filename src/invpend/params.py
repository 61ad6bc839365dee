"""Physical parameters of the cart-pole, their presets and their validation.

All values are SI.  The pendulum is described by its mass ``m``, the distance
``l`` from the pivot to its centre of mass and its inertia ``I`` about that
centre of mass (seed 000, seed 001).  Derived quantities are properties, so they
cannot go stale when a field is replaced.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping

from .errors import ParameterError

#: allowed range of each field, as (lower bound, bound is inclusive)
_BOUNDS: dict[str, tuple[str, bool]] = {
    "M": ("> 0", False),
    "m": ("> 0", False),
    "b": (">= 0", True),
    "l": ("> 0", False),
    "I": (">= 0", True),
    "g": ("> 0", False),
    "c": (">= 0", True),
}

#: magnitude bounds of every parameter (SI units): far outside any cart-pole, well inside float range
MAX_VALUE, MIN_POSITIVE = 1e6, 1e-6

_DESCRIPTIONS = {
    "M": "cart mass [kg]",
    "m": "pendulum mass [kg]",
    "b": "cart viscous friction [N s/m]",
    "l": "pivot to pendulum centre of mass [m]",
    "I": "pendulum inertia about its centre of mass [kg m^2]",
    "g": "gravitational acceleration [m/s^2]",
    "c": "pivot viscous friction [N m s/rad]",
}


@dataclasses.dataclass(frozen=True)
class Params:
    """Cart-pole parameters (SI units).

    Parameters
    ----------
    M : float
        Cart mass [kg], > 0.
    m : float
        Pendulum mass [kg], > 0.
    b : float
        Viscous friction coefficient of the cart on its track [N s/m], >= 0.
    l : float
        Distance from the pivot to the pendulum's centre of mass [m], > 0.
    I : float
        Pendulum moment of inertia about its centre of mass [kg m^2], >= 0.
    g : float
        Gravitational acceleration [m/s^2], > 0.
    c : float
        Viscous friction torque coefficient at the pivot [N m s/rad], >= 0
        (not in the seeds; 0 by default).
    """

    M: float
    m: float
    b: float
    l: float  # noqa: E741 - the seeds' name
    I: float  # noqa: E741 - the seeds' name
    g: float = 9.8
    c: float = 0.0

    def __post_init__(self) -> None:
        for name, (rule, inclusive) in _BOUNDS.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ParameterError(f"parameter {name} ({_DESCRIPTIONS[name]}) must be a number, got {value!r}")
            value = float(value)
            ok = math.isfinite(value) and (value >= 0 if inclusive else value > 0)
            if not ok:
                raise ParameterError(
                    f"parameter {name} ({_DESCRIPTIONS[name]}) must be finite and {rule}, got {value!r}"
                )
            # beyond these the products in the model over- or underflow (M = 1e308 gives inf in A):
            # validate here rather than let scipy warn about it later
            if value > MAX_VALUE or (not inclusive and value < MIN_POSITIVE):
                raise ParameterError(
                    f"parameter {name} ({_DESCRIPTIONS[name]}) must lie in "
                    f"[{0 if inclusive else MIN_POSITIVE:g}, {MAX_VALUE:g}], got {value!r}"
                )
            object.__setattr__(self, name, value)

    @property
    def total_mass(self) -> float:
        """M + m [kg]."""
        return self.M + self.m

    @property
    def pivot_inertia(self) -> float:
        """Pendulum inertia about the pivot, I + m l^2 [kg m^2]."""
        return self.I + self.m * self.l**2

    @property
    def delta(self) -> float:
        """Determinant of the linearised mass matrix [kg^2 m^2].

        Seed 000's Delta = I(M+m) + M m l^2, equal to seed 001's
        p = I(M+m) + M m l^2 and q = (M+m)(I+ml^2) - (ml)^2.
        """
        return self.I * self.total_mass + self.M * self.m * self.l**2

    def replace(self, **changes: float) -> Params:
        """A copy with some fields changed (validated again)."""
        unknown = sorted(set(changes) - set(_BOUNDS))
        if unknown:
            raise ParameterError(f"unknown parameter {unknown[0]!r}; known: {', '.join(_BOUNDS)}")
        return dataclasses.replace(self, **changes)

    def describe(self) -> str:
        """One line with units, for summaries."""
        return (
            f"M={self.M:g} kg, m={self.m:g} kg, b={self.b:g} N s/m, l={self.l:g} m, "
            f"I={self.I:g} kg m^2, g={self.g:g} m/s^2" + (f", c={self.c:g} N m s/rad" if self.c else "")
        )

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


#: Problem 4 of seed 001: M=1.42, m=0.12, b=0.1, l=0.188, I=0.0014, g=9.8.
PROBLEM4 = Params(M=1.42, m=0.12, b=0.1, l=0.188, I=0.0014, g=9.8)

PRESETS: dict[str, Params] = {
    "problem4": PROBLEM4,
    # seed 001's PID code sets I = 0.014, ten times the problem statement's value.
    "problem4-pid": PROBLEM4.replace(I=0.014),
}

PARAMETER_NAMES = tuple(_BOUNDS)

#: pendulum mass distributions and what they do to I
PENDULUMS = ("inertia", "point-mass", "uniform-rod")


def preset(name: str) -> Params:
    """The named preset (``problem4`` or ``problem4-pid``)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ParameterError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}") from None


def with_pendulum(params: Params, pendulum: str) -> Params:
    """Apply a pendulum mass distribution.

    ``inertia`` keeps I; ``point-mass`` sets I = 0 (seed 001's "rod" model,
    whose formulas assume I = 0); ``uniform-rod`` sets I = m (2l)^2 / 12 for a
    uniform rod of length 2l (seed 000 eq. 11).
    """
    if pendulum == "inertia":
        return params
    if pendulum == "point-mass":
        return params.replace(I=0.0)
    if pendulum == "uniform-rod":
        return params.replace(I=params.m * (2 * params.l) ** 2 / 12)
    raise ParameterError(f"unknown pendulum {pendulum!r}; known: {', '.join(PENDULUMS)}")


def parse_assignments(items: Iterable[str]) -> dict[str, float]:
    """Parse ``KEY=VALUE`` strings (from ``--set``) into a mapping."""
    out: dict[str, float] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ParameterError(f"--set expects KEY=VALUE, got {item!r}")
        if key not in _BOUNDS:
            raise ParameterError(f"unknown parameter {key!r} in --set; known: {', '.join(_BOUNDS)}")
        try:
            out[key] = float(text)
        except ValueError:
            raise ParameterError(f"parameter {key} in --set must be a number, got {text.strip()!r}") from None
    return out


def build_params(
    preset_name: str = "problem4",
    overrides: Mapping[str, float] | None = None,
    pendulum: str = "inertia",
) -> Params:
    """Preset, then overrides, then the pendulum mass distribution."""
    params = preset(preset_name)
    if overrides:
        if "I" in overrides and pendulum != "inertia":
            raise ParameterError(f"--pendulum {pendulum} sets I itself; drop the I override or use --pendulum inertia")
        params = params.replace(**dict(overrides))
    return with_pendulum(params, pendulum)
