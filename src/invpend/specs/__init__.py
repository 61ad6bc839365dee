"""Scenario, sweep, environment and tune specifications: files parsed and validated once.

- :mod:`.base`: the frozen, strict spec base and pydantic errors as one-line messages
- :mod:`.scenario_spec`: :class:`ScenarioSpec`, the scenario file (and its JSON Schema)
- :mod:`.sweep_spec`: :class:`SweepSpec`, the sweep file
- :mod:`.env_spec`: the Gymnasium environments' options, one spec per task
- :mod:`.tune_spec`: :class:`TuneSpec`, a scenario with ``[tune]`` and ``[requirements]``
- :mod:`.files`: reading TOML files and the shipped ones
- :mod:`.reference`: the scenario file reference, generated from the schema

A spec becomes a runnable scenario (spec + design record + loop) one layer up, in
:mod:`invpend.app.scenarios`.
"""
