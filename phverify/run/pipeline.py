"""Run a case through the pipeline: validation -> discretisation -> properties.

The result types here are what the report writers consume; no computation happens
in the report.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Literal

import sympy as sp

from phverify import properties as props
from phverify.core.discrete import DiscreteModel
from phverify.core.errors import DeclarationError, PHVerifyError, UnsupportedError
from phverify.core.findings import Finding, Status
from phverify.core.region import Box
from phverify.properties.spec import PropertySpec, SchemeContext
from phverify.run.case import Case
from phverify.run.options import Options
from phverify.run.solver_messages import caught, summary
from phverify.run.validation import validate
from phverify.schemes import SCHEMES, discretize


@dataclass
class SchemeResult:
    scheme: str
    model: DiscreteModel | None
    findings: list[Finding] = field(default_factory=list)
    unsupported: str | None = None
    seconds: float = 0.0
    unsupported_error: UnsupportedError | None = field(default=None, repr=False)


@dataclass
class Contradiction:
    scheme: str
    prop: str
    expected: str
    found: str


ExpectationSource = Literal["case", "theory", "observation", "default"]


@dataclass
class Expectation:
    """What a finding was measured against and why: the case's ``expect`` entry
    (``source="case"``), the paper's result that predicts it (``source="theory"``, e.g.
    Proposition 4 for the midpoint rule, or the hypothesis whose failure makes a result not
    applicable), no prediction at all (``source="observation"``: reported, not counted), or the
    default ``holds``."""

    expected: str
    source: ExpectationSource
    by: str | None = None  # the predicting result (theory) or why nothing predicts it (observation)

    def describe(self) -> str:
        if self.source == "theory":
            return f"expected: {self.by}"
        if self.source == "observation":
            return "observation"
        if self.source == "case":
            return f"expected: {self.expected} (case)"
        return f"expected: {self.expected}" if self.expected != "holds" else ""


@dataclass
class CaseResult:
    case: Case
    step: sp.Rational
    region: Box | None
    structure: list[Finding] = field(default_factory=list)
    schemes: dict[str, SchemeResult] = field(default_factory=dict)
    contradictions: list[Contradiction] = field(default_factory=list)
    checks: tuple = props.DEFAULT_GROUPS
    engine: str = "ipopt"          # the DT-OCPs' NLP engine
    cross_check: bool = False
    comparison: list | None = None   # phverify compare: one SchemeRow per scheme (run.compare)

    @property
    def name(self) -> str:
        """The case's name."""
        return self.case.name

    @property
    def sha256(self) -> str:
        """SHA-256 of the case file that produced this result."""
        return self.case.sha256

    def finding(self, scheme: str, prop: str) -> Finding | None:
        """The finding of property ``prop`` for ``scheme`` (None when it was not checked)."""
        sr = self.schemes.get(scheme)
        return next((f for f in sr.findings if f.name == prop), None) if sr else None

    def findings(self):
        """(scheme, finding) for every finding of every analysed scheme."""
        return [(s, f) for s, sr in self.schemes.items() for f in sr.findings]

    def expectation(self, scheme: str, finding: Finding) -> Expectation:
        """What ``finding`` of ``scheme`` was measured against (see :func:`expectation`)."""
        return expectation(self.case, scheme, finding)

    @property
    def ok(self) -> bool:
        """True when every finding matches its expectation (exit code 0)."""
        return self.exit_code == 0

    @property
    def exit_code(self) -> int:
        """2 when a check broke down (an ``error`` finding), 1 when a finding contradicts its
        expectation, 3 when the case was analysed but a verdict could not be reached (an
        unexpected ``inconclusive``), 0 when every finding is as expected (docs/design.md,
        "Expectations and exit codes"). A case refused before analysis exits 2 as well."""
        if any(f.status is Status.ERROR for s in self.schemes.values() for f in s.findings):
            return 2
        if len(self.unanalysed) < len(self.contradictions):
            return 1
        return 3 if self.unanalysed else 0

    @property
    def unanalysed(self) -> list[Contradiction]:
        """The contradictions whose finding is inconclusive (no verdict was reached)."""
        return [c for c in self.contradictions if c.found == Status.INCONCLUSIVE.value]


def default_region(case: Case) -> Box:
    """The region V of sampled checks: a box around x0 and xN (or [-2, 2]^n)."""
    points = [case.problem.x0, case.problem.xN] if case.problem else []
    return Box.around(points, case.system.n, margin=1.0 if points else 2.0)


