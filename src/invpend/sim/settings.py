"""What every simulation module agrees on: the state order, the default tolerances and the
largest run, in one small module that the loop, the stepper, the batch engine and the sampled
loop all import (and that imports none of them)."""

from __future__ import annotations

from ..conventions import PROBLEM4
from ..specs import defaults  # not the spec: a loop is unpickled without pydantic (the figure processes)

#: the plant state's order, problem4 convention: [theta, theta_dot, x, x_dot]
STATES = PROBLEM4.states

#: default integration tolerances: trajectories within 1e-6 of an rtol = 1e-12 reference
RTOL, ATOL = defaults.RTOL, defaults.ATOL  # the scenario file's defaults
#: the most output points or controller samples one run may ask for
MAX_POINTS = 10_000_000
