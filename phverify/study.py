"""Studies over the step size h (paper, Remark 10): ``phverify study CASE --steps 1,1/2,1/10``.

For each scheme (ddr, midpoint, exact) and each step h, one independent *unit*:

- M_h: the scheme's conservative subspace. DDR and midpoint: M_h = ker R^{1/2} Q J_-^{-1}
  (Theorem 9, Proposition 4; exact rationals). The exact (zero-order-hold) scheme: M_h = ker S_h,
  S_h the Schur complement of its dissipation form, i.e. the states from which some held input
  dissipates nothing over one step (floating point; the smallest subspace w.r.t. which strict
  dissipativity with storage H can hold).
- its largest principal angle to M_0 = ker R^{1/2} Q (Proposition 1, continuous time);
- the decision of :mod:`phverify.dissipativity_decision`: strict dissipativity with storage H
  w.r.t. M_h, alpha = c^2 dist^2, d(x, u) >= c^2 dist(x, M_h)^2 (c includes the step's factor h;
  ``c_rate`` = c / sqrt(h) is the per-unit-time constant);
- the turnpike sweep over fixed physical times T: N = round(T / h) steps, the optimal cost, and
  the time-weighted sums h * sum_{k<N} dist^2(x_k, M_h) and h * sum_{k<N} dist^2(x_k, M_0).

Units run sequentially or in a ``concurrent.futures.ProcessPoolExecutor`` (``jobs``); each unit is
a pure function of (case path, scheme, step, times), so the rows are identical either way.
"""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import sympy as sp

from .errors import DeclarationError

STUDY_SCHEMES = ("ddr", "midpoint", "exact")


def _positive_numbers(text: str, flag: str, example: str) -> list[tuple[str, Fraction]]:
    """'1,1/2,0.1' -> [('1', 1), ('1/2', 1/2), ('0.1', 1/10)]: exact values, labels as written."""
    out = []
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        try:
            value = Fraction(item)
        except (ValueError, ZeroDivisionError):
            raise DeclarationError(f"{flag} entry {item!r} is not a number", f"write e.g. {flag} {example}") from None
        if value <= 0:
            raise DeclarationError(f"{flag} entry {item!r} is not positive", f"write e.g. {flag} {example}")
        out.append((item, value))
    if not out:
        raise DeclarationError(f"{flag} is empty", f"write e.g. {flag} {example}")
    return out


def parse_steps(text: str) -> list[tuple[str, sp.Rational]]:
    """'1,1/2,0.1' -> [('1', 1), ('1/2', 1/2), ('0.1', 1/10)]: exact rationals, labels as written."""
    return [(label, sp.Rational(v.numerator, v.denominator)) for label, v in _positive_numbers(text, "--steps",
                                                                                             "1,1/2,1/10")]


def parse_times(text: str) -> list[str]:
    return [label for label, _ in _positive_numbers(text, "--times", "10,20,40")]


def parse_schemes(text: str | None) -> tuple:
    if not text:
        return STUDY_SCHEMES
    chosen = tuple(dict.fromkeys(s.strip() for s in text.split(",") if s.strip()))
    unknown = [s for s in chosen if s not in STUDY_SCHEMES]
    if unknown or not chosen:
        raise DeclarationError(f"--schemes names unknown scheme {unknown[0] if unknown else '(none)'!r}",
                               f"use a comma-separated subset of {','.join(STUDY_SCHEMES)}")
    return chosen


def horizon(T: str, h: sp.Rational) -> int:
    """N = round(T / h), in exact arithmetic (at least 1)."""
    ratio = Fraction(T) / Fraction(int(h.p), int(h.q))
    return max(1, int(math.floor(ratio + Fraction(1, 2))))


def _m0_normal(system) -> sp.Matrix:
    """Rows spanning (ker R^{1/2} Q)^perp = (ker R Q)^perp (R >= 0: R^{1/2} Q x = 0 iff R Q x = 0)."""
    from .exact import rowspace_qq
    RQ = system.R * system.Q
    basis = rowspace_qq(RQ) if RQ.rows else []
    return sp.Matrix.hstack(*basis).T if basis else sp.zeros(0, system.n)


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


