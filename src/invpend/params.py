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

from . import readers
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
        """A copy with some fields changed (validated again).

        Parameters
        ----------
        **changes : float
            New values by field name (``M``, ``m``, ``b``, ``l``, ``I``, ``g``, ``c``), in the
            fields' SI units.

        Returns
        -------
        Params
            The copy.

        Raises
        ------
        ParameterError
            For an unknown field or a value out of range.
        """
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
        """The fields as a mapping of name to value, SI units (``M`` [kg] ... ``c`` [N m s/rad])."""
        return dataclasses.asdict(self)


_MOTOR_DESCRIPTIONS = {
    "R": "armature resistance [ohm]",
    "Kt": "motor torque constant [N m/A]",
    "Ke": "motor back-EMF constant [V s/rad]",
    "N": "gear ratio, motor turns per pinion turn [-]",
    "r": "pinion (pulley) radius [m]",
}
MOTOR_NAMES = tuple(_MOTOR_DESCRIPTIONS)


@dataclasses.dataclass(frozen=True)
class Motor:
    """A DC motor driving the cart through a gearbox and a pinion or belt pulley.

    With voltage input the cart feels

        F = (N Kt / (R r)) V - (N^2 Kt Ke / (R r^2)) x'

    i.e. a voltage gain :attr:`force_gain` [N/V] and extra cart damping
    :attr:`damping` [N s/m].  Derivation: the armature circuit
    V = R i + L di/dt + Ke w_m with the inductance L neglected (its time constant
    L/R, ~1 ms, is far below the pendulum's) gives i = (V - Ke w_m)/R; the motor
    torque is Kt i; an ideal (lossless, backlash-free) gearbox gives the pinion
    N Kt i and w_m = N w_p; a rigid belt or rack without slip gives x' = r w_p,
    so w_m = N x'/r and F = N Kt i / r.  Rotor and gear inertia are not modelled
    separately: they add N^2 J_rotor / r^2 to the cart mass M, which is how an
    identified M contains them.

    Parameters
    ----------
    R : float
        Armature resistance [ohm], > 0.
    Kt : float
        Torque constant [N m/A], > 0.
    Ke : float
        Back-EMF constant [V s/rad], >= 0 (equal to Kt in SI for an ideal motor).
    N : float
        Gear ratio (motor turns per pinion turn) [-], > 0.
    r : float
        Pinion or pulley radius [m], > 0.
    """

    R: float
    Kt: float
    Ke: float
    N: float
    r: float

    def __post_init__(self) -> None:
        for name, desc in _MOTOR_DESCRIPTIONS.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ParameterError(f"motor parameter {name} ({desc}) must be a number, got {value!r}")
            value = float(value)
            ok = math.isfinite(value) and (value >= 0 if name == "Ke" else value > 0)
            if not ok:
                rule = ">= 0" if name == "Ke" else "> 0"
                raise ParameterError(f"motor parameter {name} ({desc}) must be finite and {rule}, got {value!r}")
            object.__setattr__(self, name, value)

    @property
    def force_gain(self) -> float:
        """N Kt / (R r): force per volt at standstill [N/V]."""
        return self.N * self.Kt / (self.R * self.r)

    @property
    def damping(self) -> float:
        """N^2 Kt Ke / (R r^2): the back-EMF's cart damping [N s/m]."""
        return self.N**2 * self.Kt * self.Ke / (self.R * self.r**2)

    def effective(self, params: Params) -> Params:
        """The force-input plant that the voltage-driven one is, up to the input gain.

        Parameters
        ----------
        params : Params
            The cart-pole the motor drives.

        Returns
        -------
        Params
            ``params`` with the cart friction b [N s/m] raised by :attr:`damping`.
        """
        return params.replace(b=params.b + self.damping)

    def replace(self, **changes: float) -> Motor:
        """A copy with some motor constants changed (validated again).

        Parameters
        ----------
        **changes : float
            New values by name: ``R`` [ohm], ``Kt`` [N m/A], ``Ke`` [V s/rad], ``N`` [-],
            ``r`` [m].

        Returns
        -------
        Motor
            The copy.
        """
        unknown = sorted(set(changes) - set(_MOTOR_DESCRIPTIONS))
        if unknown:
            raise ParameterError(f"unknown motor parameter {unknown[0]!r}; known: {', '.join(MOTOR_NAMES)}")
        return dataclasses.replace(self, **changes)

    def describe(self) -> str:
        """One line with units and the derived force gain [N/V] and damping [N s/m], for summaries."""
        return (
            f"R={self.R:g} ohm, Kt={self.Kt:g} N m/A, Ke={self.Ke:g} V s/rad, N={self.N:g}, r={self.r:g} m "
            f"(force gain {self.force_gain:.4g} N/V, back-EMF damping {self.damping:.4g} N s/m)"
        )

    def as_dict(self) -> dict[str, float]:
        """The constants as a mapping: ``R`` [ohm], ``Kt`` [N m/A], ``Ke`` [V s/rad], ``N`` [-], ``r`` [m]."""
        return dataclasses.asdict(self)


