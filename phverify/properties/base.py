"""What every property check receives: the discrete model and what came before it."""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

from ..findings import Finding
from ..model import TransitionProblem
from ..numeric import CompiledModel
from ..region import Box
from ..schemes.base import DiscreteModel


@dataclass
class SchemeContext:
    """Input of a property check. ``findings`` holds the findings of the checks run
    earlier for the same scheme (data flows forward only)."""

    model: DiscreteModel
    problem: TransitionProblem | None
    region: Box
    seed: int
    figure_dir: str | None = None
    claims: dict = field(default_factory=dict)   # the paper's stated values, compared in the report
    timeout: float | None = None                 # seconds per OCP solve
    progress: object = None                      # callable(str) or None
    findings: dict[str, Finding] = field(default_factory=dict)

    @cached_property
    def compiled(self) -> CompiledModel:
        from ..implicit import compile_model
        return compile_model(self.model)


def manifold_of(ctx: SchemeContext):
    """The scheme's manifold M, derived once per context."""
    if ctx.model.manifold_map is None:
        from ..errors import UnsupportedError
        raise UnsupportedError(ctx.model.factor_problem.split("; ")[0], "supply R_sqrt=G with G^T G = R")
    if "_manifold" not in ctx.__dict__:
        from ..geometry import derive_manifold
        ctx.__dict__["_manifold"] = derive_manifold(ctx.model)
    return ctx.__dict__["_manifold"]