def run_unit(case_path: str, scheme: str, step_label: str, times: tuple) -> list[dict]:
    """All rows of one (scheme, step): a pure function of its arguments (picklable for a process pool)."""
    from .case import load_case
    from .dissipativity_decision import decide_model, schur_normal
    from .schemes import exact as exact_scheme

    case = load_case(case_path)
    system, problem = case.system, case.problem
    (label, h), = parse_steps(step_label)
    n = system.n
    N0 = _orthonormal_normal(_m0_normal(system), n)
    if scheme == "exact":
        reason = exact_scheme.supports(system)
        if reason:
            return [_skipped_row(scheme, label, T, h, reason, system) for T in times]
        model = exact_scheme.discretize(system, h)
        normal = schur_normal(model)
        decision = decide_model(model, normal)
        equations = _float_equations(normal, system.states) if normal.size else []
        Nh = _orthonormal_normal(normal, n)

        def solve(N):
            return exact_scheme.solve(model, problem, N)
    else:
        from . import discretize, solve_ocp
        from .geometry import derive_manifold
        model = discretize(system, scheme, h)
        if model.linear is None:
            return [_skipped_row(scheme, label, T, h, "the exact decision needs constant J, R (a linear model)",
                                 system) for T in times]
        manifold = derive_manifold(model)
        decision = decide_model(model, manifold.normal)
        equations = [f"{e} = 0" for e in manifold.equations]
        Nh = _orthonormal_normal(manifold.normal, n)

        def solve(N):
            return solve_ocp(model, problem, N, check=False)
    angle = _angle_deg(Nh, N0)
    hf = float(h)
    fits = _counterexample_fit(decision, problem)
    rows = []
    for T in times:
        N = horizon(T, h)
        sol = solve(N)
        X = np.asarray(sol.x, dtype=float)[:N]
        d_h = np.linalg.norm(X @ Nh, axis=1) if Nh.shape[1] else np.zeros(N)
        d_0 = np.linalg.norm(X @ N0, axis=1) if N0.shape[1] else np.zeros(N)
        rows.append({
            "scheme": scheme, "step": label, "T": T, "N": N,
            "params": {str(k): str(v) for k, v in system.params.items()},
            "cost": float(sol.cost), "solver_status": sol.status, "success": bool(sol.success),
            "weighted_sum": hf * float(np.sum(d_h ** 2)),
            "weighted_sum_M0": hf * float(np.sum(d_0 ** 2)),
            "c": decision.c, "c_rate": None if decision.c is None else decision.c / math.sqrt(hf),
            "strict_dissipativity": decision.status,
            "strict_dissipativity_detail": decision.to_json(),
            "manifold": equations,
            "angle_to_M0_deg": angle,
            "counterexample_fits_up_to": fits,
        })
    return rows


def _counterexample_fit(decision, problem) -> float | None:
    """For a failed decision with counterexample direction (x, u): the largest scale t of the state,
    max|t x_i| (u_max bound: |t u_i| <= u_max), up to which the zero-dissipation input fits the input
    bound; None when there is no counterexample or no input bound (then it fits at every scale)."""
    if decision.counterexample is None:
        return None
    x, u = (np.array([float(sp.sympify(v)) for v in part]) for part in decision.counterexample)
    if problem.u_max is None or not np.any(u):
        return None
    bound = np.broadcast_to(np.asarray(problem.u_max, dtype=float), u.shape)
    t = float(np.min(bound[u != 0] / np.abs(u[u != 0])))
    return t * float(np.abs(x).max())


def _skipped_row(scheme, label, T, h, reason, system) -> dict:
    return {"scheme": scheme, "step": label, "T": T, "N": horizon(T, h),
            "params": {str(k): str(v) for k, v in system.params.items()}, "cost": None, "solver_status": "skipped",
            "success": False, "weighted_sum": None, "weighted_sum_M0": None, "c": None, "c_rate": None,
            "strict_dissipativity": "skipped", "strict_dissipativity_detail": {"status": "skipped", "evidence": reason},
            "manifold": [], "angle_to_M0_deg": None, "counterexample_fits_up_to": None}


def run_study(case_path, steps: str, times: str = "10,20,40", schemes=STUDY_SCHEMES, jobs: int = 1) -> dict:
    """The study document {"study": {"case": ..., "rows": [...]}} (rows ordered by scheme, step, T)."""
    from .case import load_case
    case = load_case(case_path)
    if case.problem is None:
        raise DeclarationError(f"{case.name} declares no transition problem", "add problem = TransitionProblem(...)")
    from .errors import UnsupportedError
    from .schemes import exact as exact_scheme
    reason = exact_scheme.supports(case.system)
    if reason:
        raise UnsupportedError(f"{case.name}: phverify study handles linear cases (constant J, R, quadratic H); "
                               f"{reason.replace('the exact (zero-order-hold) scheme needs', 'this case lacks')}",
                               "run phverify check --step H for a nonlinear case, one step at a time")
    step_list = parse_steps(steps)
    time_list = tuple(parse_times(times))
    units = [(str(case_path), s, label, time_list) for s in schemes for label, _ in step_list]
    if jobs and jobs > 1:
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            results = list(pool.map(run_unit, *zip(*units)))
    else:
        results = [run_unit(*u) for u in units]
    rows = [row for unit in results for row in unit]
    return {"study": {"case": case.name, "steps": [label for label, _ in step_list], "times": list(time_list),
                      "schemes": list(schemes), "rows": rows}}


