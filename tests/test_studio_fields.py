"""Every input of the studio maps onto a field of the scenario spec, with that field's default and bounds."""

from __future__ import annotations

import dataclasses
import math
import re

import pytest

from .conftest import require

require("panel")
require("tomli_w")

from pydantic_core import PydanticUndefined  # noqa: E402

from invpend.app import scenarios  # noqa: E402
from invpend.params import PRESETS  # noqa: E402
from invpend.specs import scenario_spec as ss  # noqa: E402
from invpend.studio import core, fields  # noqa: E402

#: the controller each field is read by (the rest are read with any)
READ_BY = {
    **{f"su_{k}": "swing-up" for k in core.SWING_UP_KEYS},
    "horizon": "mpc", "mpc_x_max": "mpc", "mpc_theta_max": "mpc", "poles": "place", "observer_poles": "lqr",
    **{f"cart_{k}": "double-pid" for k in ("kp", "ki", "kd", "tau")}, "kp": "pid", "ki": "pid", "kd": "pid",
    "tau": "pid",
}  # fmt: skip
#: the inputs whose 0 means "none" on the page (the spec's None: no limit, no bound, continuous)
ZERO_IS_NONE = set(core.ZERO_IS_NONE)


def test_every_page_field_is_a_spec_field_with_its_default():
    """Each :class:`Settings` field is one entry of fields.FIELDS naming a spec model and field that exist; its
    default is that field's (None as the page's "none": 0, "" or "none"; a log slider's is log10 of the weight;
    the parameters' the default preset's), except the page's own ramp duration and the fields the spec requires."""
    names = [f.name for f in dataclasses.fields(core.Settings)]
    assert names == [f.name for f in fields.FIELDS]
    s = core.Settings()
    for f in fields.FIELDS:
        v = getattr(s, f.name)
        if f.name in fields.REQUIRED_START:  # the spec requires it (or takes it from a file): the page's value
            assert f.name in ("poles", "observer_poles") or f.spec is ss.MotorSpec, f.name
            continue
        if f.spec is None:
            assert f.name in fields.PAGE_ONLY and v == fields.PAGE_ONLY[f.name]
            continue
        assert f.key in f.spec.model_fields, f.name
        d = f.spec.model_fields[f.key].default
        assert d is not PydanticUndefined, f.name
        if f.spec is ss.ParameterSet:
            expected = getattr(PRESETS[ss.ModelSpec.model_fields["preset"].default], f.key)
        elif f.kind == "log":
            expected = 0.0 if d is None else math.log10(d)
        elif d == ():
            expected = "pulse"  # no disturbance: the page offers a pulse, of magnitude 0
        elif isinstance(d, tuple):
            expected, v = d, tuple(float(x) for x in v.split(","))
        elif d is None:
            expected = {"float": 0.0, "int": 0, "text": "", "select": "none"}[f.kind]
        elif isinstance(d, ss.Spec):  # a table: its type (the controller's), or none given (no reference)
            expected = getattr(d, "type", "none")
        else:
            expected = d
        assert v == expected and type(v) is type(expected), (f.name, v, expected)


def test_the_defaults_scenario_is_the_spec_s_defaults():
    """The page's default inputs written as a scenario parse to the same spec as an empty scenario file, table by
    table, and design the same LQR (gain and poles)."""
    mine = scenarios.spec(core.scenario_data(core.Settings()), name="studio")
    empty = scenarios.spec({}, name="studio")
    for table in ("reference", "disturbance", "noise", "actuator", "sampling", "simulation", "limits"):
        assert getattr(mine, table) == getattr(empty, table), table
    a, b = scenarios.parse(core.scenario_data(core.Settings())), scenarios.parse({})
    assert a.design.as_dict() == b.design.as_dict()
    assert a.loop.params == b.loop.params
    assert (a.z0 == b.z0).all()


def _with(name: str, value):
    s = core.Settings(controller=READ_BY.get(name, "lqr"))
    if name == "observer_poles":
        s = s.replace(observer="place")
    if name in ("ref_start",):
        s = s.replace(ref_kind="step")
    if name in ("d_start", "d_width"):
        s = s.replace(d_mag=1.0)
    if name in ("qi",):
        s = s.replace(tracking="integral")
    if name.startswith("motor_"):
        s = s.replace(input="voltage")
    if name.startswith("mpc_") or name == "horizon":
        s = s.replace(ts=0.02)
    if name == "noise_seed":
        s = s.replace(noise_theta=1e-3, ts=0.01)
    return s.replace(**{name: value})


BOUNDED = [f for f in fields.FIELDS if f.bounds and f.kind in ("float", "int", "log")]


@pytest.mark.parametrize("f", BOUNDED, ids=[f.name for f in BOUNDED])
def test_every_bound_is_the_spec_s(f):
    """Each bound of the spec field (gt, ge, le) holds on the page: a value past it is refused with a message
    next to the field's group (a 0 meaning "none" is the spec's None), a value inside it is taken."""
    b = f.bounds
    if f.kind == "log":  # the weight 10**v > 0: every slider value is inside
        assert b == {"gt": 0.0}
        return
    tiny = lambda x: 1e-6 * max(1.0, abs(x))  # noqa: E731
    outside, inside = [], [fields.page_default(f)]
    if "gt" in b:
        outside.append(b["gt"] - 1.0 if f.name in ZERO_IS_NONE else b["gt"])
    if "ge" in b:
        outside.append(b["ge"] - (1 if f.kind == "int" else tiny(b["ge"])))
        inside.append(b["ge"])
    if "le" in b:
        outside.append(b["le"] + (1 if f.kind == "int" else tiny(b["le"])))
    if f.kind == "int":
        outside, inside = [int(v) for v in outside], [int(v) for v in inside]
    for v in outside:
        with pytest.raises(core.StudioInputError) as exc:
            core.build_scenario(_with(f.name, v))
        assert exc.value.field == core.field_of_setting(f.name), (f.name, v, str(exc.value))
    for v in inside:  # the default, and an inclusive bound
        core.build_scenario(_with(f.name, v))


def test_every_unit_on_the_page_is_the_spec_s():
    """The unit in a widget's label (in brackets) is the unit the spec's description gives its field."""
    for f in fields.FIELDS:
        page = re.search(r"\[([^\]]+)\]", f.label)
        if page and f.unit and f.name not in ("f_max",):
            assert page.group(1) == f.unit, (f.name, page.group(1), f.unit)
