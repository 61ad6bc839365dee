"""The environments' options beyond the physics (issue 31, points 2-6): the
bridge as a drop-in for CartPole code that touches ``env.unwrapped``, the
normalised action, reset to a given state, the constraint signals safe RL
reads, and the observation spaces.  Held against Gymnasium's own CartPole-v1,
the environments' documented formulas and their own plain runs."""

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.envs.classic_control.cartpole import CartPoleEnv  # noqa: E402

import invpend.envs  # noqa: E402, F401 - registers the ids
from invpend.errors import InvpendError  # noqa: E402

BRIDGE = "invpend/GymnasiumCartPole-v1"
ATTRIBUTES = ("x_threshold", "theta_threshold_radians", "force_mag", "tau", "gravity", "masscart", "masspole",
              "length", "polemass_length", "total_mass", "kinematics_integrator")  # fmt: skip


def _make(env_id, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(env_id, **kw)


# ---------------------------------------------------------------- point 2: the bridge as a drop-in


def test_the_bridge_has_gymnasiums_attributes():
    ours, ref = _make(BRIDGE).unwrapped, CartPoleEnv()
    for name in ATTRIBUTES:
        assert getattr(ours, name) == getattr(ref, name), name
    ours.reset(seed=3)
    ref.reset(seed=3)
    np.testing.assert_array_equal(ours.state, ref.state)  # Gymnasium's order [x, x_dot, theta, theta_dot]
    assert ours.steps_beyond_terminated is None
    with pytest.raises(AttributeError):
        ours.total_mass = 2.0  # derived: computed from the plant, never stored
    with pytest.raises(ValueError):
        ours.state[0] = 1.0  # a copy: changing it would change nothing, so it cannot be changed


@pytest.mark.parametrize(("integrator", "gymnasiums"), [("euler", "euler"), ("semi-implicit", "semi-implicit euler")])
@pytest.mark.parametrize("sutton_barto", [False, True])
def test_the_bridge_steps_as_cartpole_from_any_state_set_in_both(integrator, gymnasiums, sutton_barto):
    """The same state set in both (``unwrapped.state = s``, as CartPole code does),
    then the same actions: observations bit for bit, rewards (Sutton-Barto's
    included, after termination too) and terminations equal; the float64 states
    to 1e-14 after six steps (invpend's one dynamics function orders its
    arithmetic otherwise: a step differs by at most one rounding, 2.2e-16)."""
    ours = _make(BRIDGE, integrator=integrator, sutton_barto_reward=sutton_barto).unwrapped
    ref = CartPoleEnv(sutton_barto_reward=sutton_barto)
    ref.kinematics_integrator = gymnasiums
    ours.reset(seed=0)
    ref.reset(seed=0)
    rng = np.random.default_rng(4)
    terminations = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Gymnasium's warning about steps after termination
        for _ in range(300):
            s = rng.uniform(-1, 1, 4) * [2.4, 2.0, 0.21, 2.0]
            ours.state = s
            ref.state = s.copy()
            ours.steps_beyond_terminated = ref.steps_beyond_terminated = None
            for a in rng.integers(0, 2, 6):
                got, expected = ours.step(int(a)), ref.step(int(a))
                np.testing.assert_array_equal(got[0], expected[0])
                assert got[1:] == expected[1:]
                np.testing.assert_allclose(ours.state, ref.state, rtol=0, atol=1e-14)
                terminations += expected[2]
    assert terminations > 100  # steps past termination compared as well


def test_sutton_barto_keyword_in_make_and_make_vec():
    assert _make(BRIDGE, sutton_barto_reward=True).unwrapped.config.reward == "sutton-barto"
    assert _make(BRIDGE, sutton_barto_reward=False).unwrapped.config.reward == "alive"
    vec = gym.make_vec(BRIDGE, num_envs=2, vectorization_mode="vector_entry_point", sutton_barto_reward=True)
    ref = gym.make_vec("CartPole-v1", num_envs=2, vectorization_mode="vector_entry_point", sutton_barto_reward=True)
    vec.reset(seed=1)
    ref.reset(seed=1)
    for _ in range(60):
        a = np.array([1, 1])
        np.testing.assert_array_equal(vec.step(a)[1], ref.step(a)[1])
    with pytest.raises(InvpendError, match="sutton_barto_reward=True contradicts reward='alive'"):
        _make(BRIDGE, sutton_barto_reward=True, reward="alive")
