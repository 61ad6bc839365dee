"""The compatibility mode's frames against Gymnasium's own, drawn by pygame (SDL's offscreen driver).

"Agree" means: the same shape and dtype, and for each of Gymnasium's three drawn colours (black: the
cart and the track line; the pole's; the axle's) the pixels of exactly that colour in the two
frames overlap by at least 99 % (intersection over union).  The frames are not identical: the
anti-aliased outlines' blended pixels differ by a few units of colour here and there (pygame's Wu
lines accumulate their weights in fixed point), which the exact-colour masks leave out.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from .conftest import require

require("pygame")
gym = require("gymnasium")
from gymnasium.envs.classic_control.cartpole import CartPoleEnv  # noqa: E402

import invpend.envs  # noqa: E402, F401 - registers the ids

#: Gymnasium's colours (its render: cart and track black, the pole, the axle)
COLOURS = {"cart and track": (0, 0, 0), "pole": (202, 152, 101), "axle": (129, 132, 203)}
#: the least overlap of each colour's pixels
MIN_OVERLAP = 0.99
#: states [x, x_dot, theta, theta_dot] (Gymnasium's order): the cart in view, the pole at every angle
STATES = [(x, 0.0, th, 0.0) for x in (-2.1, -0.93, 0.0, 0.41, 1.75) for th in np.linspace(-math.pi, math.pi, 13)]


@pytest.fixture(scope="module")
def envs(monkeypatch_module):
    monkeypatch_module.setenv("SDL_VIDEODRIVER", "dummy")
    ref = CartPoleEnv(render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ours = gym.make("invpend/GymnasiumCartPole-v1", render_mode="rgb_array")
    ref.reset(seed=0)
    ours.reset(seed=0)
    yield ref, ours
    ref.close()
    ours.close()


@pytest.fixture(scope="module")
def monkeypatch_module():
    with pytest.MonkeyPatch.context() as mp:
        yield mp


def overlaps(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Per colour: |A & B| / |A | B| of the pixels of exactly that colour (1 where neither has any)."""
    out = {}
    for name, colour in COLOURS.items():
        ma, mb = np.all(a == colour, axis=-1), np.all(b == colour, axis=-1)
        union = np.count_nonzero(ma | mb)
        out[name] = np.count_nonzero(ma & mb) / union if union else 1.0
    return out


def assert_agree(theirs: np.ndarray, ours: np.ndarray, what: str) -> None:
    assert ours.shape == theirs.shape == (400, 600, 3) and ours.dtype == theirs.dtype == np.uint8, what
    for name, iou in overlaps(theirs, ours).items():
        assert iou >= MIN_OVERLAP, f"{what}: {name} pixels overlap {iou:.4f}"


@pytest.mark.parametrize("state", STATES, ids=lambda s: f"x{s[0]:+.2f}_th{s[2]:+.2f}")
def test_a_state_renders_as_gymnasium_renders_it(envs, state):
    ref, ours = envs
    ref.state = np.array(state)
    ours.unwrapped.state = np.array(state)
    assert_agree(ref.render(), ours.render(), f"state {state}")


def test_an_episode_renders_as_gymnasium_renders_it(envs):
    """The same seed and actions (the compatibility mode steps bit for bit as CartPole-v1): every frame agrees."""
    ref, ours = envs
    ref.reset(seed=11)
    ours.reset(seed=11)
    rng = np.random.default_rng(11)
    for k in range(60):
        assert_agree(ref.render(), ours.render(), f"step {k}")
        a = int(rng.integers(2))
        *_, done, trunc, _ = ref.step(a)
        *_, done2, trunc2, _ = ours.step(a)
        assert (done, trunc) == (done2, trunc2)
        if done:
            break
    assert k > 5


def test_the_check_sees_a_pole_two_pixels_off(envs):
    """The measure of agreement fails a frame whose pole is drawn 2 pixels to the side."""
    ref, ours = envs
    ref.state = ours.unwrapped.state = np.array([0.3, 0.0, 0.4, 0.0])
    theirs, frame = ref.render(), np.array(ours.render())
    pole = np.all(frame == COLOURS["pole"], axis=-1)
    shifted = frame.copy()
    shifted[pole] = 255
    shifted[np.roll(pole, 2, axis=1)] = COLOURS["pole"]
    assert overlaps(theirs, frame)["pole"] >= MIN_OVERLAP
    assert overlaps(theirs, shifted)["pole"] < MIN_OVERLAP
