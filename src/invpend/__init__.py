"""invpend: model and control the cart-pole inverted pendulum.

The numerical core imports numpy, scipy and python-control only; plotting lives
in :mod:`invpend.plotting`.
"""

from . import tune  # callable: invpend.tune(spec) is invpend.tune.tune(spec); the package imports nothing heavy
from .errors import DesignError, InputFileError, InvpendError, ModelError, ParameterError
from .params import PRESETS, PROBLEM4, Params

__version__ = "0.1.0"

__all__ = [
    "PRESETS",
    "PROBLEM4",
    "DesignError",
    "InputFileError",
    "InvpendError",
    "ModelError",
    "ParameterError",
    "Params",
    "__version__",
    "tune",
]
