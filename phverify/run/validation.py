"""Structural validation of a pH system, symbolic first (docs/design.md, "Purpose and pipeline").

Each check either raises :class:`StructureError` with the offending entry and the
fix, or returns a :class:`Finding` that says how the property was established:
exactly (``proved``) or on samples of a stated box (``passed``).
"""
from __future__ import annotations

import numpy as np
import sympy as sp
from sympy.polys.domains import QQ

from phverify.core.errors import DeclarationError, StructureError
from phverify.core.findings import Finding, Status
from phverify.core.model import PHSystem
from phverify.core.qq import first_nonpositive_leading_minor, is_rational_matrix, ldl_psd, qq
from phverify.core.region import Box

PSD_SAMPLES = 2000      # state samples for a PSD check sympy cannot decide
PSD_TOLERANCE = 1e-12   # smallest eigenvalue accepted as >= 0 on samples (relative)


def validate(system: PHSystem, region: Box, seed: int = 0) -> list[Finding]:
    """All structure checks of docs/design.md, "Purpose and pipeline", in order; raises on the first violation."""
    check_free_symbols(system)
    findings = [check_constant(system.B, "B", "the paper's setting has a constant input matrix B"),
                check_skew(system.J), check_symmetric(system.R, "R")]
    if system.Q is not None:
        findings = [check_constant(system.Q, "Q", "phverify needs a constant Q, i.e. H = 1/2 x^T Q x")] + findings
        findings += [check_symmetric(system.Q, "Q"), check_positive_definite(system.Q)]
    else:
        findings.append(check_hamiltonian(system))
    findings.append(check_psd(system.R, system.states, region, seed))
    if system.R_sqrt is not None:
        findings.append(check_factor(system.R_sqrt, system.R))
    return findings


def check_hamiltonian(system: PHSystem) -> Finding:
    """A general H must be smooth of the form the discrete gradients handle: a polynomial
    plus terms g(l(x)) (raises UnsupportedError otherwise)."""
    from phverify.core.hamiltonian import NON_SMOOTH, split_hamiltonian
    if any(system.H.has(f) for f in NON_SMOOTH):
        raise StructureError(f"H = {system.H} contains a non-smooth function", "give a smooth Hamiltonian")
    polynomial, terms = split_hamiltonian(system.H, system.states)
    return Finding("H_smooth", Status.PROVED, f"H = {system.H} is a polynomial plus {len(terms)} smooth term(s) "
                   "g(l(x)) of linear forms: its discrete gradients exist in closed form (Definition 5)")


def check_free_symbols(system: PHSystem) -> None:
    allowed = set(system.states)
    extra = sorted(s.name for s in system.H.free_symbols - allowed)
    if extra:
        raise DeclarationError(f"H = {system.H} contains the symbol {extra[0]}, which is neither a state nor a param",
                               f"add {extra[0]} to states or give its value with params={{{extra[0]}: value}}")
    for name in ("J", "R", "Q", "B", "R_sqrt"):
        M = getattr(system, name)
        if M is None or is_rational_matrix(M):
            continue
        for (i, j), entry in np.ndenumerate(np.array(M, dtype=object)):
            extra = sorted(s.name for s in sp.sympify(entry).free_symbols - allowed)
            if extra:
                raise DeclarationError(
                    f"{name}[{i},{j}] = {entry} contains the symbol {extra[0]}, which is neither a state nor a param",
                    f"add {extra[0]} to states or give its value with params={{{extra[0]}: value}}")


def check_constant(M: sp.Matrix, name: str, why: str) -> Finding:
    for (i, j), entry in ([] if is_rational_matrix(M) else np.ndenumerate(np.array(M, dtype=object))):
        if sp.sympify(entry).free_symbols:
            raise StructureError(f"{name} depends on the state: {name}[{i},{j}] = {entry}", why)
    return Finding(f"{name}_constant", Status.PROVED, f"{name} has no state-dependent entries")


def _nonzero_entry(S: sp.Matrix):
    """First (i, j, value) with j >= i of S that does not simplify to zero, or None (a rational S is
    read off its sparse QQ representation)."""
    if is_rational_matrix(S):
        rows = qq(S).to_sdm()
        first = min(((i, j) for i, row in rows.items() for j in row if j >= i), default=None)
        return None if first is None else (*first, QQ.to_sympy(rows[first[0]][first[1]]))
    for i in range(S.rows):
        for j in range(i, S.cols):
            value = S[i, j]
            if value != 0 and sp.simplify(value) != 0:
                return i, j, sp.simplify(value)
    return None


def check_skew(J: sp.Matrix) -> Finding:
    bad = _nonzero_entry(J + J.T)
    if bad:
        i, j, v = bad
        if i == j:
            raise StructureError(f"J is not skew-symmetric: J[{i},{i}] = {sp.simplify(J[i, i])}, expected 0 "
                                 "(the diagonal of a skew-symmetric matrix is zero)",
                                 f"set J[{i},{i}] = 0 (dissipation belongs in R)")
        raise StructureError(f"J is not skew-symmetric: J[{i},{j}] + J[{j},{i}] = {v}, expected 0",
                             f"make J[{j},{i}] = -J[{i},{j}] (and the diagonal zero)")
    return Finding("J_skew", Status.PROVED, "J + J^T simplifies to the zero matrix")


def check_symmetric(M: sp.Matrix, name: str) -> Finding:
    bad = _nonzero_entry(M - M.T)
    if bad:
        i, j, v = bad
        raise StructureError(f"{name} is not symmetric: {name}[{i},{j}] - {name}[{j},{i}] = {v}, expected 0",
                             f"make {name}[{j},{i}] equal to {name}[{i},{j}]")
    return Finding(f"{name}_symmetric", Status.PROVED, f"{name} - {name}^T simplifies to the zero matrix")


