"""The scheme comparison (``phverify compare``): one row per discretisation of one case, from the
findings of a check run with every available scheme, plus two quantities no single finding holds:

- the largest principal angle between the scheme's manifold M and M_0 = ker R^{1/2} Q, the set
  where the continuous-time system dissipates nothing (both subspaces for linear systems);
- the energy cost at the longest horizon against the exact zero-order-hold scheme's optimum of
  the same transition (phverify.schemes.zoh, the sampled-data truth for a piecewise-constant
  input; linear systems only).

What the comparison finds is the result: no row is assumed, each cell is a finding's status.
"""
from __future__ import annotations

import functools
from dataclasses import asdict, dataclass

import numpy as np

from phverify.core.findings import Finding


@dataclass(frozen=True)
class SchemeRow:
    scheme: str
    analysed: bool
    reason: str | None = None                      # why the scheme could not analyse the case
    energy_balance: str | None = None
    manifold_dimension: int | None = None
    angle_to_M0: float | None = None               # radians, largest principal angle
    strict_dissipativity: str | None = None
    dissipation_constant: str | None = None       # alpha(s) = k s^2: k as computed (exact when it is)
    turnpike: str | None = None
    horizon: int | None = None                     # the longest horizon solved (cost: its best optimum)
    cost: float | None = None
    exact_cost: float | None = None                # the ZOH scheme's optimum at the same horizon
    exact_note: str | None = None                  # why there is none (e.g. x_N unreachable under the bounds)
    mpc: str | None = None

    def to_json(self) -> dict:
        return asdict(self)


def _status(finding: Finding | None) -> str | None:
    if finding is None:
        return None
    return finding.status.value + (" (observation)" if finding.observation else "") + \
        (" (expected)" if finding.expected_by and finding.status.value == "failed" else "")


def principal_angle(N1, N2, n: int) -> float | None:
    """The largest principal angle between ker N1 and ker N2 (rows; None when either is missing)."""
    if N1 is None or N2 is None:
        return None
    bases = []
    for N in (N1, N2):
        A = np.array(N, dtype=float).reshape(-1, n)
        _, sv, vt = np.linalg.svd(A) if A.size else (None, np.zeros(0), np.eye(n))
        rank = int(np.sum(sv > 1e-12 * max(1.0, sv.max(initial=0.0))))
        bases.append(vt[rank:].T)
    U, V = bases
    if U.shape[1] == 0 or V.shape[1] == 0:
        return 0.0 if U.shape[1] == V.shape[1] else float(np.pi / 2)
    small, large = (U, V) if U.shape[1] <= V.shape[1] else (V, U)
    residual = small - large @ (large.T @ small)        # sines of the principal angles: accurate near 0
    sines = np.linalg.svd(residual, compute_uv=False)
    return float(np.arcsin(np.clip(sines.max(initial=0.0), 0.0, 1.0)))


def _dissipation_constant(model, finding: Finding | None) -> str | None:
    """k of alpha(s) = k s^2 when strict dissipativity holds (None otherwise)."""
    if finding is None or not finding.status.holds:
        return None
    decision = finding.details.get("decision")
    if decision and decision.get("c2"):
        return f"c^2 = {decision['c2']}" + (" (of the rounded model)" if model.rounded else "")
    c = finding.details.get("c")
    return f"h c^2 = {float(model.step) * c**2:.6g}" if isinstance(c, float) and c > 0 else None


def comparison(result, exact_cost) -> list[SchemeRow]:
    """The rows of a CaseResult checked with several schemes; ``exact_cost(N)`` gives the ZOH
    scheme's optimum (or None)."""
    from phverify.numeric.geometry import derive_manifold
    from phverify.properties.turnpike import sweep_of
    system = result.case.system
    M0 = (system.R * system.Q) if system.is_linear and system.is_quadratic else None
    rows = []
    for scheme, sr in result.schemes.items():
        if sr.unsupported or sr.model is None:
            rows.append(SchemeRow(scheme, False, reason=sr.unsupported))
            continue
        found = {f.name: f for f in sr.findings}
        manifold = found.get("manifold")
        normal = derive_manifold(sr.model).normal if sr.model.linear is not None and manifold else None
        sweep = sweep_of(found.get("turnpike"))
        solved = [r for r in sweep.results if r.best.success] if sweep else []   # a failed solve has no cost
        N = solved[-1].N if solved else (sweep.horizons[-1] if sweep and sweep.horizons else None)
        if N is None and result.case.problem is not None:
            N = max(result.case.problem.horizons)       # no sweep result: compare the exact scheme there
        exact, exact_note = exact_cost(N) if N is not None else (None, None)
        rows.append(SchemeRow(
            scheme, True, energy_balance=_status(found.get("energy_balance")),
            manifold_dimension=manifold.details.get("dimension", manifold.details.get("kernel_dim"))
            if manifold else None,
            angle_to_M0=principal_angle(normal, M0, system.n) if normal is not None else None,
            strict_dissipativity=_status(found.get("strict_dissipativity")),
            dissipation_constant=_dissipation_constant(sr.model, found.get("strict_dissipativity")),
            turnpike=_status(found.get("turnpike")), horizon=N,
            cost=solved[-1].best.cost if solved else None,
            exact_cost=exact, exact_note=exact_note, mpc=_status(found.get("mpc"))))
    return rows


def zoh_cost(case, step):
    """N -> (the exact ZOH scheme's optimal cost of the case's transition in N steps, None) or
    (None, why not): the scheme does not apply, x_N is unreachable under the bounds (the feasibility
    LP), or the solve failed."""
    from phverify.schemes import zoh
    if case.problem is None or zoh.supports(case.system):
        return lambda N: (None, "the exact (ZOH) scheme needs a linear system and a transition problem")
    from phverify.ocp.transcription import reachable
    from phverify.ocp.zoh import solve
    model = zoh.discretize(case.system, step)

    @functools.cache            # one solve per horizon, shared by the rows
    def cost(N: int) -> tuple[float | None, str | None]:
        if reachable(model.Ad, model.Bd, case.problem, N) is False:
            return None, f"x_N is unreachable in N = {N} steps of the exact scheme under the bounds (LP)"
        sol = solve(model, case.problem, N)
        return (sol.cost, None) if sol.success else (None, f"the exact scheme's solve failed ({sol.status})")
    return cost