def with_horizons(case: Case, horizons) -> Case:
    """The case with its transition problem's horizons replaced (``--horizons``)."""
    if horizons is None:
        return case
    if case.problem is None:
        raise DeclarationError(f"{case.path.name}: horizons were given but the case declares no `problem`",
                               "add problem = phverify.TransitionProblem(...) to the case or drop the horizons")
    from phverify.core.model import TransitionProblem
    p = case.problem
    try:
        problem = TransitionProblem(p.x0, p.xN, p.u_max, tuple(horizons), p.x_max)
    except PHVerifyError as err:
        raise type(err)(f"{case.path.name}: {err.problem}", err.fix) from None
    return dataclasses.replace(case, problem=problem)


def with_mpc(case: Case, overrides: dict | None) -> Case:
    """The case with its MPCProblem's horizons, steps or terminal replaced (``phverify mpc --horizons``
    ...); refused when the case declares no MPCProblem."""
    if overrides is None:
        return case
    if case.mpc is None:
        raise DeclarationError(f"{case.path.name} declares no `mpc`", "add mpc = phverify.MPCProblem(x0=..., "
                               "target=..., terminal='equality') to the case")
    if not overrides:
        return case
    try:
        mpc = dataclasses.replace(case.mpc, **overrides)
    except PHVerifyError as err:
        raise type(err)(f"{case.path.name}: {err.problem}", err.fix) from None
    return dataclasses.replace(case, mpc=mpc)


def analyse_case(case: Case, options: Options) -> CaseResult:
    from phverify.schemes.plugins import load_scheme
    for spec in options.plugins:     # a worker process registers the user's schemes again
        load_scheme(spec)
    case = with_mpc(with_horizons(case, options.horizons), options.mpc)
    step = options.step if options.step is not None else case.step
    region = default_region(case)
    from phverify.ocp.transcription import ENGINE
    result = CaseResult(case, step, region, checks=options.checks, engine=options.engine or ENGINE,
                        cross_check=options.cross_check)
    result.structure = validate(case.system, region, options.seed)
    for scheme in options.schemes:
        result.schemes[scheme] = analyse_scheme(case, scheme, step, region, options)
        if options.requested and result.schemes[scheme].unsupported:
            err = result.schemes[scheme].unsupported_error
            assert err is not None, "analyse_scheme records the error beside its message"
            _refuse_unsupported(case, scheme, err, options.requested)
    result.contradictions = contradictions(case, result.schemes)
    if options.compare:
        from phverify.run.compare import comparison, zoh_cost
        result.comparison = comparison(result, zoh_cost(case, step))
    return result


def _refuse_unsupported(case: Case, scheme: str, err: UnsupportedError, requested: str) -> None:
    """A scheme the user asked for by name that cannot analyse the case: exit 2 with the reason."""
    others = [s for s in SCHEMES if s != scheme]
    how = (f"drop --scheme {scheme}" if requested == "--scheme" else f"leave {scheme!r} out of schemes=")
    raise UnsupportedError(f"{case.path.name}: the requested scheme {scheme} cannot analyse this case: "
                           f"{err.problem}", how + (f" (or use {' or '.join(others)})" if others else ""))


def analyse_scheme(case: Case, scheme: str, step, region: Box, options: Options) -> SchemeResult:
    start = time.perf_counter()
    try:
        model = discretize(case.system, scheme, step, options.gradient or case.gradient)
    except UnsupportedError as err:
        return SchemeResult(scheme, None, unsupported=str(err), unsupported_error=err)
    ctx = SchemeContext(model, case.problem, region, options.seed,
                        options.figure_dir and f"{options.figure_dir}/{scheme}", case.claims.get(scheme, {}),
                        options.timeout, options.progress, extend_horizons=not options.exact_horizons,
                        engine=options.engine, cross_check=options.cross_check, mpc=case.mpc)
    result = SchemeResult(scheme, model)
    for prop in props.REGISTRY:
        if prop.group not in options.checks:
            continue
        if options.progress:
            options.progress(f"{case.name}: {scheme}: {prop.name}")
        ctx.current = prop
        finding = _run(prop, ctx)
        ctx.findings[prop.name] = finding
        result.findings.append(finding)
    result.seconds = time.perf_counter() - start
    return result


