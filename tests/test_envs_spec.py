"""The environments' options are the fields of their typed specs
(:mod:`invpend.specs.env_spec`): every option an environment takes is a spec
field, documented, with the spec's default as the environment's default and the
spec's bounds as the bounds the environment enforces; where an option means a
scenario key (the control period, the force limit, the track and angle limits,
the noise, the pendulum model), its bounds are that key's (issue 27)."""

import math
import re
import typing
import warnings

import numpy as np
import pytest

from .conftest import require

gym = require("gymnasium")

import invpend.envs  # noqa: E402, F401 - registers the ids
from invpend.envs import _kernels  # noqa: E402
from invpend.envs.cartpole import _OPTIONS_DOC  # noqa: E402
from invpend.errors import InvpendError  # noqa: E402
from invpend.params import PRESETS  # noqa: E402
from invpend.specs import env_spec  # noqa: E402
from invpend.specs.scenario_spec import Actuator, Limits, ModelSpec, Noise, Sampling  # noqa: E402

TASKS = {"invpend/CartPoleBalance-v0": "balance", "invpend/CartPoleSwingUp-v0": "swingup",
         "invpend/GymnasiumCartPole-v1": "gymnasium"}  # fmt: skip
#: options whose EnvConfig field has the option's own name and value
SAME_NAME = ("pendulum", "dt", "integrator", "max_force", "x_limit", "theta_limit", "reward", "R", "action_delay",
             "action", "obs_dtype", "on_violation", "end_stop_penalty")  # fmt: skip


def _make(env_id, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(env_id, **kw)


@pytest.mark.parametrize("env_id", TASKS)
def test_every_option_is_a_documented_spec_field_with_the_envs_default(env_id):
    spec = env_spec.ENV_SPECS[TASKS[env_id]]
    fields = spec.model_fields
    entries = [line for line in _OPTIONS_DOC.splitlines() if line.startswith("    ``")]  # "    ``name``[, ``name``]"
    documented = {name for line in entries for name in re.findall(r"``(\w+)``", line)}
    bridge_only = {"sutton_barto_reward"}
    assert set(fields) - bridge_only == documented  # every option documented, every documented one an option
    cfg = _make(env_id).unwrapped.config
    for name in SAME_NAME:
        assert getattr(cfg, name) == fields[name].default, name
    preset = fields["preset"].default
    assert cfg.base == (env_spec.GYMNASIUM_CARTPOLE if preset == "gymnasium" else PRESETS[preset])
    np.testing.assert_array_equal(cfg.Q, fields["Q"].default)
    np.testing.assert_array_equal(cfg.Q, np.eye(4))
    np.testing.assert_array_equal(cfg.obs_noise, fields["obs_noise"].default)
    assert cfg.randomize == () and fields["randomize"].default == {}
    assert cfg.constraints == () and fields["constraints"].default == {}
    # the task's defaults, as the docstrings state them
    expected = {"balance": (0.02, 0.8, 12 * 2 * math.pi / 360, "exact", "float64"),
                "swingup": (0.01, 0.8, math.inf, "exact", "float64"),
                "gymnasium": (0.02, 2.4, 12 * 2 * math.pi / 360, "euler", "float32")}[TASKS[env_id]]  # fmt: skip
    assert (cfg.dt, cfg.x_limit, cfg.theta_limit, cfg.integrator, cfg.obs_dtype) == expected


def test_options_that_mean_a_scenario_key_have_its_bounds():
    for spec in env_spec.ENV_SPECS.values():
        f = spec.model_fields
        assert env_spec.bounds(f["dt"]) == env_spec.bounds(Sampling.model_fields["time"]) == {"gt": 0.0}
        assert env_spec.bounds(f["max_force"]) == env_spec.bounds(Actuator.model_fields["max_force"])
        assert env_spec.bounds(f["x_limit"]) == env_spec.bounds(Limits.model_fields["x"])
        assert env_spec.bounds(f["theta_limit"]) == env_spec.bounds(Limits.model_fields["theta"])
        std = typing.get_args(f["obs_noise"].annotation)[0]  # tuple[Std, ...]: Std = Annotated[float, Field(...)]
        assert env_spec.bounds(typing.get_args(std)[1]) == env_spec.bounds(Noise.model_fields["x"]) == {"ge": 0.0}
        assert f["pendulum"].annotation == ModelSpec.model_fields["pendulum"].annotation
        assert set(typing.get_args(f["integrator"].annotation)) == set(_kernels.INTEGRATORS)


def _numeric_bounds():
    for env_id, task in TASKS.items():
        for name, field in env_spec.ENV_SPECS[task].model_fields.items():
            for kind, bound in env_spec.bounds(field).items():
                yield env_id, name, kind, bound


@pytest.mark.parametrize(("env_id", "name", "kind", "bound"), list(_numeric_bounds()))
def test_the_env_enforces_each_spec_bound(env_id, name, kind, bound):
    """At the bound and just beyond it: refused in one line naming the option;
    just inside: accepted (and the value is what the environment runs with)."""
    inside, outside = {"gt": (bound + 1e-3, bound), "ge": (bound, bound - 1e-3)}[kind]
    if name == "end_stop_penalty" and TASKS[env_id] != "swingup":
        inside = 0.0  # (a penalty applies to SwingUp only)
    assert getattr(_make(env_id, **{name: inside}).unwrapped.config, name) == inside
    with pytest.raises(InvpendError, match=rf"^{name} must be {'>' if kind == 'gt' else '>='} {bound:g}, got"):
        _make(env_id, **{name: outside})
