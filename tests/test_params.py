import dataclasses
import math

import pytest

from invpend import ParameterError, Params
from invpend.params import PRESETS, build_params, parse_assignments, with_pendulum


def test_problem4_preset_is_the_problem_statement():
    # seed 001, Problem 4: M = 1.42, m = 0.12, b = 0.1, l = 0.188, J = I = 0.0014 (SI), g = 9.8 (its code)
    p = PRESETS["problem4"]
    assert (p.M, p.m, p.b, p.l, p.I, p.g) == (1.42, 0.12, 0.1, 0.188, 0.0014, 9.8)


def test_pid_preset_uses_the_pid_codes_inertia():
    # seed 001, PID code: I = 0.014
    assert PRESETS["problem4-pid"] == PRESETS["problem4"].replace(I=0.014)


def test_derived_values_follow_replacements():
    p = PRESETS["problem4"]
    q = p.replace(m=0.5)
    assert q.total_mass == pytest.approx(1.92)
    assert q.delta == pytest.approx(q.I * (q.M + q.m) + q.M * q.m * q.l**2)
    # seed 001: p = I(M+m) + M m l^2 equals q = (M+m)(I+ml^2) - (ml)^2
    assert q.delta == pytest.approx((q.M + q.m) * (q.I + q.m * q.l**2) - (q.m * q.l) ** 2)


@pytest.mark.parametrize(
    "field,value",
    [
        ("M", 0.0),
        ("m", -0.1),
        ("l", 0.0),
        ("I", -1e-6),
        ("b", -0.1),
        ("g", 0.0),
        ("M", math.nan),
        ("g", math.inf),
    ],
)
def test_invalid_values_name_the_parameter(field, value):
    with pytest.raises(ParameterError, match=rf"parameter {field} "):
        PRESETS["problem4"].replace(**{field: value})


def test_zero_friction_and_inertia_are_allowed():
    p = PRESETS["problem4"].replace(b=0.0, I=0.0)
    assert p.b == 0.0 and p.I == 0.0


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PRESETS["problem4"].M = 2.0


def test_unknown_field_in_replace():
    with pytest.raises(ParameterError, match="unknown parameter 'k'"):
        PRESETS["problem4"].replace(k=1.0)


def test_pendulum_distributions():
    p = PRESETS["problem4"]
    assert with_pendulum(p, "inertia") is p
    assert with_pendulum(p, "point-mass").I == 0.0
    # seed 000 eq. 11: I = m (2l)^2 / 12
    assert with_pendulum(p, "uniform-rod").I == pytest.approx(0.12 * (2 * 0.188) ** 2 / 12)
    with pytest.raises(ParameterError, match="unknown pendulum"):
        with_pendulum(p, "sphere")


def test_parse_assignments():
    assert parse_assignments(["b=0", " M = 2 "]) == {"b": 0.0, "M": 2.0}
    with pytest.raises(ParameterError, match="unknown parameter 'q'"):
        parse_assignments(["q=1"])
    with pytest.raises(ParameterError, match="KEY=VALUE"):
        parse_assignments(["b"])
    with pytest.raises(ParameterError, match="must be a number"):
        parse_assignments(["b=abc"])


def test_build_params_rejects_inertia_with_a_shape():
    with pytest.raises(ParameterError, match="sets I itself"):
        build_params("problem4", {"I": 0.1}, "uniform-rod")


def test_type_checked():
    with pytest.raises(ParameterError, match="must be a number"):
        Params(M="1", m=0.1, b=0, l=0.2, I=0)
