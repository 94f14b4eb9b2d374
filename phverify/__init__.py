"""phverify: strict dissipativity and turnpike verification for energy-optimal control
of discrete-time port-Hamiltonian systems (Sarkar, Singh, Schaller, Worthmann)."""
from .errors import (CaseError, DeclarationError, DimensionError, PHVerifyError, SolverError,
                     StructureError, UnsupportedError)
from .model import PHSystem, TransitionProblem
from .schemes import discretize

__version__ = "0.1.0"

__all__ = ["PHSystem", "TransitionProblem", "discretize", "PHVerifyError", "CaseError", "DeclarationError",
           "DimensionError", "StructureError", "UnsupportedError", "SolverError"]

from .case import Case, load_case  # noqa: E402
from .examples import mass_spring_damper_chain  # noqa: E402

__all__ += ["Case", "load_case", "mass_spring_damper_chain"]
