"""Scenario and sweep specifications: files parsed and validated once.

- :mod:`.base`: the frozen, strict spec base and pydantic errors as one-line messages
- :mod:`.scenario_spec`: :class:`ScenarioSpec`, the scenario file (and its JSON Schema)
- :mod:`.sweep_spec`: :class:`SweepSpec`, the sweep file
- :mod:`.scenarios`: :class:`Scenario` (spec + design record + loop), ``load``, ``parse``, ``shipped``
- :mod:`.files`: reading TOML files and the shipped ones
- :mod:`.reference`: the README's scenario reference, generated from the schema
"""
