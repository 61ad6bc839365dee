"""Scenario and sweep specifications: files parsed and validated once."""
