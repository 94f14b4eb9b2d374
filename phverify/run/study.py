"""Studies over the step size h (paper, Remark 10): ``phverify study CASE --steps 1,1/2,1/10``.

For each scheme (ddr, midpoint, exact) and each step h, one independent *unit*:

- M_h: the scheme's conservative subspace. DDR and midpoint: M_h = ker R^{1/2} Q J_-^{-1}
  (Theorem 9, Proposition 4; exact rationals). The exact (zero-order-hold) scheme: M_h = ker S_h,
  S_h the Schur complement of its dissipation form, i.e. the states from which some held input
  dissipates nothing over one step (floating point; the smallest subspace w.r.t. which strict
  dissipativity with storage H can hold).
- its largest principal angle to M_0 = ker R^{1/2} Q (Proposition 1, continuous time);
- the decision of :mod:`phverify.certify.linear_decision`: strict dissipativity with storage H
  w.r.t. M_h, alpha = c^2 dist^2, d(x, u) >= c^2 dist(x, M_h)^2 (c includes the step's factor h;
  ``c_rate`` = c / sqrt(h) is the per-unit-time constant);
- the turnpike sweep over fixed physical times T: N = round(T / h) steps, the optimal cost, and
  the time-weighted sums h * sum_{k<N} dist^2(x_k, M_h) and h * sum_{k<N} dist^2(x_k, M_0).

Linear cases (constant J, R, quadratic H) get all three schemes with the exact decision. Nonlinear
cases get the DDR only (the paper's midpoint rule and the exact scheme are linear): M_h from
:mod:`phverify.numeric.geometry`, the strict-dissipativity finding and the turnpike sweep of
:mod:`phverify.run.pipeline` (each horizon the best of the start portfolio, with its gap to the energy
lower bound), so a nonlinear row's cost is "the best of K starts", never "the optimum".

``--param k=1,2,4`` (repeatable) adds a grid over the case's params, crossed with the steps. Units run
through :mod:`phverify.run.executor` (sequential, ``--jobs N``, ``--dask ADDRESS``); each unit is a pure
function of (case path, scheme, step, times, params), so the rows are identical whatever runs them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from enum import Enum
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy as sp

from phverify.core.errors import DeclarationError

if TYPE_CHECKING:
    from collections.abc import Callable

    from phverify.certify.linear_decision import Decision
    from phverify.core.discrete import DiscreteModel
    from phverify.ocp.solution import OCPSolution
    from phverify.schemes.zoh import ZOHModel

STUDY_SCHEMES = ("ddr", "midpoint", "exact")


def _positive_numbers(text: str, flag: str, example: str) -> list[tuple[str, Fraction]]:
    """Like :func:`_real_numbers`, every value > 0."""
    out = _real_numbers(text, flag, f"{flag} {example}")
    for item, value in out:
        if value <= 0:
            raise DeclarationError(f"{flag} entry {item!r} is not positive", f"write e.g. {flag} {example}")
    return out


def parse_steps(text: str) -> list[tuple[str, sp.Rational]]:
    """'1,1/2,0.1' -> [('1', 1), ('1/2', 1/2), ('0.1', 1/10)]: exact rationals, labels as written, from
    the largest step to the smallest, each value once."""
    values = _distinct(_positive_numbers(text, "--steps", "1,1/2,1/10"), reverse=True)
    return [(label, sp.Rational(v.numerator, v.denominator)) for label, v in values]


def parse_times(text: str) -> list[str]:
    """Physical times T as written, ascending, each value once (the sums' trend reads them in order)."""
    return [label for label, _ in _distinct(_positive_numbers(text, "--times", "10,20,40"))]


def _distinct(values, reverse: bool = False) -> list:
    """Sorted by value, the first label of each value kept."""
    seen: dict[Fraction, tuple[str, Fraction]] = {}
    for label, v in values:
        seen.setdefault(v, (label, v))
    return sorted(seen.values(), key=lambda lv: lv[1], reverse=reverse)


def parse_schemes(text: str | None) -> tuple | None:
    """The schemes named by ``--schemes`` (None: not given, all that apply)."""
    from phverify.run.options import choose
    if not text:
        return None
    return choose(text, STUDY_SCHEMES, "scheme", "--schemes",
                  f"use a comma-separated subset of {','.join(STUDY_SCHEMES)}")


def parse_params(items) -> list[tuple[str, list[str]]]:
    """['k=1,2,4', 'c=1/2'] -> [('k', ['1', '2', '4']), ('c', ['1/2'])]: a grid over case params."""
    grid: list[tuple[str, list[str]]] = []
    for item in items or ():
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not name.isidentifier():
            raise DeclarationError(f"--param {item!r} is not NAME=V1,V2,...", "write e.g. --param k=1,2,4")
        if any(name == other for other, _ in grid):
            raise DeclarationError(f"--param {name} is given twice", "give each param once, values comma-separated")
        labels = [label for label, _ in _distinct(_real_numbers(values, f"--param {name}", f"--param {name}=1,2,4"))]
        grid.append((name, labels))
    return grid


def _real_numbers(text: str, flag: str, usage: str) -> list[tuple[str, Fraction]]:
    """'1,1/2,0.1' -> [('1', 1), ('1/2', 1/2), ('0.1', 1/10)]: exact values, labels as written."""
    out = []
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        try:
            out.append((item, Fraction(item)))
        except (ValueError, ZeroDivisionError):
            raise DeclarationError(f"{flag} entry {item!r} is not a number", f"write e.g. {usage}") from None
    if not out:
        raise DeclarationError(f"{flag} is empty", f"write e.g. {usage}")
    return out


def param_points(grid) -> list[tuple]:
    """The crossed grid: [(('k', '1'), ('c', '1/2')), ...] in the order the values were given."""
    import itertools
    names = [name for name, _ in grid]
    return [tuple(zip(names, combo)) for combo in itertools.product(*(labels for _, labels in grid))]


def horizon(T: str, h: sp.Rational) -> int:
    """N = round(T / h), in exact arithmetic (at least 1)."""
    ratio = Fraction(T) / Fraction(int(h.p), int(h.q))
    return max(1, int(math.floor(ratio + Fraction(1, 2))))


def _orthonormal_normal(N, n: int) -> np.ndarray:
    N = np.array(np.array(N, dtype=float)).reshape(-1, n)
    if N.shape[0] == 0:
        return np.zeros((n, 0))
    q, _ = np.linalg.qr(N.T)
    return q


def _angle_deg(Nh: np.ndarray, N0: np.ndarray) -> float | None:
    """Largest principal angle (degrees) between the subspaces ker Nh^T and ker N0^T (both given by
    orthonormal normal bases): the angle between their normal spaces, when the dimensions agree."""
    import scipy.linalg
    if Nh.shape[1] != N0.shape[1]:
        return None
    if Nh.shape[1] == 0:
        return 0.0
    return float(np.degrees(np.max(scipy.linalg.subspace_angles(Nh, N0))))


def _float_equations(N: np.ndarray, states) -> list[str]:
    """Equations of ker N for float rows N: the reduced row echelon form (pivots by column-pivoted QR),
    coefficients to 10 significant digits."""
    import scipy.linalg
    N = np.atleast_2d(N)
    _, _, piv = scipy.linalg.qr(N, pivoting=True)
    pivots = np.sort(piv[:N.shape[0]])
    E = np.linalg.solve(N[:, pivots], N)
    out = []
    for row in E:
        terms = [(float(f"{c:.10g}"), s) for c, s in zip(row, states) if abs(c) > 1e-12]
        expr = sum(int(c) * s if c == int(c) else sp.Float(c, 10) * s for c, s in terms)
        out.append(f"{expr} = 0")
    return out


def _system_at(case, params: tuple):
    if not params:
        return case.system
    return case.system.with_params({name: sp.Rational(Fraction(label).numerator, Fraction(label).denominator)
                                    for name, label in params})


def validated_system(case, params: tuple):
    """The case's system at one params point, refused (exit 2) unless it passes the structure checks
    of ``phverify check`` (J skew, R >= 0, Q > 0, ...): a study reports nothing for a system that
    check would refuse."""
    from phverify.core.errors import PHVerifyError
    from phverify.run.pipeline import default_region
    from phverify.run.validation import validate
    where = f" at {', '.join(f'{k} = {v}' for k, v in params)}" if params else ""
    try:
        system = _system_at(case, params)
        undefined = [name for name in ("J", "R", "Q", "B", "H")
                     if getattr(system, name) is not None and getattr(system, name).has(sp.zoo, sp.nan, sp.oo, -sp.oo)]
        if undefined:
            raise DeclarationError(f"{undefined[0]} is undefined (a division by zero)",
                                   "choose param values for which every entry of J, R, Q, B is finite")
        validate(system, default_region(case), 0)
    except PHVerifyError as err:
        raise type(err)(f"{case.name}{where}: {err.problem}", err.fix) from None
    except (ArithmeticError, TypeError, ValueError) as err:   # e.g. a division by a param set to 0
        raise DeclarationError(f"{case.name}{where}: the system is undefined ({type(err).__name__}: {err})",
                               "choose param values for which every entry of J, R, Q, B is finite") from None
    return system


def run_unit(case_path: str, scheme: str, step_label: str, times: tuple, params: tuple = ()) -> list[StudyRow]:
    """All rows of one (scheme, step, params): a pure function of its arguments (picklable, so it runs
    in a process pool or on a Dask worker unchanged)."""
    from phverify.core.cache import RUN_CACHE
    from phverify.run.case import load_case
    from phverify.run.executor import warm_imports
    warm_imports()                  # the same process state in any executor
    RUN_CACHE.clear()               # no unit keeps another's models alive (a 1000-state unit holds ~2 GiB)
    case = load_case(case_path)
    system = _system_at(case, params)
    (label, h), = parse_steps(step_label)
    unit = _Unit(scheme, label, h, times, system, _m0(system))
    if _dense_linear(system):
        return _linear_rows(unit, case.problem)
    return _pipeline_rows(unit, case)


def _dense_linear(system) -> bool:
    """Whether the study's dense linear route applies: constant J, R, quadratic H, and at most
    EXACT_DENSE_MAX states (beyond, the dense exact A, W and Schur complement carry J_-^{-1}'s
    ~900-digit entries at n = 1000, so DDR and midpoint rows come from the check pipeline's sparse
    step route, and the dense zero-order-hold scheme is left out)."""
    from phverify.core.discrete import EXACT_DENSE_MAX
    from phverify.schemes import zoh
    return zoh.supports(system) is None and system.n <= EXACT_DENSE_MAX


class _Absent(Enum):
    """A StudyRow field that a row of its kind does not carry (left out of the JSON); an Enum
    member, so that it stays itself through pickling (rows come back from worker processes)."""

    ABSENT = "absent"


_UNSET: Any = _Absent.ABSENT


@dataclass
class StudyRow:
    """One row of the study: one (scheme, step h, physical time T, params) with N = round(T / h).

    Every row carries the fields up to ``counterexample_fits_up_to``; a linear scheme's rows add
    ``counterexample_admissible_at_x0`` and (dense route) ``other_storage``, a row from the check
    pipeline (nonlinear, or linear beyond EXACT_DENSE_MAX states) ``turnpike``, and a row whose solve
    failed ``unreachable`` or ``reachability``. ``to_json`` writes the fields a
    row carries, in this order."""

    scheme: str
    step: str
    T: str
    N: int
    params: dict
    cost: float | None
    optimum: str | None
    gap: float | None
    solver_status: str
    success: bool
    weighted_sum: float | None                  # h sum_{k<N} dist^2(x_k, M_h)
    weighted_sum_M0: float | None               # the same for M_0 = ker R^{1/2} Q
    c: float | None                             # d >= c^2 dist^2 (the study's convention)
    c_rate: float | None                        # c / sqrt(h): the check pipeline's c
    strict_dissipativity: str
    strict_dissipativity_detail: dict
    manifold: list
    angle_to_M0_deg: float | None
    counterexample_fits_up_to: Any
    counterexample_admissible_at_x0: Any = _UNSET
    other_storage: Any = _UNSET
    turnpike: Any = _UNSET
    unreachable: Any = _UNSET
    reachability: Any = _UNSET

    def to_json(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not _UNSET}


class _Unit:
    """What every row of a unit shares: scheme, step, times, system, M_0's orthonormal normal basis."""

    def __init__(self, scheme, label, h, times, system, m0):
        self.scheme, self.label, self.h, self.times, self.system = scheme, label, h, times, system
        self.N0, _ = m0
        self.params = {str(k): str(v) for k, v in system.params.items()}

    def row(self, T, N, **values) -> StudyRow:
        return StudyRow(scheme=self.scheme, step=self.label, T=T, N=N, params=self.params, **values)

    def skipped(self, reason: str) -> list[StudyRow]:
        return [self.row(T, horizon(T, self.h), cost=None, optimum=None, gap=None, solver_status="skipped",
                         success=False, weighted_sum=None, weighted_sum_M0=None, c=None, c_rate=None,
                         strict_dissipativity="skipped",
                         strict_dissipativity_detail={"status": "skipped", "evidence": reason}, manifold=[],
                         angle_to_M0_deg=None, counterexample_fits_up_to=None) for T in self.times]

    def sums(self, X: np.ndarray, Nh: np.ndarray | None, dist_h: np.ndarray | None = None) -> tuple:
        """(h sum_{k<N} dist^2(x_k, M_h), the same for M_0) along the states X (rows x_0..x_{N-1})."""
        hf = float(self.h)
        if dist_h is None:
            assert Nh is not None, "M_h's normal basis measures the distances when they are not given"
            dist_h = np.linalg.norm(X @ Nh, axis=1) if Nh.shape[1] else np.zeros(len(X))
        on_m0 = None
        if self.N0 is not None:
            on_m0 = hf * math.fsum(np.linalg.norm(X @ self.N0, axis=1) ** 2) if self.N0.shape[1] else 0.0
        return hf * math.fsum(dist_h ** 2), on_m0


@dataclass
class _LinearScheme:
    """One linear scheme at one step: its model, M_h (normal rows and equations), the decision and
    the OCP solver (``solve(N)``) with its dynamics (A, Bd) for the reachability LP."""

    model: ZOHModel | DiscreteModel
    normal: np.ndarray | sp.Matrix | None
    equations: list
    decision: Decision
    A: np.ndarray
    Bd: np.ndarray
    solve: Callable[[int], OCPSolution]


def _linear_scheme(unit: _Unit, problem) -> _LinearScheme:
    from phverify.certify.linear_decision import decide_model, schur_normal
    if unit.scheme == "exact":
        from phverify.ocp.zoh import solve as solve_zoh
        from phverify.schemes import zoh
        model = zoh.discretize(unit.system, unit.h)
        normal = schur_normal(model)
        equations = _float_equations(normal, unit.system.states) if normal.size else []
        return _LinearScheme(model, normal, equations, decide_model(model, normal), model.Ad, model.Bd,
                             lambda N: solve_zoh(model, problem, N))
    from phverify.numeric.geometry import derive_manifold
    from phverify.ocp.transcription import solve_ocp
    from phverify.schemes import discretize
    discrete = discretize(unit.system, unit.scheme, unit.h)
    manifold = derive_manifold(discrete)
    assert discrete.linear is not None, "run_unit gives _linear_rows a linear system only"
    A, Bd = (np.array(M, dtype=float) for M in (discrete.linear.A, discrete.linear.Bd))
    return _LinearScheme(discrete, manifold.normal, [f"{e} = 0" for e in manifold.equations],
                         decide_model(discrete, manifold.normal), A, Bd,
                         lambda N: solve_ocp(discrete, problem, N, check=False))


def _linear_rows(unit: _Unit, problem) -> list[StudyRow]:
    from phverify.certify.storage_sdp import search
    from phverify.ocp.transcription import reachable
    scheme = _linear_scheme(unit, problem)
    Nh = _orthonormal_normal(scheme.normal, unit.system.n)
    decision = scheme.decision
    shared = dict(c=decision.c, c_rate=None if decision.c is None else decision.c / math.sqrt(float(unit.h)),
                  strict_dissipativity=decision.status, strict_dissipativity_detail=decision.to_json(),
                  manifold=scheme.equations, angle_to_M0_deg=_angle_deg(Nh, unit.N0) if unit.N0 is not None else None,
                  counterexample_fits_up_to=_counterexample_fit(decision.counterexample, problem),
                  counterexample_admissible_at_x0=_admissible_at_x0(decision.counterexample, problem),
                  other_storage=search(scheme.model, scheme.normal).to_json())
    rows = []
    for T in unit.times:
        N = horizon(T, unit.h)
        sol = scheme.solve(N)
        if not sol.success:           # no numbers; the LP (only here) tells unreachable from a solver failure
            decided = reachable(scheme.A, scheme.Bd, problem, N)
            if decided is False:
                why = {"solver_status": "unreachable", "unreachable": f"x_N cannot be reached from x_0 in N = {N} "
                       f"steps with {problem.describe_bounds()} (an LP on the dynamics, HiGHS)"}
            else:
                why = {"reachability": "reachable (LP)" if decided else
                       "undecided (HiGHS stopped in numerical trouble)"}
            rows.append(unit.row(T, N, cost=None, optimum=None, gap=None, success=False, weighted_sum=None,
                                 weighted_sum_M0=None, **shared, **{"solver_status": sol.status, **why}))
            continue
        weighted, weighted_0 = unit.sums(np.asarray(sol.x, dtype=float)[:N], Nh)
        rows.append(unit.row(T, N, cost=float(sol.cost), optimum="global (convex QP)", gap=None,
                             solver_status=sol.status, success=True, weighted_sum=weighted,
                             weighted_sum_M0=weighted_0, **shared))
    return rows


def _pipeline_rows(unit: _Unit, case) -> list[StudyRow]:
    """Rows from the check pipeline at step h, horizons N = round(T / h): the DDR of a nonlinear case
    (each cost the best of K starts), or the DDR and midpoint rule of a linear case beyond
    EXACT_DENSE_MAX states (each cost the global optimum of the convex QP, the structured solver's)."""
    import dataclasses

    from phverify.properties.turnpike import sweep_of
    from phverify.run.options import Options
    from phverify.run.pipeline import analyse_scheme, default_region
    from phverify.schemes import zoh
    linear = zoh.supports(unit.system) is None
    if unit.scheme not in (("ddr", "midpoint") if linear else ("ddr",)):
        return unit.skipped(f"the {unit.scheme} scheme " + (_TOO_LARGE if linear else _NEEDS_LINEAR))
    Ns = [horizon(T, unit.h) for T in unit.times]
    problem = dataclasses.replace(case.problem, horizons=tuple(sorted(set(Ns))))
    case = dataclasses.replace(case, system=unit.system, problem=problem)
    result = analyse_scheme(case, unit.scheme, unit.h, default_region(case),
                            Options.build(schemes=(unit.scheme,), step=unit.h))
    if result.unsupported:
        return unit.skipped(result.unsupported)
    found = {f.name: f for f in result.findings}
    manifold_f, diss, turnpike = found["manifold"], found["strict_dissipativity"], found["turnpike"]
    sweep = sweep_of(turnpike)
    M = sweep.manifold if sweep else None
    Nh = _orthonormal_normal(M.normal, unit.system.n) if M is not None and M.normal is not None else None
    angle = _angle_deg(Nh, unit.N0) if Nh is not None and unit.N0 is not None else None
    by_N = {r.N: r for r in sweep.results} if sweep else {}
    if not by_N:                      # the sweep did not run (e.g. no factor G of R(x)): its reason, no numbers
        return unit.skipped(f"turnpike {turnpike.status.value}: {' '.join(turnpike.evidence.split())}")
    c_rate, counterexample = _pipeline_constant(diss)
    # the pipeline's c is per unit time (slack h (||F||^2 - c^2 dist^2)); the study's c has d >= c^2 dist^2
    c = None if c_rate is None else c_rate * math.sqrt(float(unit.h))
    shared = dict(c=c, c_rate=c_rate, strict_dissipativity=diss.status.value,
                  strict_dissipativity_detail={"status": diss.status.value,
                                               "evidence": "the check pipeline's evidence, its c per unit time (the "
                                                           "table's c/√h): " + " ".join(diss.evidence.split()),
                                               "method": f"the check pipeline's strict-dissipativity finding, "
                                                         f"{diss.status.value}, with its evidence under the manifolds"},
                  manifold=[f"{e} = 0" for e in manifold_f.details.get("equations", [])], angle_to_M0_deg=angle,
                  counterexample_fits_up_to=_counterexample_fit(counterexample, case.problem),
                  turnpike=turnpike.status.value,
                  **({"counterexample_admissible_at_x0": _admissible_at_x0(counterexample, case.problem)} if linear
                     else {}))
    unsolved = dict(cost=None, optimum=None, gap=None, success=False, weighted_sum=None, weighted_sum_M0=None)
    unreachable = turnpike.details.get("unreachable", {})
    rows = []
    for T, N in zip(unit.times, Ns):
        if N not in by_N:           # left out of the sweep: its target certified unreachable before any solve
            rows.append(unit.row(T, N, **unsolved, **shared, solver_status="unreachable",
                                 unreachable=unreachable.get(str(N), "left out of the check pipeline's sweep")))
            continue
        r = by_N[N]
        assert r.dist is not None, "sweep() measures dist(x_k, M) along every horizon's optimum"
        if not r.best.success:
            rows.append(unit.row(T, N, **unsolved, **shared, solver_status=r.best.status))
            continue
        weighted, weighted_0 = unit.sums(np.asarray(r.best.x, dtype=float)[:N], Nh, dist_h=r.dist[:N])
        rows.append(unit.row(T, N, cost=float(r.best.cost), gap=r.solve.gap, solver_status=r.best.status,
                             optimum="global (convex QP)" if linear else f"best of {len(r.solve.attempts)} starts",
                             success=True, weighted_sum=weighted, weighted_sum_M0=weighted_0, **shared))
    return rows


def _pipeline_constant(diss) -> tuple[float | None, tuple | None]:
    """(c per unit time, exact counterexample (x, u)) of the pipeline's strict-dissipativity finding in
    the study's sense, the best c with d >= c^2 dist^2: its c when it holds; 0 when it failed with an
    exact zero-dissipation point off M (Proposition 4's (x_0, u)), which that point shows best; else
    None (a sampled violation of one c says nothing of the best one)."""
    if diss.status.holds:
        return diss.details.get("c"), None
    found = diss.details.get("counterexample") or {}
    exact = found.get("exact")
    if diss.status.value == "failed" and exact and found.get("dissipation") == "0" \
            and (found.get("dist_x0_M") or 0) > 0:
        return 0.0, (exact["x0"], exact["u"])
    return None, None


_NEEDS_LINEAR = "needs a linear system (constant J, R, quadratic H)"
_TOO_LARGE = "is dense (block matrix exponentials of order 2n); beyond EXACT_DENSE_MAX states the study runs the DDR " \
    "and the midpoint rule only"


def _m0(system) -> tuple[np.ndarray | None, str]:
    """M_0 = ker R^{1/2} grad^2 H as an orthonormal normal basis, when it is one fixed subspace: constant
    Q and ker R(x) Q the same at three rational sample states (R(x) may vary); else (None, why not)."""
    if system.Q is None:
        return None, "H is not quadratic: M_0 = {x : R^{1/2}(x) grad H(x) = 0} is not a subspace"
    if not (system.R.free_symbols & set(system.states)):
        return _orthonormal_normal(_m0_normal_at(system, {}), system.n), "ker R Q (constant)"
    samples = [dict(zip(system.states, (sp.Rational(k + i, 3 + i) for i in range(system.n)))) for k in (1, 2, 5)]
    normals = [_m0_normal_at(system, point) for point in samples]
    ranks = {N.rows for N in normals}
    stacked = sp.Matrix.vstack(*normals)
    if len(ranks) == 1 and stacked.rank() == normals[0].rows:
        return _orthonormal_normal(normals[0], system.n), "ker R(x) Q, the same subspace at three sample states"
    return None, "ker R(x) Q changes with x: M_0 is not one subspace"


def _m0_normal_at(system, point) -> sp.Matrix:
    from phverify.core.qq import row_basis_qq
    return row_basis_qq(system.R.xreplace(point) * system.Q)


def _admissible_at_x0(counterexample, problem) -> bool | None:
    """Whether the counterexample (x, u), scaled to the size of the case's x_0 (max|x_0,i|), needs an input
    within u_max (None without a counterexample; True without an input bound)."""
    if counterexample is None:
        return None
    fit = _counterexample_fit(counterexample, problem)
    scale = float(np.abs(np.asarray(problem.x0, dtype=float)).max())
    return True if fit is None else bool(scale <= fit)


def _counterexample_fit(counterexample, problem) -> float | None:
    """For a failed decision with counterexample direction (x, u): the largest scale t of the state,
    max|t x_i| (u_max bound: |t u_i| <= u_max), up to which the zero-dissipation input fits the input
    bound; None when there is no counterexample or no input bound (then it fits at every scale)."""
    if counterexample is None:
        return None
    x, u = (np.array([float(sp.sympify(v)) for v in part]) for part in counterexample)
    if problem.u_max is None or not np.any(u):
        return None
    bound = np.broadcast_to(np.asarray(problem.u_max, dtype=float), u.shape)
    t = float(np.min(bound[u != 0] / np.abs(u[u != 0])))
    return t * float(np.abs(x).max())


def applicable_schemes(case, schemes: tuple | None) -> tuple[tuple, dict]:
    """(schemes to run, {scheme left out: why}). A nonlinear case runs the DDR only; naming another
    scheme for it explicitly is refused."""
    from phverify.core.errors import UnsupportedError
    from phverify.schemes import zoh
    reason = zoh.supports(case.system)
    if _dense_linear(case.system):
        return schemes or STUDY_SCHEMES, {}
    runs, why = (("ddr", "midpoint"), _TOO_LARGE + f" (n = {case.system.n})") if reason is None else \
        (("ddr",), f"{_NEEDS_LINEAR}: {reason}")
    others = [s for s in (schemes or ()) if s not in runs]
    if others:
        raise UnsupportedError(f"{case.name}: the {others[0]} scheme {why}",
                               f"use --schemes {','.join(runs)} for this case")
    return tuple(schemes or runs), {s: why for s in STUDY_SCHEMES if s not in runs}


def run_study(case_path, steps: str, times: str = "10,20,40", schemes=None, params=(),
              executor=None, progress: bool | None = None) -> dict:
    """The study document {"study": {"case": ..., "rows": [...]}}, rows ordered by params, scheme, step, T.
    ``params``: ``--param`` items (``'k=1,2'``); ``executor``: an :class:`phverify.run.executor.ExecutorSpec`."""
    from phverify.run.case import load_case
    from phverify.run.executor import ExecutorSpec, run_units
    case = load_case(case_path)
    if case.problem is None:
        raise DeclarationError(f"{case.name} declares no transition problem", "add problem = TransitionProblem(...)")
    step_list = parse_steps(steps)
    time_list = tuple(parse_times(times))
    schemes, left_out = applicable_schemes(case, schemes)
    grid = parse_params(params)
    points = param_points(grid)
    for point in points:                 # every point is declared and validated before any work starts
        validated_system(case, point)
    path = str(Path(case_path).resolve())   # a Dask worker may run in another working directory
    units = [(path, s, label, time_list, point) for point in points for s in schemes for label, _ in step_list]
    results = run_units(run_unit, units, executor or ExecutorSpec(), label=f"{case.name} study", progress=progress)
    rows = [row.to_json() for unit in results for row in unit]
    return {"study": {"case": case.name, "steps": [label for label, _ in step_list], "times": list(time_list),
                      "schemes": list(schemes), "schemes_left_out": left_out,
                      "params": {name: labels for name, labels in grid}, "rows": rows}}
