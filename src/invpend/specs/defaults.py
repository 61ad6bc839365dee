"""Defaults of the scenario file that the simulation's own objects take too, written once.

Plain numbers, no pydantic: :mod:`invpend.sim.loop` reads them here, so that what a loop and a
trajectory are made of can be imported without the spec's validation (the figure processes of
``invpend simulate`` unpickle loops and trajectories and never read a file).  The spec
(:mod:`invpend.specs.scenario_spec`) gives them as its fields' defaults.
"""

#: the default width of a pulse or impulse [s]
PULSE_WIDTH = 1e-3
#: the integrator's default relative and absolute tolerances (``[simulation]`` rtol, atol)
RTOL, ATOL = 1e-10, 1e-12
#: the energy swing-up's defaults (``[controller]`` of type "swing-up"): energy gain k
#: [m/(s^2 J)], largest cart acceleration a_max [m/s^2], cart gains kx [1/s^2] and kv [1/s],
#: hand-over angle theta_switch [rad] and rate rate_switch [rad/s]
SWING_UP = {"k": 8.0, "a_max": 8.0, "kx": 2.0, "kv": 2.0, "theta_switch": 0.35, "rate_switch": 3.0}
