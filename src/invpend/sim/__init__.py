"""Simulation: the closed loop (``loop``), the compiled engine (``engine``), the
plant stepper (``stepper``), many runs at once (``batch``), sweeps (``sweeps``)
and a scenario run end to end (``runner``)."""
