"""The environments' options beyond the physics (issue 31, points 2-6): the
bridge as a drop-in for CartPole code that touches ``env.unwrapped``, the
normalised action, reset to a given state, the constraint signals safe RL
reads, and the observation spaces.  Held against Gymnasium's own CartPole-v1,
the environments' documented formulas and their own plain runs."""

import math
import warnings

import numpy as np
import pytest

from .conftest import require

gym = require("gymnasium")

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


# ---------------------------------------------------------------- point 3: the normalised action


@pytest.mark.parametrize("env_id", ["invpend/CartPoleBalance-v0", "invpend/CartPoleSwingUp-v0"])
def test_a_normalized_action_is_the_force_over_its_limit(env_id):
    """action="normalized": Box(-1, 1), a * max_force applied; the same run as
    the force in newtons, bit for bit, single and vector; beyond +-1 clipped as
    beyond +-max_force."""
    from gymnasium.utils.env_checker import check_env

    fmax = 7.0
    unit, newton = _make(env_id, action="normalized", max_force=fmax), _make(env_id, max_force=fmax)
    assert unit.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (its advice on the velocities' infinite bounds)
        warnings.filterwarnings("error", message=".*[Aa]ction")  # Gymnasium's checker: no word on the action
        check_env(_make(env_id, action="normalized").unwrapped, skip_render_check=True)
        with pytest.raises(UserWarning, match="normalized"):  # as it had on the force in newtons
            check_env(_make(env_id).unwrapped, skip_render_check=True)
    unit.reset(seed=1)
    newton.reset(seed=1)
    for a in np.random.default_rng(0).uniform(-1.3, 1.3, 200).astype(np.float32):
        got = unit.step(np.array([a]))
        expected = newton.step(np.array([float(a) * fmax]))
        np.testing.assert_array_equal(got[0], expected[0])
        assert got[1:4] == expected[1:4]
        if got[2]:
            break
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", action="normalized")
    ref = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    vec.reset(seed=2)
    ref.reset(seed=2)
    A = np.random.default_rng(1).uniform(-1, 1, (50, 3, 1)).astype(np.float32)
    for a in A:
        np.testing.assert_array_equal(vec.step(a)[0], ref.step(a.astype(float) * 10.0)[0])
    with pytest.raises(InvpendError, match="action must be one of discrete, got 'normalized'"):
        _make(BRIDGE, action="normalized")


# ---------------------------------------------------------------- point 4: reset to a state, reset options


@pytest.mark.parametrize("env_id", invpend.envs.IDS)
def test_reset_to_a_given_state_in_the_observations_order(env_id):
    s = [0.3, -0.2, 0.1, 0.4]
    env = _make(env_id)
    obs, _ = env.reset(seed=0, options={"state": s})
    np.testing.assert_array_equal(obs, np.array(s, dtype=obs.dtype))
    # the state asked for, in the observation's order and sign: the plant's theta is the observed one
    z = env.unwrapped.state
    if env_id == BRIDGE:
        np.testing.assert_array_equal(z, s)
    else:
        np.testing.assert_array_equal(z, [s[2], s[3], s[0], s[1]])  # problem4 [theta, theta_dot, x, x_dot]
    vec = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    rows = np.array([s, np.zeros(4), [-0.1, 0, 0.05, 0]])
    obs, _ = vec.reset(seed=0, options={"state": rows})
    np.testing.assert_array_equal(obs, rows.astype(obs.dtype))
    obs, _ = vec.reset(seed=0, options={"state": s})  # one state for all
    np.testing.assert_array_equal(obs, np.tile(np.array(s, dtype=obs.dtype), (3, 1)))
    # the single env's next step from a state set so equals the vector env's row from it
    single = _make(env_id)
    single.reset(seed=0, options={"state": s})
    a = 1 if env_id == BRIDGE else np.array([2.0], dtype=np.float32)
    va = np.ones(3, dtype=np.int64) if env_id == BRIDGE else np.full((3, 1), 2.0, dtype=np.float32)
    np.testing.assert_array_equal(vec.step(va)[0][0], single.step(a)[0])


@pytest.mark.parametrize("env_id", invpend.envs.IDS)
def test_unknown_or_inapplicable_reset_options_are_refused(env_id):
    env = _make(env_id)
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    bad = [({"lo": 0.1}, "unknown reset option 'lo'"), ({"state": [1, 2, 3]}, "state must be 4 finite"),
           ({"state": [0, 0, np.nan, 0]}, "state must be 4 finite"),
           ]  # fmt: skip
    if env_id == "invpend/CartPoleSwingUp-v0":  # its start is dm_control's, not a uniform draw: no bounds
        bad += [({"low": -0.1, "high": 0.1}, "unknown reset option 'high'; this environment takes: state")]
    else:
        bad += [({"state": [0, 0, 0, 0], "low": -0.1}, "state or low/high")]
    for options, match in bad:
        for e in (env, vec):
            with pytest.raises(InvpendError, match=match):
                e.reset(seed=0, options=options)
    if env_id != "invpend/CartPoleSwingUp-v0":  # low / high still work as in Gymnasium
        obs, _ = env.reset(seed=0, options={"low": 0.2, "high": 0.3})
        assert np.all((obs >= 0.2) & (obs <= 0.3))


# ---------------------------------------------------------------- point 5: the signals safe RL needs


def _violations(x, theta, force, bounds):
    """The documented formula, written out: g = |v| - bound, violated when g >= 0."""
    g = np.array([abs(x) - bounds[0], abs(theta) - bounds[1], abs(force) - bounds[2]])
    return g, g >= 0


@pytest.mark.parametrize("env_id", ["invpend/CartPoleBalance-v0", BRIDGE])
def test_constraint_values_violations_and_cost_each_step(env_id):
    bounds = {"track": 0.05, "angle": 0.03, "force": 8.0}
    env = _make(env_id, constraints=bounds, theta_limit=0.5, x_limit=1.5)
    plain = _make(env_id, theta_limit=0.5, x_limit=1.5)
    b = list(bounds.values())
    rng = np.random.default_rng(3)
    seen = np.zeros(3, dtype=int)
    for seed in range(3):
        env.reset(seed=seed)
        plain.reset(seed=seed)
        for _ in range(200):
            if env_id == BRIDGE:
                a = int(rng.integers(0, 2))
                f = 10.0 if a else -10.0
            else:
                f = float(np.float32(rng.uniform(-10, 10)))
                a = np.array([f], dtype=np.float32)
            obs, r, term, trunc, info = env.step(a)
            expected = plain.step(a)
            np.testing.assert_array_equal(obs, expected[0])  # the signals change nothing of the run
            assert (r, term, trunc) == expected[1:4] and expected[4] == {}
            x, theta = float(obs[0]), float(obs[2])  # (no noise: the observation is the state)
            g, v = _violations(x, theta, f, b)
            np.testing.assert_allclose(info["constraint_values"], g, rtol=0, atol=1e-6)  # float32 observations
            np.testing.assert_array_equal(info["constraint_violations"], v)
            assert info["cost"] == v.sum()
            seen += v
            if term or trunc:
                break
    assert np.all(seen > 0) and np.any(seen < 200)  # each constraint met and violated


def test_violations_can_end_the_episode():
    env = _make("invpend/CartPoleBalance-v0", constraints={"track": 0.1}, on_violation="terminate", theta_limit=np.inf)
    env.reset(seed=0)
    steps = 0
    while True:
        obs, r, term, trunc, info = env.step(np.array([5.0], dtype=np.float32))
        steps += 1
        assert bool(info["constraint_violations"][0]) == term  # ends exactly at the first violation
        if term:
            break
    assert abs(obs[0]) >= 0.1 and 1 < steps < 100 and r == 1.0


def test_swingup_end_stop_contact_and_its_penalty():
    """The cart pushed against the end stop: info["end_stop"] says so, and
    end_stop_penalty takes that much off every such step's reward."""
    kw = dict(constraints=["track"])
    free = _make("invpend/CartPoleSwingUp-v0", **kw)
    fined = _make("invpend/CartPoleSwingUp-v0", end_stop_penalty=0.25, **kw)
    for e in (free, fined):
        e.reset(seed=0)
    contacts = 0
    for _ in range(300):
        a = np.array([10.0], dtype=np.float32)
        o1, r1, *_, i1 = free.step(a)
        o2, r2, *_, i2 = fined.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert i1["end_stop"] == i2["end_stop"] == (o1[0] == 0.8)
        assert r2 == pytest.approx(r1 - 0.25 * i1["end_stop"], abs=1e-15)
        assert i1["constraint_violations"][0] == i1["end_stop"]  # the track's bound (0.8 m) reached
        contacts += i1["end_stop"]
    assert contacts > 200
    with pytest.raises(InvpendError, match="SwingUp only"):
        _make("invpend/CartPoleBalance-v0", end_stop_penalty=1.0)


@pytest.mark.parametrize("env_id", invpend.envs.IDS)
@pytest.mark.parametrize("on_violation", ["cost", "terminate"])
def test_vector_signals_are_the_single_envs_row_by_row(env_id, on_violation):
    """The vector env's info arrays (masked at the rows reset that step, as
    Gymnasium's vector info) equal the single env's, row by row, termination
    by a violation and its autoreset included."""
    kw = dict(constraints={"track": 0.2, "angle": 0.1, "force": 9.0}, on_violation=on_violation)
    if env_id == "invpend/CartPoleSwingUp-v0":
        kw.update(end_stop_penalty=0.5)
    vec = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point", action_delay=True, **kw)
    single = _make(env_id, action_delay=True, **kw)
    vec.reset(seed=4)
    single.reset(seed=4)
    rng = np.random.default_rng(0)
    ended = compared = 0
    pending_reset = False
    for _ in range(300):
        if env_id == BRIDGE:
            a = int(rng.integers(0, 2))
            va = np.array([a])
        else:
            a = np.array([rng.uniform(-10, 10)], dtype=np.float32)
            va = a[None, :]
        obs, r, term, trunc, info = vec.step(va)
        if pending_reset:  # the vector env's next-step autoreset: this row was put at its start
            assert not info["_cost"][0] and info["cost"][0] == 0
            pending_reset = False
            single.reset()
            continue
        s = single.step(a)
        np.testing.assert_array_equal(obs[0], s[0])
        assert (r[0], term[0]) == (s[1], s[2])
        assert info["_cost"][0]
        for key in s[4]:
            np.testing.assert_array_equal(info[key][0], s[4][key])
        compared += 1
        if term[0] or trunc[0]:
            ended += 1
            pending_reset = True
    assert compared > 100 and ended >= (3 if on_violation == "terminate" else 0)


# ---------------------------------------------------------------- point 6: the spaces


@pytest.mark.parametrize("env_id", invpend.envs.IDS)
def test_finite_observation_bounds_hold_every_observation(env_id):
    """Finite bounds where the episode ends or the track stops (twice the
    termination thresholds, Gymnasium's rule; the track and pi on SwingUp): every
    observation of random episodes up to their end lies inside."""
    env = _make(env_id)
    space = env.observation_space
    finite = np.isfinite(space.high)
    expected = {"invpend/CartPoleBalance-v0": [1.6, 0.4189], "invpend/CartPoleSwingUp-v0": [0.8, math.pi],
                BRIDGE: [4.8, 0.4189]}[env_id]  # fmt: skip
    np.testing.assert_allclose(space.high[[0, 2]], expected, rtol=1e-4)
    assert list(finite) == [True, False, True, False]
    env.action_space.seed(0)
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        for _ in range(300):
            assert space.contains(obs), obs
            obs, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                break
        assert space.contains(obs), obs
    noisy = _make(env_id, obs_noise=0.01).observation_space.high
    assert not np.isfinite(noisy[0]) and (np.isfinite(noisy[2]) == (env_id == "invpend/CartPoleSwingUp-v0"))


@pytest.mark.parametrize("env_id", invpend.envs.IDS)
def test_obs_dtype(env_id):
    default = np.float32 if env_id == BRIDGE else np.float64
    for dtype in (None, "float32", "float64", np.float32):
        env = _make(env_id, **({} if dtype is None else {"obs_dtype": dtype}))
        want = default if dtype is None else np.dtype(dtype).type
        obs, _ = env.reset(seed=0)
        assert obs.dtype == want and env.observation_space.dtype == want
        step = env.step(env.action_space.sample())[0]
        assert step.dtype == want
        vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", obs_dtype=want)
        assert vec.reset(seed=0)[0].dtype == want and vec.single_observation_space.dtype == want
    with pytest.raises(InvpendError, match="obs_dtype"):
        _make(env_id, obs_dtype="int8")
