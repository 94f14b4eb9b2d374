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
    findings: dict[str, Finding] = field(default_factory=dict)

    @cached_property
    def compiled(self) -> CompiledModel:
        return CompiledModel(self.model)
