"""The Gymnasium environments: against Gymnasium's own CartPole, the engine,
closed forms, and the controllers of invpend.design."""

import importlib.metadata
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from .conftest import require

gym = require("gymnasium")

import invpend.envs  # noqa: E402
from invpend import conventions  # noqa: E402
from invpend.design.controllers import none  # noqa: E402
from invpend.design.lqr import lqr  # noqa: E402
from invpend.envs import _kernels  # noqa: E402
from invpend.errors import InvpendError  # noqa: E402
from invpend.extras import install_command  # noqa: E402
from invpend.models.linear import linearize  # noqa: E402
from invpend.models.nonlinear import force_for_cart_acceleration_core, state_derivative  # noqa: E402
from invpend.params import PROBLEM4, with_pendulum  # noqa: E402
from invpend.sim.blocks import Disturbance, Loop  # noqa: E402
from invpend.sim.loop import simulate  # noqa: E402
from invpend.sim.settings import STATES  # noqa: E402

GYM = conventions.GYMNASIUM
P4 = conventions.PROBLEM4


def _quiet_make(env_id, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(env_id, **kw)


@pytest.mark.parametrize("env_id", invpend.envs.IDS)
def test_check_env(env_id):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        # check_env's advice on unbounded / unnormalised boxes (our force is in newtons on purpose)
        warnings.simplefilter("ignore", UserWarning)
        check_env(gym.make(env_id).unwrapped)


def test_gymnasium_convention_is_gymnasiums_sign():
    """One Euler step of Gymnasium's CartPole equals z + tau f(z) of invpend's
    dynamics (uniform rod, Gymnasium's plant) through the gymnasium convention."""
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv

    ref = CartPoleEnv()
    ref.reset(seed=0)
    p = with_pendulum(invpend.envs.GYMNASIUM_CARTPOLE, "uniform-rod")
    rng = np.random.default_rng(1)
    for _ in range(50):
        s = rng.uniform(-0.3, 0.3, 4)
        action = int(rng.integers(0, 2))
        ref.state = s.copy()
        ref.steps_beyond_terminated = None
        ref.step(action)
        z = conventions.convert_state(s, GYM, P4)
        dz = state_derivative(p, z, 10.0 if action == 1 else -10.0)
        np.testing.assert_allclose(ref.state, s + 0.02 * conventions.convert_state(dz, P4, GYM), rtol=0, atol=1e-13)
    # the convention itself: a signed permutation that round-trips
    z = rng.normal(size=(5, 4))
    np.testing.assert_array_equal(conventions.convert_state(conventions.convert_state(z, P4, GYM), GYM, P4), z)
    assert GYM.states == ("x", "x_dot", "theta", "theta_dot") and GYM.angle_sign == P4.angle_sign == +1


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_bridge_equals_gymnasium_cartpole(seed):
    ref = gym.make("CartPole-v1")
    ours = gym.make("invpend/GymnasiumCartPole-v1")
    o1, _ = ref.reset(seed=seed)
    o2, _ = ours.reset(seed=seed)
    np.testing.assert_array_equal(o1, o2)
    assert o2.dtype == np.float32 and ours.observation_space == ref.observation_space
    rng = np.random.default_rng(100 + seed)
    episodes = 0
    for action in rng.integers(0, 2, 400):
        r1 = ref.step(int(action))
        r2 = ours.step(int(action))
        np.testing.assert_allclose(r2[0], r1[0], rtol=0, atol=1e-12)
        assert r2[1:4] == r1[1:4]
        np.testing.assert_allclose(ours.unwrapped.state, ref.unwrapped.state, rtol=0, atol=1e-12)  # Gymnasium's order
        if r1[2] or r1[3]:
            episodes += 1
            np.testing.assert_array_equal(ref.reset()[0], ours.reset()[0])
    assert episodes >= 5


@pytest.mark.parametrize("seed", [0, 7])
def test_bridge_vector_equals_gymnasium_vector_env(seed):
    n = 32
    ref = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    ours = gym.make_vec("invpend/GymnasiumCartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    assert ours.metadata["autoreset_mode"] == ref.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    o1, _ = ref.reset(seed=seed)
    o2, _ = ours.reset(seed=seed)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(seed)
    resets = 0
    for _ in range(300):
        a = rng.integers(0, 2, n)
        s1, s2 = ref.step(a), ours.step(a)
        np.testing.assert_allclose(s2[0], s1[0], rtol=0, atol=1e-12)
        for i in (1, 2, 3):
            np.testing.assert_array_equal(s2[i], s1[i])
        resets += int(s1[2].sum() + s1[3].sum())
    assert resets > 50


def test_exact_mode_equals_the_engine():
    """A held-force sequence stepped by Balance in exact mode is the engine's
    open loop with that force as a series disturbance (as test_stepper), and the
    exact solution.  The engine runs at rtol 1e-12 here: at its default 1e-10 its
    own error on this 2 s fall (pendulum swinging through 6 rad at up to 13 rad/s)
    is 4.7e-9 against the reference below, exact mode's (DOP853 at 1e-10) 4.1e-11."""
    dt, n = 0.02, 100
    env = _quiet_make("invpend/CartPoleBalance-v0", theta_limit=np.inf, x_limit=np.inf, max_force=5.0)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(7)
    forces = rng.uniform(-3, 3, n)
    z0 = env.unwrapped.state
    zs, observed = [z0], [obs]
    for u in forces:
        obs, *_ = env.step(np.array([u], dtype=np.float32))
        zs.append(env.unwrapped.state)
        observed.append(obs)
    applied = forces.astype(np.float32).astype(float)  # the action space is float32
    loop = Loop(
        params=PROBLEM4,
        controller=none(STATES),
        disturbances=(Disturbance("series", times=tuple(k * dt for k in range(n)), values=tuple(applied)),),
        theta_limit=float("inf"),
    )
    tr = simulate(loop, z0, duration=n * dt, output_dt=dt, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(np.array(zs), tr.z, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array(observed), conventions.convert_state(tr.z, P4, GYM), rtol=0, atol=1e-9)
    # the exact solution: scipy's DOP853 at rtol 1e-13, period by period from the same start
    ref = [z0]
    for u in applied:
        f = lambda t, z, u=u: state_derivative(PROBLEM4, z, u)  # noqa: E731
        ref.append(solve_ivp(f, (0, dt), ref[-1], method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1])
    np.testing.assert_allclose(np.array(zs), np.array(ref), rtol=0, atol=2e-10)


def test_exact_mode_equals_simulate_at_its_defaults_period_by_period():
    """Issue 13's claim as a user meets it: Balance near upright under an LQR
    policy with a random push, each control period against ``invpend simulate``
    (the engine at its DEFAULT tolerances) from the same state with the same held
    force, to 1e-9 (measured: 1.1e-12).  Period by period, because a replay of
    the whole held-force sequence is open loop about the upright, which
    amplifies any difference by e^(6.45 t): over 1 s the engine's own
    default-tolerance error alone grows to 1.3e-9, over 2 s to 8e-7."""
    dt = 0.02
    K = lqr(linearize(PROBLEM4), Q=np.diag([1.0, 1.0, 10.0, 1.0])).K.ravel()
    env = _quiet_make("invpend/CartPoleBalance-v0")
    env.reset(seed=0)
    push = np.random.default_rng(5).uniform(-1, 1, 100)
    worst, tilt = 0.0, 0.0
    for k in range(100):
        z0 = env.unwrapped.state
        u = float(np.float32(np.clip(-K @ z0 + push[k], -10, 10)))
        assert not env.step(np.array([u], dtype=np.float32))[2]
        loop = Loop(
            params=PROBLEM4,
            controller=none(STATES),
            disturbances=(Disturbance("series", times=(0.0,), values=(u,)),),
            theta_limit=float("inf"),
        )
        z1 = simulate(loop, z0, duration=dt, output_dt=dt).z[-1]
        worst = max(worst, np.abs(env.unwrapped.state - z1).max())
        tilt = max(tilt, abs(z0[0]))
    assert worst < 1e-9 and 0.01 < tilt < 0.2  # near upright, but moving


def test_lqr_keeps_balance_up_and_the_quadratic_reward_is_the_lqr_cost():
    env = _quiet_make("invpend/CartPoleBalance-v0", reward="quadratic", Q=[1, 1, 1, 1], R=1.0)
    p = env.unwrapped.params
    K = lqr(linearize(p, convention="gymnasium")).K[0]  # gain on the observation itself
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        total, expected, steps = 0.0, 0.0, 0
        while True:
            u = float(np.clip(-K @ obs, -10, 10))
            expected -= (obs @ obs + float(np.float32(u)) ** 2) * 0.02
            obs, r, terminated, truncated, _ = env.step(np.array([u], dtype=np.float32))
            total += r
            steps += 1
            assert not terminated
            if truncated:
                break
        assert steps == 500 and abs(obs[2]) < 1e-3 and abs(obs[0]) < 1e-2
        assert total == pytest.approx(expected, rel=1e-12)
    alive = _quiet_make("invpend/CartPoleBalance-v0")
    obs, _ = alive.reset(seed=0)
    assert sum(alive.step(np.array([np.clip(-K @ obs, -10, 10)], dtype=np.float32))[1] for _ in range(1)) == 1.0


def _energy_swing_up(p, K):
    """Astrom-Furuta energy control of the cart acceleration (README's swing-up
    settings), its force from the model, latched hand-over to LQR."""
    J = p.I + p.m * p.l**2
    state = {"caught": False}

    def policy(o):
        x, xd, th, thd = o
        if state["caught"] or (abs(th) < 0.35 and abs(thd) < 3.0):
            state["caught"] = True
            return -K @ o
        E = 0.5 * J * thd**2 + p.m * p.g * p.l * (np.cos(th) - 1)
        a = np.clip(8.0 * E * (1.0 if thd * np.cos(th) >= 0 else -1.0), -8.0, 8.0) - 2.0 * x - 2.0 * xd
        return force_for_cart_acceleration_core(p.M, p.m, p.b, p.l, p.I, p.g, p.c, th, thd, xd, a)

    return policy, state


def test_energy_swing_up_solves_swing_up():
    env = _quiet_make("invpend/CartPoleSwingUp-v0")
    p = env.unwrapped.params
    K = lqr(linearize(p, convention="gymnasium"), Q=np.diag([10, 1, 10, 1]), R=0.1).K[0]
    for seed in (0, 1):
        policy, state = _energy_swing_up(p, K)
        obs, _ = env.reset(seed=seed)
        assert abs(abs(obs[2]) - np.pi) < 0.05  # hanging down
        total, thetas, xs = 0.0, [], []
        while True:
            obs, r, terminated, truncated, _ = env.step(np.array([policy(obs)], dtype=np.float32))
            total += r
            thetas.append(obs[2])
            xs.append(obs[0])
            assert not terminated
            if truncated:
                break
        assert len(thetas) == 1000 and state["caught"]
        assert np.max(np.abs(thetas[-100:])) < 0.05  # upright for the last second
        assert np.max(np.abs(xs)) < 0.8  # never at the track's end
        assert total > 400  # doing nothing earns about 0: the pendulum hangs, upright = 0
    idle = _quiet_make("invpend/CartPoleSwingUp-v0")
    idle.reset(seed=0)
    assert sum(idle.step(np.zeros(1, dtype=np.float32))[1] for _ in range(100)) < 0.01


def test_smooth_reward_is_dm_controls():
    """Spot values of dm_control's formula: upright at rest, centred, no force -> 1;
    each factor at its margin."""
    a = invpend.envs.configure("swingup").task_array()

    def smooth(z, F, fmax):  # (theta, theta_dot, x, x_dot) -> the kernel's scalar arguments
        return _kernels._smooth_upright(z[0], z[1], z[2], F, fmax)

    assert smooth([0.0, 0.0, 0.0, 0.0], 0.0, 10.0) == 1.0
    # x at the margin (2 m): centered = (1 + 0.1) / 2; theta_dot at its margin (5): (1 + 0.1) / 2
    assert smooth([0.0, 0.0, 2.0, 0.0], 0.0, 10.0) == pytest.approx(0.55, rel=1e-12)
    assert smooth([0.0, 5.0, 0.0, 0.0], 0.0, 10.0) == pytest.approx(0.55, rel=1e-12)
    # full force: small_control = 4/5; half force: (4 + 0.75)/5; hanging: upright = 0
    assert smooth(np.zeros(4), 10.0, 10.0) == pytest.approx(0.8, rel=1e-12)
    assert smooth(np.zeros(4), 5.0, 10.0) == pytest.approx(0.95, rel=1e-12)
    assert smooth([np.pi, 0, 0, 0], 0.0, 10.0) == pytest.approx(0.0, abs=1e-15)
    assert a[_kernels.END_STOPS] == 1.0 and a[_kernels.TERMINATION] == _kernels.TERM_NEVER


def test_end_stop_keeps_the_pendulums_momentum():
    p = np.array([PROBLEM4.M, PROBLEM4.m, PROBLEM4.b, PROBLEM4.l, PROBLEM4.I, PROBLEM4.g, PROBLEM4.c])
    J = PROBLEM4.I + PROBLEM4.m * PROBLEM4.l**2
    for z in ([0.4, 1.0, 0.83, 2.0], [2.5, -3.0, -0.9, -1.5]):
        z = np.array(z)
        before = PROBLEM4.m * PROBLEM4.l * np.cos(z[0]) * z[3] + J * z[1]
        z[1:] = _kernels._end_stop(p[1], p[3], p[4], *z, 0.8)
        assert abs(z[2]) == 0.8 and z[3] == 0.0
        assert J * z[1] == pytest.approx(before, rel=1e-14)
    z = np.array([0.1, 0.2, 0.85, -1.0])  # beyond the end but moving back in: only the position is clamped
    z[1:] = _kernels._end_stop(p[1], p[3], p[4], *z, 0.8)
    np.testing.assert_array_equal(z, [0.1, 0.2, 0.8, -1.0])


def test_randomised_parameters_are_reproducible_from_the_seed():
    ranges = {"M": (1.0, 2.0), "l": (0.15, 0.25), "b": (0.0, 0.2)}
    env = _quiet_make("invpend/CartPoleBalance-v0", randomize=ranges, pendulum="uniform-rod")
    env.reset(seed=11)
    first = env.unwrapped.params
    env.reset(seed=11)
    assert env.unwrapped.params == first
    seen = set()
    for _ in range(5):
        env.reset()
        p = env.unwrapped.params
        seen.add(p.M)
        assert 1.0 <= p.M <= 2.0 and 0.15 <= p.l <= 0.25 and p.I == pytest.approx(p.m * (2 * p.l) ** 2 / 12)
        assert p.m == PROBLEM4.m
    assert len(seen) == 5
    vec = gym.make_vec(
        "invpend/CartPoleBalance-v0", num_envs=8, vectorization_mode="vector_entry_point", randomize=ranges
    )
    vec.reset(seed=4)
    rows = vec.unwrapped.params
    assert len(set(rows[:, 0])) == 8
    vec.reset(seed=4)
    np.testing.assert_array_equal(vec.unwrapped.params, rows)
    # an environment that finishes gets new parameters at its autoreset
    for _ in range(200):
        vec.step(np.full((8, 1), 10.0, dtype=np.float32))
    assert np.any(vec.unwrapped.params[:, 0] != rows[:, 0])


def test_per_environment_parameters_in_the_vector_env():
    plants = [PROBLEM4.replace(M=1.0 + 0.1 * i) for i in range(4)]
    vec = gym.make_vec("invpend/CartPoleBalance-v0", num_envs=4, vectorization_mode="vector_entry_point", params=plants)
    vec.reset(seed=0)
    Z0 = vec.unwrapped.state
    U = np.array([[1.0], [-2.0], [0.5], [3.0]], dtype=np.float32)
    vec.step(U)
    from invpend.sim.stepper import step

    for i, p in enumerate(plants):  # (DOP853 against the stepper's Dormand-Prince pair: both within 1e-13 of exact)
        np.testing.assert_allclose(vec.unwrapped.state[i], step(Z0[i], float(U[i, 0]), 0.02, p), rtol=0, atol=1e-12)
    assert np.abs(vec.unwrapped.state[0] - vec.unwrapped.state[3]).max() > 1e-4  # the plants differ


def test_action_delay_and_sensor_noise():
    plain = _quiet_make("invpend/CartPoleBalance-v0")
    late = _quiet_make("invpend/CartPoleBalance-v0", action_delay=True)
    plain.reset(seed=2)
    late.reset(seed=2)
    forces = [3.0, -2.0, 1.0, 0.5]
    late.step(np.array([forces[0]], dtype=np.float32))
    plain.step(np.zeros(1, dtype=np.float32))  # the first delayed step applies 0 N
    np.testing.assert_array_equal(late.unwrapped.state, plain.unwrapped.state)
    for f_now, f_before in zip(forces[1:], forces[:-1]):
        late.step(np.array([f_now], dtype=np.float32))
        plain.step(np.array([f_before], dtype=np.float32))
        np.testing.assert_array_equal(late.unwrapped.state, plain.unwrapped.state)

    sigma = np.array([0.01, 0.02, 0.003, 0.05])
    noisy = _quiet_make("invpend/CartPoleBalance-v0", obs_noise=sigma, theta_limit=np.inf, x_limit=np.inf)
    clean = _quiet_make("invpend/CartPoleBalance-v0", theta_limit=np.inf, x_limit=np.inf)
    noisy.reset(seed=5)
    clean.reset(seed=5)
    errors = []
    for _ in range(400):
        o, *_ = noisy.step(np.zeros(1, dtype=np.float32))
        clean.step(np.zeros(1, dtype=np.float32))
        np.testing.assert_array_equal(noisy.unwrapped.state, clean.unwrapped.state)  # noise only on what is seen
        errors.append(o - conventions.convert_state(noisy.unwrapped.state, P4, GYM))
    np.testing.assert_allclose(np.std(errors, axis=0), sigma, rtol=0.15)


def test_integrator_options_and_bad_options():
    def gap(integrator, dt):
        """Distance from the exact state after 0.1 s of 1 N."""
        envs = [_quiet_make("invpend/CartPoleBalance-v0", integrator=i, dt=dt) for i in (integrator, "exact")]
        for e in envs:
            e.reset(seed=1)
            for _ in range(round(0.1 / dt)):
                e.step(np.array([1.0], dtype=np.float32))
        return np.abs(envs[0].unwrapped.state - envs[1].unwrapped.state).max()

    for integrator in ("euler", "semi-implicit"):
        assert gap(integrator, 0.002) / gap(integrator, 0.001) == pytest.approx(2.0, rel=0.1)  # first order
    for bad, match in [
        (dict(integrator="rk4"), "integrator must be one of exact, euler, semi-implicit, got 'rk4'"),
        (dict(reward="sparse"), "reward must be one of alive, quadratic, got 'sparse'"),
        (dict(dt=0), "dt must be > 0, got 0"),
        (dict(max_force=-1), "max_force must be > 0, got -1"),
        (dict(randomize={"q": (0, 1)}), "unknown key 'randomize.q'"),
        (dict(randomize={"M": (2, 1)}), "low <= high"),
        (dict(randomize={"M": (-1, 1)}), "parameter M"),
        (dict(params={"M": 0}), "parameter M"),
        (dict(preset="nope"), "preset must be one of problem4, problem4-pid, gymnasium, got 'nope'"),
        (dict(foo=1), "unknown key 'foo'; allowed in options: Q, R, action"),
        (dict(obs_noise=-1), r"obs_noise\[0\] must be >= 0, got -1"),
    ]:
        with pytest.raises(InvpendError, match=match):
            gym.make("invpend/CartPoleBalance-v0", **bad)
    env = _quiet_make("invpend/CartPoleBalance-v0")
    with pytest.raises(InvpendError, match="reset"):
        env.unwrapped.step(np.zeros(1, dtype=np.float32))


def test_render_rgb_array_and_human(monkeypatch):
    env = _quiet_make("invpend/CartPoleBalance-v0", render_mode="rgb_array")
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.35, 0.0]})  # leaning towards +x
    frame = env.render()
    assert frame.shape == (400, 600, 3) and frame.dtype == np.uint8
    pole = np.all(np.abs(frame.astype(int) - [202, 152, 101]) < 30, axis=-1)
    rows, cols = np.nonzero(pole)
    top = rows.argmin()
    assert cols[top] > 300 + 20  # the pole's tip is right of the middle: drawn towards +x


