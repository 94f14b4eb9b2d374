"""What a property is and what its check receives.

A :class:`PropertySpec` declares one property once: its JSON name, the ``--checks`` group
that selects it, the paper's result it checks (per scheme where that differs), the
properties it requires, and its check function. :mod:`phverify.properties` collects the
specs into the registry that the runner, the report, the CLI and the pytest plugin read.

A :class:`SchemeContext` is the input of a check. Facts that several properties use are
typed objects on it (:class:`SchemeFacts`): the manifold M, the rank facts of its
Jacobian, the constant c of Assumption 8. A check reads the verdict of another property
only through :meth:`SchemeContext.prior`, and only of a property it declared in
``requires``.
"""
from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from phverify.core.discrete import DiscreteModel
from phverify.core.errors import UnsupportedError
from phverify.core.findings import Finding, Status
from phverify.core.model import MPCProblem, TransitionProblem
from phverify.core.region import Box

if TYPE_CHECKING:
    from phverify.numeric.compile import NumericModel
    from phverify.numeric.geometry import Manifold


Hypotheses = Literal["hold", "fail", "undecided"]   # what the checks establish about a theorem's hypotheses


@dataclass(frozen=True)
class PropertySpec:
    """One property, declared once.

    ``results`` maps a scheme name (or None, the default) to the paper's result with its
    name, e.g. ``{None: "Proposition 11 (steady states)"}``. ``requires``: the properties whose
    verdict this one's depends on; selecting this property selects their groups too, and they
    run first. ``after``: properties that run first when they are selected, whose verdicts only
    add notes or narrow the theory that applies. Both may be read with
    :meth:`SchemeContext.prior`. ``aliases``: former JSON names, still accepted in ``expect``
    and written beside the name for one release."""

    name: str
    group: str
    results: dict[str | None, str]
    check: Callable[[SchemeContext], Finding]
    requires: tuple[str, ...] = ()
    after: tuple[str, ...] = ()
    aliases: tuple[str, ...] = ()

    def result(self, scheme: str | None = None) -> str:
        """The paper's result this property checks for ``scheme``."""
        return self.results.get(scheme, self.results[None])


@dataclass(frozen=True)
class JacobianRank:
    """Typed rank facts of DF on M, from the manifold property (used by Assumption 8)."""

    rank: int | None
    kernel_dim: int | None
    rank_range: tuple | None     # (min, max) over sampled points; None when decided exactly
    proved: bool

    @property
    def constant(self) -> bool:
        return self.rank_range is None or self.rank_range[0] == self.rank_range[1]


@dataclass
class SchemeFacts:
    """Facts computed once per scheme and shared by the properties that use them."""

    rank: JacobianRank | None = None                                  # set by the manifold property
    constants: dict[Any, Any] = field(default_factory=dict)          # region -> ManifoldConstant (Assumption 8)


@dataclass
class SchemeContext:
    """Input of a property check for one scheme of one case."""

    model: DiscreteModel
    problem: TransitionProblem | None
    region: Box
    seed: int
    figure_dir: str | None = None
    claims: dict = field(default_factory=dict)   # the paper's stated values, compared in the report
    timeout: float | None = None                 # seconds per OCP solve
    progress: Callable[[str], None] | None = None
    facts: SchemeFacts = field(default_factory=SchemeFacts)
    findings: dict[str, Finding] = field(default_factory=dict)   # the verdicts so far (the runner writes them)
    current: PropertySpec | None = None                          # the property being checked
    extend_horizons: bool = True     # the turnpike may add doublings when its rule needs more span
    engine: str | None = None        # the DT-OCP's NLP engine (None: the default, ocp.transcription.ENGINE)
    cross_check: bool = False        # re-solve each best start with the other engine
    mpc: MPCProblem | None = None    # the closed-loop MPC problem (with its bounds), or None

    @cached_property
    def compiled(self) -> NumericModel:
        from phverify.numeric.implicit import compile_model
        return compile_model(self.model)

    @cached_property
    def manifold(self) -> Manifold:
        """The scheme's manifold M, derived once per context."""
        if not self.model.has_manifold_map:
            reason = (self.model.factor_problem or "no factor of R").split("; ")[0]
            raise UnsupportedError(reason, "supply R_sqrt=G with G^T G = R")
        from phverify.numeric.geometry import derive_manifold
        return derive_manifold(self.model)

    def manifold_is_everything(self) -> bool:
        """M = R^n: F vanishes identically (no normal rows for a subspace M, or F = 0 symbolically)."""
        normal = getattr(self.manifold, "normal", None)
        if self.model.linear is not None and normal is not None:
            return normal.shape[0] == 0
        return self.model.manifold_map is not None and all(e == 0 for e in self.model.manifold_map)

    def seeds(self, owner: str, stream: str) -> np.random.SeedSequence:
        """The random stream ``stream`` of property ``owner``: ``SeedSequence(seed)`` spawned by the
        two names (stable CRC-32 keys), so that streams are independent of one another and of the
        order in which the properties run, and all of them are fixed by the one ``--seed``."""
        key = (zlib.crc32(owner.encode()), zlib.crc32(stream.encode()))
        return np.random.SeedSequence(self.seed, spawn_key=key)

    def rng(self, owner: str, stream: str) -> np.random.Generator:
        """A NumPy generator on the stream :meth:`seeds` names."""
        return np.random.default_rng(self.seeds(owner, stream))

    def int_seed(self, owner: str, stream: str) -> int:
        """An integer seed from the stream :meth:`seeds` names (for Hypothesis and ``random``)."""
        return int(self.seeds(owner, stream).generate_state(1)[0])

    def prior(self, name: str) -> Finding | None:
        """The finding of property ``name``, declared in ``requires`` or ``after`` (None when it was
        not selected)."""
        if self.current is not None and name not in self.current.requires + self.current.after:
            raise RuntimeError(f"property {self.current.name!r} reads {name!r} without requiring it")
        return self.findings.get(name)


def theorem_9_hypotheses(ctx: SchemeContext) -> tuple[Hypotheses, str | None]:
    """Whether Theorem 9's (and so Theorem 15's) hypotheses hold for this scheme, as far as the
    checks that ran establish: ("hold", None), ("fail", why) — the theory does not apply — or
    ("undecided", why) — Assumption 8 was not checked or is inconclusive. Strict dissipativity and
    the turnpike read the same answer (both run after Assumption 8)."""
    if ctx.model.dissipation_depends_on_input:
        return "fail", "the dissipation depends on u, so Theorem 9 (and with it Theorem 15) does not apply"
    if not ctx.model.covered_by_theorem_9:
        return "fail", (f"Theorems 9 and 15 are proved for the paper's DDR, not for the {ctx.model.scheme} scheme")
    if not ctx.model.theorems_apply:
        return "fail", ("Theorem 15 (sum turnpike) is proved for quadratic H (Proposition 7's DDR), not for this "
                        "Hamiltonian")
    a8 = ctx.prior("assumption_8")
    if a8 is None:
        return "undecided", "Assumption 8 was not checked (run --checks manifold too)"
    if a8.status in (Status.FAILED, Status.NOT_APPLICABLE):
        return "fail", f"Assumption 8 is {a8.status.value}"
    if not a8.status.holds:
        return "undecided", f"Assumption 8 is {a8.status.value}"
    return "hold", None


def manifold_of(ctx: SchemeContext) -> Manifold:
    """The scheme's manifold M (:attr:`SchemeContext.manifold`)."""
    return ctx.manifold
