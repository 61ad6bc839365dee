"""Tuning to requirements: a controller's free gains or weights searched until the loop meets a
requirement sheet on the nonlinear plant with its saturation, over a family of plants.

An application layer above :mod:`invpend.design` and :mod:`invpend.sim`: a tune file (a scenario
with ``[tune]`` and ``[requirements]``, :mod:`invpend.specs.tune_spec`) becomes a
:class:`~invpend.tune.problem.Problem`; :func:`invpend.tune.search.search` runs scipy's
differential evolution on it, a whole population per batch of the engine.
"""
