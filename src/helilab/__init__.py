"""helilab: model, simulate, identify, control and benchmark laboratory helicopters.

Public entry points live in the sub-packages (``helilab.plants``, ``helilab.sim``,
``helilab.control``, ``helilab.ident``, ``helilab.scenarios``); the CLI is ``helilab``.
"""

__version__ = "0.1.0"

from helilab.errors import (  # noqa: E402
    ConfigurationError,
    DataError,
    HelilabError,
    ParameterError,
    SimulationDiverged,
    UnknownNameError,
)

__all__ = [
    "ConfigurationError",
    "DataError",
    "HelilabError",
    "ParameterError",
    "SimulationDiverged",
    "UnknownNameError",
    "__version__",
]