def _fmt(v, digits=4) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _conclusion(scheme: str, rows: list) -> str:
    decided = {r["step"]: r["strict_dissipativity"] for r in rows}
    steps = list(dict.fromkeys(r["step"] for r in rows))
    holds = [s for s in steps if decided[s] in ("proved", "passed")]
    fails = [s for s in steps if decided[s] == "failed"]
    how = {"ddr": "exactly (rational Schur complement, Theorem 9)", "midpoint": "exactly (rational Schur complement)",
           "exact": "in floating point (the zero-order-hold matrices are not rational)"}[scheme]
    growth = []
    for s in steps:
        sums = [r["weighted_sum"] for r in rows if r["step"] == s and r["weighted_sum"] is not None]
        if len(sums) >= 2 and sums[0] > 0:
            growth.append((s, sums[-1] / sums[0]))
    grows = [s for s, g in growth if g > 1.5]
    steady = [s for s, g in growth if g <= 1.5]
    first_T, last_T = rows[0]["T"], rows[-1]["T"]
    parts = []
    if grows:
        parts.append(f"grow with T (by more than 1.5x from T = {first_T} to {last_T}) at h = {', '.join(grows)}")
    if steady:
        parts.append(f"stay bounded from T = {first_T} to {last_T} at h = {', '.join(steady)}")
    sums_text = "the time-weighted sums h·Σdist²(x_k, M_h) " + (" and ".join(parts) if parts else "were not measured")
    if holds and not fails:
        if scheme == "exact":
            return (f"**{scheme}**: strictly dissipative with storage H w.r.t. M_h at every step tried, decided {how}: "
                    f"numerical evidence with a stated tolerance, not a proof; {sums_text}.")
        return (f"**{scheme}**: strictly dissipative with storage H w.r.t. M_h at every step tried, decided {how}; "
                f"{sums_text}. This is exact strict dissipativity (Definition 2), the hypothesis of Theorem 15's sum "
                "turnpike.")
    if fails and not holds:
        tail = (" — where they stay bounded that is only evidence under the input bound (the optimiser does not "
                "use the cheat there), not strict dissipativity" if steady else "")
        return (f"**{scheme}**: not strictly dissipative with storage H w.r.t. M_h at any step tried (decided {how}; "
                "the minimising input cancels the dissipation off M_h — Proposition 4 when ran B ⊄ M_h — and the "
                "counterexample is homogeneous, so it scales into any input bound; a state bound is not considered); "
                f"{sums_text}{tail}.")
    return (f"**{scheme}**: strictly dissipative at h = {', '.join(holds) or '–'}, not at h = {', '.join(fails) or '–'}; "
            f"{sums_text}.")


def render_markdown(document: dict) -> str:
    study = document["study"]
    rows = study["rows"]
    lines = [f"# Step-size study: {study['case']}", "",
             "One row per (scheme, h, T), N = round(T/h). `Σ_h` = h·Σ_{k<N} dist²(x_k, M_h), `Σ_0` = the same for "
             "M_0 = ker R^{1/2}Q. `c`: best constant with d(x, u) ≥ c²·dist(x, M_h)² (storage H); `c/√h` per unit "
             "time. `angle`: largest principal angle between M_h and M_0 (degrees).", "",
             "| scheme | h | T | N | cost | Σ_h | Σ_0 | c | c/√h | strict diss. | angle | solver |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scheme']} | {r['step']} | {r['T']} | {r['N']} | {_fmt(r['cost'], 8)} | "
                     f"{_fmt(r['weighted_sum'])} | {_fmt(r['weighted_sum_M0'])} | {_fmt(r['c'])} | {_fmt(r['c_rate'])} | "
                     f"{r['strict_dissipativity']} | {_fmt(r['angle_to_M0_deg'], 3)} | {r['solver_status']} |")
    lines += ["", "## Manifolds", ""]
    seen = set()
    for r in rows:
        key = (r["scheme"], r["step"])
        if key in seen:
            continue
        seen.add(key)
        detail = r["strict_dissipativity_detail"]
        cex = detail.get("counterexample")
        extra = ""
        if cex:
            extra = f"; counterexample direction x = {cex['x']}, u = {cex['u']}"
            fit = r.get("counterexample_fits_up_to")
            if fit is not None and math.isfinite(fit):
                extra += (f" — its input fits the bound u_max only while max|x_i| <= {fit:.4g} (Proposition 4's "
                          "counterexample exists at every h, but a small h needs a large input per unit state)")
        lines.append(f"- {r['scheme']}, h = {r['step']}: M_h = {{{', '.join(r['manifold']) or 'R^n'}}}; "
                     f"{detail.get('evidence', '')}{extra}")
    lines += ["", "## Conclusions", ""]
    for scheme in study["schemes"]:
        own = [r for r in rows if r["scheme"] == scheme and r["strict_dissipativity"] != "skipped"]
        if own:
            lines += [_conclusion(scheme, own), ""]
    lines.append("Figures (sums against T, angle and c against h) are not drawn yet.")
    return "\n".join(lines) + "\n"