def test_render_human_shows_the_frames_in_a_window(monkeypatch):
    """render_mode="human" (SDL's offscreen driver): after the reset and after
    each step the window holds exactly the frame rgb_array draws of the same
    state and force, and close() closes it."""
    pygame = require("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    start = {"state": [0.2, 0.0, 2.5, 0.0]}
    human = _quiet_make("invpend/CartPoleSwingUp-v0", render_mode="human")
    human.unwrapped.metadata["render_fps"] = 1000
    drawn = _quiet_make("invpend/CartPoleSwingUp-v0", render_mode="rgb_array")
    human.reset(seed=0, options=start)
    drawn.reset(seed=0, options=start)

    def shown():
        return pygame.surfarray.array3d(pygame.display.get_surface()).transpose(1, 0, 2)

    assert pygame.display.get_surface().get_size() == (600, 400)
    np.testing.assert_array_equal(shown(), drawn.render())
    frames = set()
    for f in (6.0, -8.0, 0.0):
        a = np.array([f], dtype=np.float32)
        human.step(a)
        drawn.step(a)
        expected = drawn.render()
        np.testing.assert_array_equal(shown(), expected)
        frames.add(expected.tobytes())
    assert len(frames) == 3  # the window moved with the state
    human.close()
    assert not pygame.display.get_init()


def test_make_without_import_and_the_entry_point():
    # Gymnasium 1.x reads no entry points (gymnasium/envs/registration.py: _find_spec imports the
    # module before the colon); make and make_vec both go through it
    code = (
        "import sys, gymnasium as gym; assert 'invpend.envs' not in sys.modules; "
        "e = gym.make('invpend.envs:invpend/CartPoleBalance-v0'); "
        "v = gym.make_vec('invpend.envs:invpend/CartPoleSwingUp-v0', num_envs=2, "
        "vectorization_mode='vector_entry_point'); "
        "print(type(e.unwrapped).__name__, type(v.unwrapped).__name__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "CartPoleBalanceEnv CartPoleSwingUpVectorEnv"
    bare = subprocess.run(
        [sys.executable, "-c", "import gymnasium as gym; gym.make('invpend/CartPoleBalance-v0')"],
        capture_output=True,
        text=True,
    )
    assert bare.returncode != 0 and "NamespaceNotFound" in bare.stderr  # as the README says: no plugin loading
    (ep,) = [e for e in importlib.metadata.entry_points(group="gymnasium.envs") if e.name == "invpend"]
    assert ep.load() is invpend.envs.register_envs


def test_without_gymnasium_one_line_naming_the_extra():
    code = "import sys; sys.modules['gymnasium'] = None; import invpend.envs"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env={**os.environ, "PYTHONWARNINGS": "ignore"}
    )
    assert out.returncode != 0
    last = out.stderr.strip().splitlines()[-1]
    assert last == f"ModuleNotFoundError: invpend.envs needs Gymnasium: {install_command('gym')}"


def test_cem_example_balances_and_writes_its_figure(tmp_path):
    """Run from a folder of its own: the figure goes into the output folder the
    example names (out/cem_balance/, nothing else written), and the training
    time is a number of milliseconds above zero with the steps it ran."""
    import re
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "cem_balance.py"
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=True, timeout=120,
                         cwd=tmp_path)  # fmt: skip
    assert "balances every start: True" in run.stdout
    out = tmp_path / "out" / "cem_balance" / "cem_balance.png"
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == [
        "out", "out/cem_balance", "out/cem_balance/cem_balance.png"]  # fmt: skip
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    ms, steps = re.search(r"trained in ([\d,]+) ms: .* ([\d,]+) environment steps", run.stdout).groups()
    assert int(ms.replace(",", "")) > 0 and int(steps.replace(",", "")) >= 3 * 64 * 50
    assert f"wrote {Path('out') / 'cem_balance' / 'cem_balance.png'}" in run.stdout


