"""invpend.envs against Gymnasium's own CartPole, in one process.

    python benchmarks/bench_envs.py [--n-vec 1024] [--repeats 15]

Rows (steps per second, best of interleaved blocks, actions drawn beforehand,
reset on termination / truncation as a training loop does):

- one environment through ``gymnasium.make`` (its wrappers included):
  Gymnasium's CartPole-v1; invpend/CartPoleBalance-v0 in exact mode (the
  engine's Dormand-Prince pair); invpend/GymnasiumCartPole-v1 (Euler bridge);
- the vector environment at N = 1024 through ``gymnasium.make_vec(...,
  vectorization_mode="vector_entry_point")``: Gymnasium's CartPoleVectorEnv
  (numpy, the fastest thing Gymnasium offers), the bridge and exact Balance,
  each with numba's threads and on one thread;
- the same with the constraint signals on (``constraints=True``: the values,
  violations and cost in ``info`` each step; off by default), where the
  environment supports them (one row single, one vector);
- a rendered rgb_array frame against a step;
- where exact mode's step goes: the integration alone
  (:func:`invpend.sim.dop853.advance_rows` on the environments' rows, one
  thread, timed in this process), the share of env-steps that took more than
  the one DOP853 step of the period (counted over random-force Balance
  episodes), and the rest of a step (prepare, finish, the Python wrapper).

Timings on a shared 2-core machine are noisy: blocks are interleaved and the
best kept, and only ratios measured here, in this process, are printed.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import gymnasium as gym
import numpy as np

import invpend.envs

warnings.simplefilter("ignore")


def _single(env, actions):
    def run():
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    return run


def _vector(env, actions, times=None):
    def run():
        for a in actions:
            t = time.perf_counter()
            env.step(a)
            if times is not None:
                times.append(time.perf_counter() - t)

    return run


def best_rates(runs: dict, steps: int, repeats: int) -> dict:
    """Best steps per second of each run, its blocks interleaved with the others'."""
    best = dict.fromkeys(runs, np.inf)
    for _ in range(repeats):
        for name, run in runs.items():
            t = time.perf_counter()
            run()
            best[name] = min(best[name], time.perf_counter() - t)
    return {name: steps / t for name, t in best.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-vec", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    invpend.envs.warm()
    rng = np.random.default_rng(0)
    print("load average (1, 5, 15 min) at the start: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))

    print("one environment through gymnasium.make (steps/s):")
    n = 2000
    discrete = [int(a) for a in rng.integers(0, 2, n)]
    forces = [np.array([f], dtype=np.float32) for f in rng.uniform(-10, 10, n)]
    envs = {
        "Gymnasium CartPole-v1": (gym.make("CartPole-v1"), discrete),
        "invpend/CartPoleBalance-v0 exact": (gym.make("invpend/CartPoleBalance-v0"), forces),
        "invpend/GymnasiumCartPole-v1": (gym.make("invpend/GymnasiumCartPole-v1"), discrete),
        "invpend/CartPoleBalance-v0 exact, constraints": (
            gym.make("invpend/CartPoleBalance-v0", constraints=True),
            forces,
        ),
    }
    for env, _ in envs.values():
        env.reset(seed=0)
    rates = best_rates({k: _single(e, a) for k, (e, a) in envs.items()}, n, args.repeats)
    ref = rates["Gymnasium CartPole-v1"]
    for name, r in rates.items():
        print(f"  {name:48s} {r:12,.0f}   {r / ref:5.2f}x Gymnasium")

    N = args.n_vec
    print(f"\nvector environment, N = {N}, vector_entry_point (env-steps/s):")
    m = 20
    A = rng.integers(0, 2, (m, N))
    F = rng.uniform(-10, 10, (m, N, 1)).astype(np.float32)

    def vec(env_id, **kw):
        return gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", **kw)

    vecs = {
        "Gymnasium CartPoleVectorEnv": (vec("CartPole-v1"), A),
        "GymnasiumCartPole-v1, threads": (vec("invpend/GymnasiumCartPole-v1", threads=True), A),
        "GymnasiumCartPole-v1, 1 thread": (vec("invpend/GymnasiumCartPole-v1", threads=False), A),
        "CartPoleBalance-v0 exact, threads": (vec("invpend/CartPoleBalance-v0", threads=True), F),
        "CartPoleBalance-v0 exact, 1 thread": (vec("invpend/CartPoleBalance-v0", threads=False), F),
        "CartPoleBalance-v0 exact, 1 thread, constraints": (
            vec("invpend/CartPoleBalance-v0", threads=False, constraints=True),
            F,
        ),
    }
    for env, _ in vecs.values():
        env.reset(seed=0)
    # the bridge is Gymnasium's vector env obs for obs: check it here too
    g, b = vecs["Gymnasium CartPoleVectorEnv"][0], vecs["GymnasiumCartPole-v1, 1 thread"][0]
    g.reset(seed=1)
    b.reset(seed=1)
    diff = max(float(np.abs(g.step(a)[0] - b.step(a)[0]).max()) for a in A)
    step_times = {k: [] for k in vecs}
    rates = best_rates({k: _vector(e, a, step_times[k]) for k, (e, a) in vecs.items()}, m * N, args.repeats)
    ref = rates["Gymnasium CartPoleVectorEnv"]
    # the median single step as well: on a loaded machine a block of steps is often preempted (tens of
    # ms), more often the longer it runs, so best-of-blocks favours the faster competitor
    med = {k: N / float(np.median(v)) for k, v in step_times.items()}
    med_ref = med["Gymnasium CartPoleVectorEnv"]
    print(f"  {'':48s} {'best block':>14s}   {'ratio':>6s}    {'median step':>14s}   {'ratio':>6s}")
    for name, r in rates.items():
        print(f"  {name:48s} {r:14,.0f}   {r / ref:6.3f}x   {med[name]:14,.0f}   {med[name] / med_ref:6.3f}x")
    print(f"  bridge vs Gymnasium's vector env over {m} steps: largest observation difference {diff:.1e}")
    integ, n_more, n_rows = exact_breakdown(vecs["CartPoleBalance-v0 exact, 1 thread"][0], F, args.repeats)
    med_exact = N / med["CartPoleBalance-v0 exact, 1 thread"]
    print(
        f"  exact mode, 1 thread: the integration alone {integ * 1e6:.1f} us a step ({integ / N * 1e9:.1f} ns an"
        f" env-step), the rest of the median step {(med_exact - integ) * 1e6:.1f} us; {n_more} of {n_rows}"
        f" env-steps ({n_more / n_rows:.2%}) took more than one DOP853 step"
    )

    print("\nrendering (rgb_array, 600 x 400) against a step of CartPoleBalance-v0:")
    env = gym.make("invpend/CartPoleBalance-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    frame = best_rates({"frame": lambda: [env.render() for _ in range(50)]}, 50, 5)["frame"]
    print(f"  invpend: {1e6 / frame:8.1f} us a frame, {1e6 / rates_single_step(env):8.1f} us a step")
    # Gymnasium's frame is drawn by pygame, whose SDL opens a video driver even for rgb_array; without a
    # display (this machine, CI) SDL printed "XDG_RUNTIME_DIR is invalid" on its way to a working default.
    # Its offscreen driver draws the same frame and says nothing (pygame is imported here, not before)
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    try:
        ref = gym.make("CartPole-v1", render_mode="rgb_array")
        ref.reset(seed=0)
        ref.render()
        gframe = best_rates({"frame": lambda: [ref.render() for _ in range(20)]}, 20, 5)["frame"]
        print(
            f"  Gymnasium CartPole-v1 (pygame): {1e6 / gframe:8.1f} us a frame ({gframe / frame:.2f}x invpend's rate)"
        )
    except gym.error.DependencyNotInstalled:
        print("  (Gymnasium's own frame needs pygame)")
    print("\nload average (1, 5, 15 min) at the end: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))


def exact_breakdown(vec_env, forces, repeats: int) -> tuple[float, int, int]:
    """(seconds of :func:`invpend.sim.dop853.advance_rows` for all rows of ``vec_env``, one
    thread, best of ``repeats``; env-steps that took more than one step; env-steps counted)
    over the force blocks ``forces`` (m, N, 1) from the environments' states."""
    from invpend.sim import dop853
    from invpend.sim.settings import ATOL, RTOL

    env = vec_env.unwrapped
    N = env.num_envs
    W = np.zeros((3, N))
    skip = np.zeros(N, dtype=np.bool_)
    vec_env.reset(seed=2)
    best, more = np.inf, 0
    for rep in range(max(repeats, 1)):
        for f in forces:
            PT, S0 = np.ascontiguousarray(env.params.T), np.ascontiguousarray(env.state.T)
            u = np.clip(f[:, 0].astype(float), -env.config.max_force, env.config.max_force)
            S = S0.copy()
            t = time.perf_counter()
            n = dop853.advance_rows(PT, S, u, skip, env.config.dt, RTOL, ATOL, W, 0, N)
            best = min(best, time.perf_counter() - t)
            more += n if rep == 0 else 0
            vec_env.step(f)
    return best, more, N * len(forces)


def rates_single_step(env) -> float:
    a = np.zeros(1, dtype=np.float32)

    def run():
        env.reset(seed=0)
        for _ in range(200):
            if env.step(a)[2]:
                env.reset()

    return best_rates({"step": run}, 200, 5)["step"]


if __name__ == "__main__":
    main()