def _run(prop: PropertySpec, ctx: SchemeContext) -> Finding:
    """The property's finding, with CasADi's warnings during the check summarised in its notes."""
    with caught() as warnings:
        finding = _checked(prop, ctx)
    said = summary(warnings)
    if said:
        finding.notes.append(said)
    return _rounding_bound(finding, ctx.model)


def _rounding_bound(finding: Finding, model) -> Finding:
    """A model whose matrices are float roundings (``model.rounded``) proves nothing from their
    values: a ``proved`` finding becomes ``passed``, and every finding the scheme does not declare
    exact under rounding (decided by exact structure only) names the rounding in its evidence and
    JSON (``rounded``), so that no value it reports reads as exact."""
    if not model.rounded or finding.name in model.exact_under_rounding:
        return finding
    finding.details["rounded"] = model.rounded
    if finding.status is Status.PROVED:
        finding.status = Status.PASSED
        finding.evidence += f" [exact on the model's matrices, which are roundings: {model.rounded}; so passed]"
    elif model.rounded not in finding.evidence:        # rounding-aware checks name it themselves
        finding.evidence += f" [on the model's matrices, which are roundings: {model.rounded}]"
    return finding


def _checked(prop: PropertySpec, ctx: SchemeContext) -> Finding:
    try:
        return prop.check(ctx)
    except UnsupportedError as err:
        return Finding(prop.name, Status.INCONCLUSIVE, str(err))
    except DeclarationError:
        raise                      # bad input (e.g. an unreachable target): refuse the whole case
    except PHVerifyError as err:
        return Finding(prop.name, Status.ERROR, str(err))


EXIT_SEVERITY = (2, 1, 3, 0)   # the exit code of several cases: the most severe one present


def worst_exit(codes) -> int:
    """The exit code of a run of several cases: 2 (something could not be analysed) before 1
    (a contradiction) before 3 (no verdict) before 0."""
    present = set(codes)
    return next((c for c in EXIT_SEVERITY if c in present), 0)


def matches(expected: str, status: Status) -> bool:
    """Whether a finding of ``status`` meets the expectation ``expected``."""
    if status is Status.SKIPPED or expected == "observed":
        return True   # not checked, or predicted by nothing: neither confirms nor contradicts
    if expected == "holds":
        return status.holds or status is Status.VACUOUS
    return status.value == expected


def expectation(case: Case, scheme: str, finding: Finding) -> Expectation:
    """The rule of default expectations from the theory (README, "Expectations"):

    1. the case's own ``expect`` entry for (scheme, property), when there is one, decides;
    2. otherwise a ``failed`` finding that carries ``expected_by`` (the paper's result that
       predicts exactly this failure, e.g. Proposition 4 for the midpoint rule when
       ran B is not inside ker R^{1/2} Q J_-^{-1}) is expected to fail;
    3. a ``not-applicable`` finding (a hypothesis of the result fails, e.g. Assumption 8's
       0 < s < n) is what the theory expects of a case outside its setting, and a
       ``vacuous`` one holds trivially: neither is a contradiction;
    4. a finding that carries ``observation`` (no result of the paper predicts the property
       here, e.g. the midpoint turnpike) is reported and not counted;
    5. otherwise the finding is expected to hold (``proved`` or ``passed``).

    A failure without ``expected_by`` (e.g. DDR failing Theorem 9 or Theorem 15 whose
    hypotheses were verified) therefore always contradicts the default."""
    explicit = case.explicit(scheme, finding.name)
    if explicit is not None:
        return Expectation(explicit, "case")
    if finding.expected_by and finding.status is Status.FAILED:
        return Expectation("failed", "theory", finding.expected_by)
    if finding.status in (Status.NOT_APPLICABLE, Status.VACUOUS):
        return Expectation(finding.status.value, "theory", finding.expected_by or "the theory (see the evidence)")
    if finding.observation:
        return Expectation("observed", "observation", finding.observation)
    return Expectation("holds", "default")


def contradictions(case: Case, schemes: dict[str, SchemeResult]) -> list[Contradiction]:
    found = []
    for scheme, result in schemes.items():
        for finding in result.findings:
            expected = expectation(case, scheme, finding).expected
            if not matches(expected, finding.status):
                found.append(Contradiction(scheme, finding.name, expected, finding.status.value))
    return found