def test_a_bad_vector_action_changes_nothing():
    vec = gym.make_vec("invpend/GymnasiumCartPole-v1", num_envs=4, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    before = vec.unwrapped.state
    with pytest.raises(InvpendError, match="0 or 1"):
        vec.step(np.array([0, 1, 2, 1]))
    np.testing.assert_array_equal(vec.unwrapped.state, before)
    cont = gym.make_vec("invpend/CartPoleBalance-v0", num_envs=2, vectorization_mode="vector_entry_point")
    cont.reset(seed=0)
    with pytest.raises(InvpendError, match="finite"):
        cont.step(np.array([[1.0], [np.nan]]))


def test_a_bad_single_action_is_one_clear_error_and_changes_nothing():
    """The single continuous environment takes one force, as its action space
    (shape (1,)) and the vector form (one force per environment) say: an action
    with two or no numbers, or not a number, is an InvpendError naming it (not the
    first of two forces silently, nor numpy's TypeError), and the state stays."""
    env = _quiet_make("invpend/CartPoleBalance-v0")
    env.reset(seed=0)
    before = env.unwrapped.state
    for bad in (np.array([1.0, 2.0]), np.zeros(0), "abc", [[1.0, 2.0]], None):
        with pytest.raises(InvpendError, match=r"(one|finite) force \[N\]"):
            env.unwrapped.step(bad)
        np.testing.assert_array_equal(env.unwrapped.state, before)
    for one in (np.array([1.5], dtype=np.float32), np.array([[1.5]]), 1.5, [1.5]):  # one number, any shape
        env.reset(seed=0)
        env.unwrapped.step(one)
        z1 = env.unwrapped.state
        env.reset(seed=0)
        env.unwrapped.step(np.array([1.5], dtype=np.float32))
        np.testing.assert_array_equal(env.unwrapped.state, z1)


@pytest.mark.parametrize("env_id", ["invpend/CartPoleSwingUp-v0", "invpend/CartPoleBalance-v0"])
def test_vector_env_steps_like_the_single_env(env_id):
    """One row of the vector form is the single environment, step for step
    (the same start draw, the same integrator), until its episode ends: bit for
    bit (both run :func:`invpend.sim.dop853.advance`'s arithmetic, the vector
    form a row's first step in a vectorised loop)."""
    single = _quiet_make(env_id, action_delay=True)
    vec = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point", action_delay=True)
    o1, _ = single.reset(seed=9)
    o2, _ = vec.reset(seed=9)
    np.testing.assert_array_equal(o2[0], o1)
    rng = np.random.default_rng(3)
    for f in rng.uniform(-10, 10, 300):
        s1 = single.step(np.array([f], dtype=np.float32))
        s2 = vec.step(np.array([[f]], dtype=np.float32))
        np.testing.assert_array_equal(s2[0][0], s1[0])
        assert s2[1][0] == s1[1] and s2[2][0] == s1[2]
        if s1[2]:
            break


def test_exact_vector_step_is_the_integrator_row_by_row():
    """The exact vector environment's step (:func:`invpend.sim.dop853.advance_rows`) at
    N = 37 (not a multiple of the blocks), with per-environment parameters, on one thread
    and on numba's threads: every row is :func:`invpend.sim.dop853.advance`, bit for bit."""
    from invpend.sim import dop853

    plants = [PROBLEM4.replace(M=1.0 + 0.05 * i, l=0.15 + 0.002 * i) for i in range(37)]
    for threads in (False, True):
        vec = gym.make_vec(
            "invpend/CartPoleBalance-v0",
            num_envs=37,
            vectorization_mode="vector_entry_point",
            params=plants,
            threads=threads,
            theta_limit=np.inf,
        )
        vec.reset(seed=4)
        rng = np.random.default_rng(2)
        for _ in range(5):
            Z0, P = vec.unwrapped.state, vec.unwrapped.params
            U = rng.uniform(-10, 10, (37, 1)).astype(np.float32)
            vec.step(U)
            for i in range(37):
                *one, _ = dop853.advance(tuple(P[i]), *Z0[i], float(U[i, 0]), 0.02, 1e-10, 1e-12)
                np.testing.assert_array_equal(vec.unwrapped.state[i], one)


def test_import_envs_stays_light():
    """import invpend.envs loads neither python-control, matplotlib, sympy nor pygame."""
    heavy = ("control", "matplotlib", "sympy", "pygame")
    code = f"import sys, invpend.envs; print([m for m in {heavy!r} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
