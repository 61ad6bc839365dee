"""Make the stored reference trajectories of every shipped scenario.

Run once, before a change that must not alter behaviour (issue "One shape for
a scenario"): ``python tests/reference/trajectories/make.py``; ``make.py NAME ...``
makes only the named scenarios' (a newly shipped one), leaving the others as they are.  Each scenario's
trajectory (every 10th output row: t, plant states, controller states, u, d)
goes to ``NAME.npz`` and its summary, less the scenario echo and the design record, to
``NAME.summary.json``.  These are invpend's own output (a change detector, not a
reference for correctness); SOURCES.json says per file when and from which commit it
was made: update its entry when a file is remade.  tests/test_reference_trajectories.py
compares against them.
"""

import json
import sys
from pathlib import Path

import numpy as np

from invpend.app import runner, scenarios

HERE = Path(__file__).parent
EVERY = 10


def main(names: list[str]) -> None:
    for name in names or sorted(scenarios.shipped()):
        data, _ = scenarios.read_toml(name, scenarios.shipped(), "scenario", "shipped scenarios")
        if data.get("controller", {}).get("type") in ("mpc", "nmpc", "tvlqr"):
            continue  # optimisers: held by tests/test_mpc.py, not to 1e-12 (see test_reference_trajectories.py)
        run = runner.run(scenarios.load(name))
        tr = run.trajectory
        np.savez_compressed(
            HERE / f"{name}.npz",
            t=tr.t[::EVERY], z=tr.z[::EVERY], xc=tr.xc[::EVERY], u=tr.u[::EVERY], d=tr.d[::EVERY],
        )  # fmt: skip
        summary = run.summary()
        summary.pop("scenario")
        summary.pop("design")  # the design record: was part of the scenario echo when these were made
        (HERE / f"{name}.summary.json").write_text(json.dumps(summary, indent=1, allow_nan=True) + "\n")
        print(name, tr.t.size, tr.event)


if __name__ == "__main__":
    main(sys.argv[1:])
