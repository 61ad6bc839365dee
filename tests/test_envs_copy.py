"""Copies of the environments (copy.copy, copy.deepcopy, pickle, an environment
sent to a spawned subprocess) continue exactly as the original would, and the
original continues as if it had never been copied (issue 31, point 1).

Each test runs three environments on the same actions: a reference that is
never copied, the original, and its copy, stepped in turn; all three must
agree bit for bit, resets (drawn from the copied generator) included."""

import copy
import pickle
import warnings

import numpy as np
import pytest

from .conftest import require

gym = require("gymnasium")

import invpend.envs  # noqa: E402

#: options that put every kind of state into play: the generator (noise, randomised plants, the
#: reset draws), the delayed action, the episode's step count
BUSY = dict(action_delay=True, obs_noise=0.001, randomize={"M": (0.9, 1.1)})

COPIES = {
    "deepcopy": copy.deepcopy,
    "pickle": lambda env: pickle.loads(pickle.dumps(env)),
    "copy": copy.copy,
}


def _make(env_id, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(env_id, **kw)


def _actions(space, n, seed):
    space.seed(seed)
    return [space.sample() for _ in range(n)]


def _step(env, action):
    obs, reward, terminated, truncated, info = env.step(action)
    if terminated or truncated:
        obs, _ = env.reset()
    return obs, reward, terminated, truncated


@pytest.mark.parametrize("how", COPIES)
@pytest.mark.parametrize("options", [{}, BUSY], ids=["defaults", "busy"])
@pytest.mark.parametrize("env_id", invpend.envs.IDS)
@pytest.mark.parametrize("at", [0, 37], ids=["fresh", "mid-episode"])
def test_a_copied_single_env_continues_as_the_original(env_id, options, how, at):
    """``at`` = 0: copied as made, before any reset (the copy is then reset with a
    seed, as a subprocess worker would); 37: copied mid-episode.  ``copy.copy``
    is taken of the environment itself: Gymnasium's wrappers are shallow-copied
    and share the environment they wrap (its CartPole-v1 does the same)."""
    envs = [_make(env_id, **options) for _ in range(2)]
    if how == "copy":
        envs = [e.unwrapped for e in envs]
    ref, orig = envs
    actions = _actions(ref.action_space, at + 400, seed=1)
    if at:
        for e in envs:
            e.reset(seed=5)
        for a in actions[:at]:
            for e in envs:
                _step(e, a)
    twin = COPIES[how](orig)
    assert twin is not orig and twin.unwrapped is not orig.unwrapped
    if not at:
        for e in (ref, orig, twin):
            e.reset(seed=5)
    episodes, seen = 0, set()
    for a in actions[at:]:
        expected = _step(ref, a)
        for e in (orig, twin):  # in turn: a copy sharing anything with the original would drift here
            got = _step(e, a)
            np.testing.assert_array_equal(got[0], expected[0])
            assert got[1:] == expected[1:]
        episodes += expected[2] or expected[3]
        seen.add(tuple(expected[0]))
    np.testing.assert_array_equal(twin.unwrapped.state, ref.unwrapped.state)
    assert len(seen) == 400  # the runs compared were alive (a dead copy repeats one observation)
    if env_id != "invpend/CartPoleSwingUp-v0":  # (SwingUp never terminates, nor truncates unwrapped)
        assert episodes >= 2


@pytest.mark.parametrize("how", COPIES)
@pytest.mark.parametrize("env_id", invpend.envs.IDS)
def test_a_copied_vector_env_continues_as_the_original(env_id, how):
    n = 5

    def make():
        return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=60, **BUSY)

    ref, orig = make(), make()
    actions = _actions(ref.action_space, 200, seed=3)
    for e in (ref, orig):
        e.reset(seed=2)
        for a in actions[:23]:
            e.step(a)
    twin = COPIES[how](orig)
    assert twin is not orig
    finished = 0
    for a in actions[23:]:
        expected = ref.step(a)
        for e in (orig, twin):
            got = e.step(a)
            for x, y in zip(got[:4], expected[:4]):
                np.testing.assert_array_equal(x, y)
        finished += int(expected[2].sum() + expected[3].sum())
    np.testing.assert_array_equal(twin.unwrapped.state, ref.unwrapped.state)
    np.testing.assert_array_equal(twin.unwrapped.params, ref.unwrapped.params)
    assert finished >= n  # truncation at 60 steps at least, so autoresets were compared too


def test_prebuilt_envs_in_a_spawned_async_vector_env_run_as_in_the_sync_one():
    """The issue's case: ``AsyncVectorEnv([lambda e=e: e for e in prebuilt],
    context="spawn")`` pickles each environment into a new process.  Mid-episode
    environments there step exactly as the same environments in a SyncVectorEnv."""

    def prebuilt():
        envs = [_make("invpend/GymnasiumCartPole-v1") for _ in range(2)]
        for i, e in enumerate(envs):
            e.reset(seed=i)
            for _ in range(4):
                e.step(1)
        return envs

    sync = gym.vector.SyncVectorEnv([lambda e=e: e for e in prebuilt()])
    spawned = gym.vector.AsyncVectorEnv([lambda e=e: e for e in prebuilt()], context="spawn")
    try:
        actions = np.random.default_rng(0).integers(0, 2, (100, 2))
        rows, terminations = set(), 0
        for a in actions:
            expected, got = sync.step(a), spawned.step(a)
            for x, y in zip(got[:4], expected[:4]):
                np.testing.assert_array_equal(x, y)
            rows.update(map(tuple, got[0]))
            terminations += int(got[2].sum())
        assert len(rows) > 150 and terminations >= 3  # (the dead copies gave 1 row and no termination)
    finally:
        spawned.close()
        sync.close()


def test_a_copy_drops_the_window_and_opens_its_own(monkeypatch):
    """A pygame window cannot be copied: the copy of a human-mode environment
    starts without one and opens its own at its next frame."""
    require("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = _make("invpend/CartPoleBalance-v0", render_mode="human")
    env.unwrapped.metadata["render_fps"] = 1000
    env.reset(seed=0)
    assert env.unwrapped._window is not None
    twin = copy.deepcopy(env)
    assert twin.unwrapped._window is None
    twin.step(np.zeros(1, dtype=np.float32))
    assert twin.unwrapped._window is not None and twin.unwrapped._window is not env.unwrapped._window
    env.close()
    twin.close()
