"""Make the shipped example experiments (synthetic: the engine, not a rig).

    python src/invpend/data/experiments/make.py

Writes chirp.csv and decay.csv beside this script from TRUTH, the inputs and
the noise stated below; tests/test_identify.py recovers TRUTH from them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from invpend.identify import synthetic
from invpend.params import Params

#: the plant the data come from (SI): a lab belt-drive cart with a long pendulum
TRUTH = Params(M=1.05, m=0.23, b=5.4, l=0.33, I=0.0079, g=9.8, c=0.0015)
RATE = 100.0  # [Hz], nominal
DURATION = 20.0  # [s]
JITTER = 0.002  # [s], uniform on every stamp of the chirp file: uneven sampling
NOISE_THETA = 0.002  # [rad], white Gaussian, standard deviation
NOISE_X = 0.0005  # [m], white Gaussian, standard deviation
HERE = Path(__file__).parent


def experiments():
    """(file name, header, experiment) of both files."""
    t1 = synthetic.time_stamps(DURATION, RATE, jitter=JITTER, rng=np.random.default_rng(11))
    u1 = synthetic.chirp(t1, 1.0, 0.3, 3.0)
    chirp = synthetic.experiment(
        "chirp", t1, u1, [np.pi, 0.0, 0.0, 0.0], TRUTH, noise_theta=NOISE_THETA, noise_x=NOISE_X, seed=1
    )
    t2 = synthetic.time_stamps(DURATION, RATE)
    decay = synthetic.experiment(
        "decay",
        t2,
        np.zeros_like(t2),
        [np.pi - 0.5, 0.0, 0.0, 0.0],
        TRUTH,
        noise_theta=NOISE_THETA,
        noise_x=NOISE_X,
        seed=2,
    )
    common = (
        f"SYNTHETIC data made by invpend's engine (src/invpend/data/experiments/make.py), not measured: "
        f"M={TRUTH.M} m={TRUTH.m} b={TRUTH.b} l={TRUTH.l} I={TRUTH.I} g={TRUTH.g} c={TRUTH.c} (SI); "
        f"white Gaussian noise sd {NOISE_THETA} rad on theta and {NOISE_X} m on x; input exact, held between samples"
    )
    return [
        (
            "chirp.csv",
            [
                common,
                f"hanging pendulum (theta = pi, problem4 convention) at rest, force chirp 1 N 0.3 -> 3 Hz "
                f"over {DURATION:g} s, {RATE:g} Hz with +-{JITTER * 1e3:g} ms jitter, clock starting at 12.5 s",
            ],
            chirp,
            12.5,
        ),
        (
            "decay.csv",
            [common, f"free swing decay: no force, released at rest 0.5 rad from hanging, {RATE:g} Hz"],
            decay,
            0.0,
        ),
    ]


if __name__ == "__main__":
    for name, header, e, offset in experiments():
        synthetic.write_csv(HERE / name, e, header=header, offset=offset)
        print(f"written {HERE / name}: {e.n} samples")
