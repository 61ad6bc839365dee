"""Fitting the model's parameters to measured experiments (issue 16).

:mod:`.data` reads experiments, :mod:`.fit` fits them by simulation-error
least squares, :mod:`.model` maps parameters to what the simulation uses,
:mod:`.synthetic` makes stated synthetic experiments, :mod:`.report` writes
the outputs.
"""
