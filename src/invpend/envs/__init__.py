"""Gymnasium environments on invpend's plant: the cart-pole with the seeds'
physics, integrated exactly, and Gymnasium's CartPole-v1 reproduced.

    import gymnasium as gym
    import invpend.envs  # registers the ids below

    env = gym.make("invpend/CartPoleBalance-v0", integrator="exact", reward="quadratic")
    envs = gym.make_vec("invpend/CartPoleSwingUp-v0", num_envs=1024, vectorization_mode="vector_entry_point")

Without the import, ``gym.make("invpend.envs:invpend/CartPoleBalance-v0")``
(and ``gym.make_vec`` alike) imports this module itself: Gymnasium's
``gymnasium/envs/registration.py``, function ``_find_spec`` (which ``make`` and
``make_vec`` call), imports the module named before the colon.  A bare
``gym.make("invpend/CartPoleBalance-v0")`` without the import fails with
``NamespaceNotFound``: Gymnasium 1.x reads no plugin entry points (checked in
1.4.0: nothing in the package calls ``importlib.metadata.entry_points``;
``gymnasium/envs/__init__.py`` only registers Gymnasium's own ids, although its
docstring still says it loads plugins).  The ``gymnasium.envs`` entry point
stays declared in pyproject.toml for Gymnasium versions that read it (0.29.1's
``load_plugin_envs`` in registration.py, which its envs/__init__.py calls).
Needs the ``gym`` extra: ``pip install 'invpend[gym]'``.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError:  # pragma: no cover - exercised by a subprocess test without gymnasium on the path
    from ..extras import install_command

    raise ModuleNotFoundError(f"invpend.envs needs Gymnasium: {install_command('gym')}") from None

from .cartpole import (
    CartPoleBalanceEnv,
    CartPoleBalanceVectorEnv,
    CartPoleSwingUpEnv,
    CartPoleSwingUpVectorEnv,
    GymnasiumCartPoleEnv,
    GymnasiumCartPoleVectorEnv,
)
from .config import GYMNASIUM_CARTPOLE, configure

__all__ = [
    "IDS",
    "GYMNASIUM_CARTPOLE",
    "CartPoleBalanceEnv",
    "CartPoleBalanceVectorEnv",
    "CartPoleSwingUpEnv",
    "CartPoleSwingUpVectorEnv",
    "GymnasiumCartPoleEnv",
    "GymnasiumCartPoleVectorEnv",
    "configure",
    "register_envs",
    "warm",
]

#: id -> (environment class, vector class, max_episode_steps, reward_threshold)
_SPECS = {
    "invpend/CartPoleBalance-v0": ("CartPoleBalanceEnv", 500, None),
    "invpend/CartPoleSwingUp-v0": ("CartPoleSwingUpEnv", 1000, None),
    "invpend/GymnasiumCartPole-v1": ("GymnasiumCartPoleEnv", 500, 475.0),
}
IDS = tuple(_SPECS)


def register_envs() -> None:
    """Register the ids with Gymnasium (idempotent; also the ``gymnasium.envs``
    entry point in pyproject.toml, for Gymnasium versions that load plugins)."""
    for env_id, (cls, steps, threshold) in _SPECS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point=f"invpend.envs.cartpole:{cls}",
            vector_entry_point=f"invpend.envs.cartpole:{cls.replace('Env', 'VectorEnv')}",
            max_episode_steps=steps,
            reward_threshold=threshold,
        )


def warm() -> None:
    """Compile the environments' kernels once (or load numba's cache): one step
    of every id, single and vector (the first compile takes tens of seconds)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for env_id in IDS:
            env = gymnasium.make(env_id)
            env.reset(seed=0)
            env.step(env.action_space.sample())
            vec = gymnasium.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
            vec.reset(seed=0)
            vec.step(vec.action_space.sample())


register_envs()