def check_positive_definite(Q: sp.Matrix) -> Finding:
    """Q > 0 decided exactly: one LDL^T elimination over QQ with symmetric pivoting
    (n positive pivots); symbolic Q (no state dependence, but e.g. radicals) by
    Sylvester's criterion with sympy."""
    if is_rational_matrix(Q):
        result = ldl_psd(Q)
        if not result.positive_definite:
            failing = first_nonpositive_leading_minor(Q)   # Sylvester's criterion names the failing minor
            assert failing is not None, "Q is not positive definite, so a leading minor is <= 0"
            k, minor = failing
            what = "Q is singular" if minor == 0 else "Q is indefinite or negative"
            detail = (f"; v = {list(result.witness)} gives v^T Q v = {result.value}"
                      if result.witness is not None else "")
            raise StructureError(f"Q is not positive definite: leading principal minor {k} = {minor} ({what}{detail})",
                                 "give a symmetric positive definite Q (H must be a positive definite quadratic form)")
        return Finding("Q_positive_definite", Status.PROVED,
                       f"exact LDL^T elimination of Q (symmetric pivoting over QQ) has {Q.rows} positive pivots")
    for k in range(1, Q.rows + 1):
        minor = sp.simplify(Q[:k, :k].det())
        if not minor.is_positive:
            what = "Q is singular" if minor == 0 else "Q is indefinite or negative"
            raise StructureError(f"Q is not positive definite: leading principal minor {k} = {minor} ({what})",
                                 "give a symmetric positive definite Q (H must be a positive definite quadratic form)")
    return Finding("Q_positive_definite", Status.PROVED,
                   f"all {Q.rows} leading principal minors are positive (sympy)")


def check_psd(R: sp.Matrix, states, region: Box, seed: int) -> Finding:
    """R(x) >= 0: exactly for rational R, symbolically where sympy can, else on samples."""
    if is_rational_matrix(R):
        result = ldl_psd(R)
        if not result.psd:
            assert result.witness is not None, "ldl_psd gives a witness when the matrix is not psd"
            raise StructureError(f"R is not positive semidefinite: v = {list(result.witness)} gives v^T R v = "
                                 f"{result.value} < 0 (exact LDL^T elimination)",
                                 "give a symmetric positive semidefinite R (it models dissipation)")
        return Finding("R_positive_semidefinite", Status.PROVED,
                       f"exact LDL^T elimination of R (symmetric pivoting over QQ): {result.rank} positive pivots "
                       "and a zero remaining block, so R >= 0")
    if symbolic_psd(R):
        return Finding("R_positive_semidefinite", Status.PROVED,
                       "every principal minor of R(x) is non-negative for all real x (sympy)")
    return sampled_psd(R, states, region, seed)


def symbolic_psd(R: sp.Matrix) -> bool:
    """True if sympy shows R(x) >= 0 for every real x: diagonal entries of a diagonal R,
    or (small n) all principal minors, known non-negative."""
    n = R.rows
    if R.is_diagonal():
        return all(sp.factor(R[i, i]).is_nonnegative for i in range(n))
    if n > 4:
        return False
    from itertools import combinations
    for k in range(1, n + 1):
        for idx in combinations(range(n), k):
            minor = sp.factor(sp.simplify(R.extract(list(idx), list(idx)).det()))
            if not minor.is_nonnegative:
                return False
    return True


def sampled_psd(R: sp.Matrix, states, region: Box, seed: int) -> Finding:
    f = sp.lambdify([states], R, "numpy")
    rng = np.random.default_rng(seed)
    points = region.sample(PSD_SAMPLES, rng)
    worst, worst_point = np.inf, None
    for p in points:
        with np.errstate(all="ignore"):
            matrix = np.array(f(p), dtype=complex)
        if not np.all(np.isfinite(matrix)) or np.any(np.abs(matrix.imag) > 1e-12 * max(1.0, np.abs(matrix).max())):
            point = ", ".join(f"{v:.4g}" for v in p)
            i, j = np.argwhere(~np.isfinite(matrix) | (np.abs(matrix.imag) > 0))[0]
            raise StructureError(f"R(x) is undefined or not real at x = ({point}): R[{i},{j}] = {R[i, j]}",
                                 "give an R(x) that is finite and real on the whole state space")
        values = np.linalg.eigvalsh(matrix.real)
        scale = max(1.0, np.abs(values).max())
        if values[0] / scale < worst:
            worst, worst_point = values[0] / scale, p
    if worst < -PSD_TOLERANCE:
        assert worst_point is not None   # worst started at inf, so some sample set it
        point = ", ".join(f"{v:.4g}" for v in worst_point)
        raise StructureError(f"R(x) is not positive semidefinite at x = ({point}): smallest eigenvalue {worst:.3g}",
                             "give an R(x) that is positive semidefinite for every state")
    return Finding("R_positive_semidefinite", Status.PASSED,
                   f"sympy could not decide R(x) >= 0; smallest eigenvalue >= {-PSD_TOLERANCE:g} (relative) "
                   f"on {len(points)} samples of the box {region.describe()}",
                   {"samples": len(points), "region": region.to_json()})


def check_factor(G: sp.Matrix, R: sp.Matrix) -> Finding:
    bad = _nonzero_entry(G.T * G - R)
    if bad:
        i, j, v = bad
        raise StructureError(f"R_sqrt is not a factor of R: (R_sqrt^T R_sqrt - R)[{i},{j}] = {v}, expected 0",
                             "give R_sqrt = G with G^T G = R, or leave R_sqrt out")
    return Finding("R_sqrt_factor", Status.PROVED, "R_sqrt^T R_sqrt - R simplifies to the zero matrix")
