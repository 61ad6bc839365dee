"""Cart-pole models: the nonlinear equations of motion (written once), the
linear models about upright and their transfer functions."""
