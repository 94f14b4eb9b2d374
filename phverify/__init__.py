"""phverify: strict dissipativity and turnpike verification for energy-optimal control
of discrete-time port-Hamiltonian systems (Sarkar, Singh, Schaller, Worthmann)."""
from .case import Case, load_case
from .errors import (CaseError, DeclarationError, DimensionError, PHVerifyError, SolverError,
                     StructureError, UnsupportedError)
from .examples import mass_spring_damper_chain
from .model import PHSystem, TransitionProblem
from .ocp import OCPSolution, solve_ocp
from .schemes import discretize

__version__ = "0.1.0"

__all__ = ["PHSystem", "TransitionProblem", "Case", "load_case", "discretize", "solve_ocp", "OCPSolution",
           "mass_spring_damper_chain", "PHVerifyError", "CaseError", "DeclarationError", "DimensionError",
           "StructureError", "UnsupportedError", "SolverError"]
