"""Typed exceptions. Every one carries a one-line message naming the problem and the fix.

The command line turns any :class:`PHVerifyError` into exit code 2 and prints its
message; nothing else is allowed to escape as a traceback (except with ``--debug``).
"""


class PHVerifyError(Exception):
    """Base class: a case that cannot be analysed. ``str(err)`` is the one-line message."""

    def __init__(self, problem: str, fix: str = ""):
        self.problem = problem
        self.fix = fix
        super().__init__(f"{problem}; {fix}" if fix else problem)


class CaseError(PHVerifyError):
    """The case file cannot be loaded (missing file, syntax error, missing names)."""


class DeclarationError(PHVerifyError, ValueError):
    """A PHSystem or TransitionProblem was declared with unusable data."""


class DimensionError(DeclarationError):
    """Shapes of J, R, Q, B, x0, xN do not fit together."""


class StructureError(DeclarationError):
    """The port-Hamiltonian structure is violated (J skew, R PSD, Q PD, constant Q and B)."""


class UnsupportedError(PHVerifyError):
    """A construct that phverify does not analyse yet (it is refused, never ignored)."""


class SolverError(PHVerifyError):
    """A numerical solver broke down in a way that makes the case unanalysable."""
