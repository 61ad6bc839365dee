"""Train a linear policy F = w . o with the cross-entropy method on the vector
environment invpend/CartPoleBalance-v0 (Problem 4's cart-pole, exact
integration, 10 N limit, +1 per step alive, 500 steps = 10 s, starts drawn
in +-0.15), and plot the learning curve.

    python examples/cem_balance.py [--out-dir out/cem_balance] [--seed 0]

Each generation draws ``--population`` weight vectors from a Gaussian, runs
each for one episode in its own lane of one vector environment (all lanes
stepped in one compiled call per step), keeps the best fifth and refits the
Gaussian to them.  It stops when the mean policy holds the pendulum for the
whole episode from fresh random starts, then writes the figure,
``cem_balance.png``, into the output folder (created if missing) and says how
long the training took and how many environment steps it ran.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import invpend.envs  # noqa: F401 - registers the ids

ENV_ID = "invpend/CartPoleBalance-v0"
EPISODE = 500
#: every start entry uniform in +-0.15 (theta up to 8.6 degrees of the 12 allowed, x_dot up to 0.15 m/s):
#: harder than the default +-0.05, so a policy has to be good rather than lucky
START = {"low": -0.15, "high": 0.15}


def episode_returns(envs, W: np.ndarray, seed: int) -> tuple[np.ndarray, int]:
    """The return of one episode for each row of W (lane i runs policy W[i]),
    and the number of environment steps run (every lane, until all finished)."""
    obs, _ = envs.reset(seed=seed, options=START)
    n = W.shape[0]
    total = np.zeros(n)
    running = np.ones(n, dtype=bool)
    steps = 0
    for _ in range(EPISODE):
        forces = np.einsum("ij,ij->i", W, obs)[:, None]
        obs, reward, terminated, truncated, _ = envs.step(forces)
        total += reward * running
        running &= ~(terminated | truncated)  # next-step autoreset: stop counting a lane once it finished
        steps += n
        if not running.any():
            break
    return total, steps


def main() -> None:
    ap = argparse.ArgumentParser(description="cross-entropy method on invpend/CartPoleBalance-v0")
    ap.add_argument("--out-dir", default="out/cem_balance", help="folder for the learning curve, cem_balance.png")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--population", type=int, default=64)
    ap.add_argument("--generations", type=int, default=40)
    args = ap.parse_args()

    rng = np.random.default_rng(args.seed)
    envs = gym.make_vec(ENV_ID, num_envs=args.population, vectorization_mode="vector_entry_point")
    check = gym.make_vec(ENV_ID, num_envs=32, vectorization_mode="vector_entry_point")
    mean, std = np.zeros(4), np.full(4, 20.0)  # weights on [x, x_dot, theta, theta_dot]
    n_elite = max(2, args.population // 5)
    history = []
    env_steps = 0
    t0 = time.perf_counter()
    for e in (envs, check):  # the compiled step: loaded from numba's cache, or compiled once (tens of seconds)
        e.reset(seed=0)
        e.step(np.zeros((e.num_envs, 1)))
    print(f"compiled step ready in {time.perf_counter() - t0:.1f} s (not counted below)")
    t0 = time.perf_counter()
    for gen in range(args.generations):
        W = mean + std * rng.standard_normal((args.population, 4))
        R, n = episode_returns(envs, W, seed=args.seed * 1000 + gen)
        elite = W[np.argsort(R)[-n_elite:]]
        mean, std = elite.mean(axis=0), elite.std(axis=0) + 0.5  # a little extra noise keeps it exploring
        held, n_check = episode_returns(check, np.tile(mean, (32, 1)), seed=10_000 + gen)
        env_steps += n + n_check
        history.append((gen, R.mean(), np.sort(R)[-n_elite:].mean(), held.mean(), held.min()))
        print(
            f"generation {gen:2d}: population mean {R.mean():6.1f}, elite {history[-1][2]:6.1f}, "
            f"mean policy {held.mean():6.1f} (worst of 32 starts {held.min():5.0f})  {_ms(time.perf_counter() - t0)}"
        )
        if held.min() == EPISODE:
            break
    elapsed = time.perf_counter() - t0
    print(f"mean policy w = {np.array2string(mean, precision=2)} balances every start: {history[-1][4] == EPISODE}")
    print(
        f"trained in {_ms(elapsed)}: {len(history)} generations of {args.population} training and 32 check episodes,"
        f" {env_steps:,} environment steps ({env_steps / elapsed:,.0f} a second)"
    )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    h = np.array(history)
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    ax.plot(h[:, 0], h[:, 1], "o-", label="population mean")
    ax.plot(h[:, 0], h[:, 2], "s-", label=f"elite mean (best {n_elite})")
    ax.plot(h[:, 0], h[:, 3], "^-", label="mean policy, 32 fresh starts")
    ax.fill_between(h[:, 0], h[:, 4], h[:, 3], alpha=0.2, label="mean policy, worst start to mean")
    ax.axhline(EPISODE, color="k", lw=0.8, ls="--")
    ax.set(
        xlabel="generation",
        ylabel="episode return (steps upright, max 500)",
        title=f"Cross-entropy method on {ENV_ID}\n{env_steps:,} environment steps in {_ms(elapsed)}",
    )
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.legend(loc="upper left")
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "cem_balance.png", dpi=100)
    print(f"wrote {out / 'cem_balance.png'}")


def _ms(seconds: float) -> str:
    """A duration in milliseconds (training takes a fraction of a second)."""
    return f"{seconds * 1e3:,.0f} ms"


if __name__ == "__main__":
    main()