#: Problem 4 of seed 001: M=1.42, m=0.12, b=0.1, l=0.188, I=0.0014, g=9.8.
PROBLEM4 = Params(M=1.42, m=0.12, b=0.1, l=0.188, I=0.0014, g=9.8)

#: the parameter presets by name (``problem4``, ``problem4-pid``)
PRESETS: dict[str, Params] = {
    "problem4": PROBLEM4,
    # seed 001's PID code sets I = 0.014, ten times the problem statement's value.
    "problem4-pid": PROBLEM4.replace(I=0.014),
}

PARAMETER_NAMES = tuple(_BOUNDS)

#: pendulum mass distributions and what they do to I
PENDULUMS = ("inertia", "point-mass", "uniform-rod")


def preset(name: str) -> Params:
    """The named preset (``problem4`` or ``problem4-pid``).

    Parameters
    ----------
    name : str
        A key of :data:`PRESETS`.

    Returns
    -------
    Params
        The preset's parameters (SI units).
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise ParameterError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}") from None


def with_pendulum(params: Params, pendulum: str) -> Params:
    """Apply a pendulum mass distribution.

    ``inertia`` keeps I; ``point-mass`` sets I = 0 (seed 001's "rod" model,
    whose formulas assume I = 0); ``uniform-rod`` sets I = m (2l)^2 / 12 for a
    uniform rod of length 2l (seed 000 eq. 11).

    Parameters
    ----------
    params : Params
        The parameters to start from.
    pendulum : str
        One of :data:`PENDULUMS`: ``inertia``, ``point-mass`` or ``uniform-rod``.

    Returns
    -------
    Params
        ``params`` with I [kg m^2] as the distribution sets it.
    """
    if pendulum == "inertia":
        return params
    if pendulum == "point-mass":
        return params.replace(I=0.0)
    if pendulum == "uniform-rod":
        return params.replace(I=params.m * (2 * params.l) ** 2 / 12)
    raise ParameterError(f"unknown pendulum {pendulum!r}; known: {', '.join(PENDULUMS)}")


def parse_assignments(items: Iterable[str], option: str = "--set") -> dict[str, float]:
    """Parse ``KEY=VALUE`` strings (from ``--set``, or ``option``) into a mapping.

    Parameters
    ----------
    items : iterable of str
        ``KEY=VALUE`` strings; keys are parameter names (M m b l I g c) or motor constants
        (R Kt Ke N r), values in their SI units.
    option : str
        The command-line option the strings came from, named in error messages.

    Returns
    -------
    dict of str to float
        The values by key (unvalidated: :class:`Params` validates).
    """
    out: dict[str, float] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ParameterError(f"{option} expects KEY=VALUE, got {item!r}")
        if key not in _BOUNDS and key not in MOTOR_NAMES:
            known = ", ".join((*_BOUNDS, *MOTOR_NAMES))
            raise ParameterError(f"unknown parameter {key!r} in {option}; known: {known}")
        try:
            out[key] = float(text)
        except ValueError:
            raise ParameterError(f"parameter {key} in {option} must be a number, got {text.strip()!r}") from None
    return out


def read_preset_file(path) -> tuple[dict[str, float], dict[str, float] | None]:
    """A preset TOML (as ``invpend identify`` writes): a ``[parameters]`` table
    of any of M m b l I g c and an optional ``[motor]`` table of R Kt Ke N r.
    Returns the two mappings (unvalidated values; :func:`build_params` and
    :func:`build_motor` validate).

    Parameters
    ----------
    path : str or os.PathLike
        The TOML (or JSON) file.

    Returns
    -------
    tuple of (dict of str to float, dict of str to float or None)
        The ``[parameters]`` values (SI units) and the ``[motor]`` values, or None without a
        ``[motor]`` table.
    """
    data = readers.load_mapping(path, "preset")
    where = f"preset file {str(path)!r}"
    readers.check_keys(data, {"parameters", "motor", "uncertainty", "identified"}, {"parameters"}, where)
    tables = []
    for key, names in (("parameters", PARAMETER_NAMES), ("motor", MOTOR_NAMES)):
        table = data.get(key)
        if table is None:
            tables.append(None)
            continue
        if not isinstance(table, dict):
            raise ParameterError(f"{where}: [{key}] must be a table")
        readers.check_keys(table, set(names), set(), f"[{key}] of {where}")
        for k, v in table.items():
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ParameterError(f"{where}: {key}.{k} must be a number, got {v!r}")
        tables.append({k: float(v) for k, v in table.items()})
    return tables[0], tables[1]


def build_params(
    preset_name: str = "problem4",
    overrides: Mapping[str, float] | None = None,
    pendulum: str = "inertia",
    preset_file: str | None = None,
) -> Params:
    """Preset (or the preset named, then a preset file's values), then
    overrides, then the pendulum mass distribution.

    Parameters
    ----------
    preset_name : str
        A key of :data:`PRESETS`.
    overrides : mapping of str to float, optional
        Parameter values that replace the preset's (SI units, e.g. ``{"b": 0.0}``).
    pendulum : str
        One of :data:`PENDULUMS`, applied last (see :func:`with_pendulum`).
    preset_file : str, optional
        A preset TOML (see :func:`read_preset_file`) whose ``[parameters]`` replace the preset's.

    Returns
    -------
    Params
        The validated parameters.
    """
    params = preset(preset_name)
    if preset_file is not None:
        params = params.replace(**read_preset_file(preset_file)[0])
    if overrides:
        if "I" in overrides and pendulum != "inertia":
            raise ParameterError(f"--pendulum {pendulum} sets I itself; drop the I override or use --pendulum inertia")
        params = params.replace(**dict(overrides))
    return with_pendulum(params, pendulum)


def build_motor(preset_file: str | None, overrides: Mapping[str, float] | None = None) -> Motor | None:
    """The motor of a preset file's ``[motor]`` table, with overrides; None without one.

    Parameters
    ----------
    preset_file : str or None
        A preset TOML with an optional ``[motor]`` table (see :func:`read_preset_file`).
    overrides : mapping of str to float, optional
        Motor constants that replace the file's (``R`` [ohm], ``Kt`` [N m/A], ``Ke`` [V s/rad],
        ``N`` [-], ``r`` [m]).

    Returns
    -------
    Motor or None
        The validated motor, or None when neither gives one.
    """
    table = read_preset_file(preset_file)[1] if preset_file is not None else None
    overrides = dict(overrides or {})
    if table is None and not overrides:
        return None
    merged = (table or {}) | overrides
    missing = [k for k in MOTOR_NAMES if k not in merged]
    if missing:
        raise ParameterError(f"the motor needs {', '.join(missing)} too (a [motor] table in --preset-file)")
    return Motor(**merged)
