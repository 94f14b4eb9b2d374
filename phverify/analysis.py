"""Run a case through the pipeline: validation -> discretisation -> properties.

The result types here are what the report writers consume; no computation happens
in the report.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

from . import properties as props
from .case import Case
from .errors import DeclarationError, PHVerifyError, UnsupportedError
from .findings import Finding, Status
from .properties.base import SchemeContext
from .region import Box
from .schemes import SCHEMES, discretize, exact_step
from .schemes.base import DiscreteModel
from .validation import validate


@dataclass(frozen=True)
class Options:
    schemes: tuple = tuple(SCHEMES)
    checks: tuple = props.GROUPS
    step: object = None          # overrides the case's step when given
    seed: int = 0
    figure_dir: str | None = None
    timeout: float | None = None  # seconds per OCP solve
    progress: object = None      # callable(str) for progress lines, or None


@dataclass
class SchemeResult:
    scheme: str
    model: DiscreteModel | None
    findings: list[Finding] = field(default_factory=list)
    unsupported: str | None = None
    seconds: float = 0.0


@dataclass
class Contradiction:
    scheme: str
    prop: str
    expected: str
    found: str


@dataclass
class CaseResult:
    case: Case
    step: object
    region: Box | None
    structure: list[Finding] = field(default_factory=list)
    schemes: dict[str, SchemeResult] = field(default_factory=dict)
    contradictions: list[Contradiction] = field(default_factory=list)
    checks: tuple = props.GROUPS

    @property
    def name(self) -> str:
        return self.case.name

    @property
    def exit_code(self) -> int:
        """2 when something could not be analysed (an error, or an unexpected inconclusive
        finding such as a solver breakdown), 1 when a finding contradicts the expectations."""
        if any(f.status is Status.ERROR for s in self.schemes.values() for f in s.findings) or self.unanalysed:
            return 2
        return 1 if self.contradictions else 0

    @property
    def unanalysed(self) -> list[Contradiction]:
        return [c for c in self.contradictions if c.found == Status.INCONCLUSIVE.value]


def default_region(case: Case) -> Box:
    """The region V of sampled checks: a box around x0 and xN (or [-2, 2]^n)."""
    points = [case.problem.x0, case.problem.xN] if case.problem else []
    return Box.around(points, case.system.n, margin=1.0 if points else 2.0)


def analyse_case(case: Case, options: Options) -> CaseResult:
    step = exact_step(options.step if options.step is not None else case.step)
    region = default_region(case)
    result = CaseResult(case, step, region, checks=options.checks)
    result.structure = validate(case.system, region, options.seed)
    for scheme in options.schemes:
        result.schemes[scheme] = analyse_scheme(case, scheme, step, region, options)
    result.contradictions = contradictions(case, result.schemes)
    return result


def analyse_scheme(case: Case, scheme: str, step, region: Box, options: Options) -> SchemeResult:
    start = time.perf_counter()
    try:
        model = discretize(case.system, scheme, step)
    except UnsupportedError as err:
        return SchemeResult(scheme, None, unsupported=str(err))
    ctx = SchemeContext(model, case.problem, region, options.seed,
                        options.figure_dir and f"{options.figure_dir}/{scheme}", case.claims.get(scheme, {}),
                        options.timeout, options.progress)
    result = SchemeResult(scheme, model)
    for prop in props.PROPERTIES:
        if prop.GROUP not in options.checks:
            continue
        if options.progress:
            options.progress(f"{case.name}: {scheme}: {prop.NAME}")
        finding = _run(prop, ctx)
        ctx.findings[prop.NAME] = finding
        result.findings.append(finding)
    result.seconds = time.perf_counter() - start
    return result


def _run(prop, ctx: SchemeContext) -> Finding:
    try:
        return prop.check(ctx)
    except UnsupportedError as err:
        return Finding(prop.NAME, Status.INCONCLUSIVE, str(err))
    except DeclarationError:
        raise                      # bad input (e.g. an unreachable target): refuse the whole case
    except PHVerifyError as err:
        return Finding(prop.NAME, Status.ERROR, str(err))


def matches(expected: str, status: Status) -> bool:
    if status is Status.SKIPPED:
        return True   # not checked: neither confirms nor contradicts
    if expected == "holds":
        return status.holds
    return status.value == expected


def contradictions(case: Case, schemes: dict[str, SchemeResult]) -> list[Contradiction]:
    found = []
    for scheme, result in schemes.items():
        for finding in result.findings:
            expected = case.expected(scheme, finding.name)
            if not matches(expected, finding.status):
                found.append(Contradiction(scheme, finding.name, expected, finding.status.value))
    return found
