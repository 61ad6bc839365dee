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
- a rendered rgb_array frame against a step;
- the ceiling of exact mode: the lanes' right-hand side alone (ns per plant
  and evaluation, one thread, :func:`invpend.sim.stepper._lanes_rhs` in a
  compiled loop), times the evaluations one 20 ms period takes (6 per
  Dormand-Prince step, counted, plus 2 for the first step size), on all of
  numba's threads: the fastest exact mode could step at the engine's
  tolerances, against Gymnasium's vector env.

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
    }
    for env, _ in envs.values():
        env.reset(seed=0)
    rates = best_rates({k: _single(e, a) for k, (e, a) in envs.items()}, n, args.repeats)
    ref = rates["Gymnasium CartPole-v1"]
    for name, r in rates.items():
        print(f"  {name:40s} {r:12,.0f}   {r / ref:5.2f}x Gymnasium")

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
    print(f"  {'':40s} {'best block':>14s}   {'ratio':>6s}    {'median step':>14s}   {'ratio':>6s}")
    for name, r in rates.items():
        print(f"  {name:40s} {r:14,.0f}   {r / ref:6.3f}x   {med[name]:14,.0f}   {med[name] / med_ref:6.3f}x")
    print(f"  bridge vs Gymnasium's vector env over {m} steps: largest observation difference {diff:.1e}")
    import numba

    ns, evals, ceiling = exact_ceiling(vecs["CartPoleBalance-v0 exact, threads"][0], numba.get_num_threads(), 5)
    exact = max(med["CartPoleBalance-v0 exact, threads"], med["CartPoleBalance-v0 exact, 1 thread"])
    print(
        f"  exact-mode ceiling: {ns:.1f} ns a lane right-hand side (1 thread) x {evals:.1f} evaluations an env-step"
        f" -> {ceiling:,.0f} env-steps/s on {numba.get_num_threads()} threads = {ceiling / ref:.2f}x Gymnasium;"
        f" exact mode reaches {exact / ceiling:.0%} of it (median step; one thread:"
        f" {med['CartPoleBalance-v0 exact, 1 thread'] / (ceiling / numba.get_num_threads()):.0%} of one thread's)"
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


def exact_ceiling(vec_env, n_threads: int, repeats: int) -> tuple[float, float, float]:
    """(ns per lane right-hand side on one thread, right-hand sides per env-step,
    the env-steps/s they allow on n_threads) for the plants of ``vec_env``."""
    from numba import njit

    from invpend.sim import stepper
    from invpend.sim.loop import ATOL, RTOL

    @njit(cache=False, error_model="numpy")
    def rhs_loop(P, Y, reps, L):
        _, Pl, F, _, K, _, V = stepper.lane_work(L)
        Yl = np.zeros((4, L))
        for l in range(L):
            for q in range(7):
                Pl[q, l] = P[l, q]
            for i in range(4):
                Yl[i, l] = Y[l, i]
            F[l] = 1.0
        for _ in range(reps):
            stepper._lanes_rhs(Yl, K[1], Pl, F, True, V[0], V[1])
            for l in range(L):
                Yl[0, l] += 1e-12 * K[1, 1, l]  # a dependency, so that no evaluation is skipped
        return Yl[0, 0]

    env = vec_env.unwrapped
    L, reps = stepper.LANES, 20_000
    P, Z = env.params[:L].copy(), env.state[:L].copy()
    rhs_loop(P, Z, 10, L)
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        rhs_loop(P, Z, reps, L)
        best = min(best, time.perf_counter() - t)
    ns = best / reps / L * 1e9
    K, y_tmp, out = np.empty((stepper._N_STAGES + 1, 4)), np.empty(4), np.empty(4)
    P_all, Z_all = env.params, env.state
    steps = [
        stepper.advance(P_all[i], Z_all[i], f, 0.02, True, RTOL, ATOL, K, y_tmp, out)
        for i, f in zip(range(env.num_envs), np.random.default_rng(0).uniform(-10, 10, env.num_envs))
    ]
    evals = 6 * float(np.mean(steps)) + 2
    return ns, evals, n_threads / (evals * ns * 1e-9)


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
