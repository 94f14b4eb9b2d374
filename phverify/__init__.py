"""phverify: strict dissipativity and turnpike verification for energy-optimal control
of discrete-time port-Hamiltonian systems (Sarkar, Singh, Schaller, Worthmann).

The public names are imported on first use (PEP 562), so that ``import phverify`` —
and the pytest plugin that pytest loads in every run — stays cheap until sympy or
CasADi are actually needed."""
from __future__ import annotations

import importlib

from phverify.core.version import __version__

_EXPORTS = {
    "PHSystem": "core.model", "TransitionProblem": "core.model", "MPCProblem": "core.model",
    "Case": "run.case", "load_case": "run.case",
    "discretize": "schemes",
    "solve_ocp": "ocp.transcription", "OCPSolution": "ocp.solution",
    "check": "api",
    "CaseResult": "run.pipeline", "SchemeResult": "run.pipeline",
    "Finding": "core.findings", "Status": "core.findings",
    "mass_spring_damper_chain": "examples",
    "PHVerifyError": "core.errors", "CaseError": "core.errors", "DeclarationError": "core.errors",
    "DimensionError": "core.errors",
    "StructureError": "core.errors", "UnsupportedError": "core.errors", "SolverError": "core.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    try:   # submodules (phverify.strategies, phverify.testing, ...) as attributes
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError as err:
        if err.name != f"{__name__}.{name}":
            raise
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
