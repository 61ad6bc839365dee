"""The error hierarchy.

Every error a user can cause is an :class:`InvpendError`, which is also a
:class:`ValueError`.  Messages name the offending field and what is allowed, in
one line; the CLI prints that line and exits with status 2.
"""


class InvpendError(ValueError):
    """Base class of every user-facing invpend error."""


class ParameterError(InvpendError):
    """A physical parameter is missing, unknown or out of range."""


class ModelError(InvpendError):
    """A model option or explicit model matrix is invalid."""


class DesignError(InvpendError):
    """Controller design inputs (weights, gains) are invalid or infeasible."""


class InputFileError(InvpendError):
    """A user file (matrices, weights, scenario) cannot be read or is malformed."""


class DataError(InvpendError):
    """A measured experiment file is missing, malformed or implausible."""


class IdentifiabilityError(InvpendError):
    """The data cannot determine the parameters asked for."""
