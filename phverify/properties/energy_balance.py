"""Discrete energy balance of a scheme (paper, eqs. energy_balance_linear_DTpH and
DT-pH_energybal):

    r(x, u) := H(f(x, u)) - H(x) - (l(x, u) - d(x, u)) == 0   for all x, u,

with l the stage cost (supplied energy) and d the dissipated energy of the model.

* Constant J, R: r is a quadratic form z^T W_r z in z = (x, u); the identity holds
  iff the symmetric coefficient matrix W_r is zero, decided in exact rational
  arithmetic -> ``proved``.
* State-dependent: r is a rational function; its numerator is expanded and must
  vanish identically -> ``proved``. When the numerator is beyond a size budget,
  r is evaluated in exact rational arithmetic at random rational points instead
  -> ``passed`` (sampled, exact at each point; never called a proof).
"""
from __future__ import annotations

import random
from typing import Any

import numpy as np
import sympy as sp
from sympy.polys.domains import QQ

from phverify.core.findings import Finding, Status
from phverify.core.qq import linear_forms, mul_qq, qq, quadratic_form
from phverify.properties.spec import PropertySpec, SchemeContext

NAME = "energy_balance"
GROUP = "energy"
SYMBOLIC_BUDGET = 20000   # count_ops of the residual's numerator beyond which we sample
EXACT_SAMPLES = 24


def check(ctx: SchemeContext) -> Finding:
    model = ctx.model
    formula = [("H(x_{k+1}) - H(x_k) - l(x_k,u_k) + d(x_k,u_k)", "0")]
    if model.linear is not None:
        return _linear(model, formula)
    if model.implicit:
        return _implicit(ctx, formula)
    return _nonlinear(model, formula, ctx.int_seed(NAME, "exact points"))


def quadratic_residual_matrix(model) -> sp.Matrix:
    """Symmetric W_r with r(x, u) = z^T W_r z, z = (x, u), from the exact maps (QQ arithmetic)."""
    L, m = model.linear, model.m
    Q = model.system.Q
    step = sp.Matrix.hstack(L.A, L.Bd)                        # x+ = [A Bd] z
    old = sp.diag(Q, sp.zeros(m, m)) if m else Q
    half = QQ(1, 2)
    W = qq(L.W)
    Wr = qq(mul_qq(step.T, Q, step)) * half - qq(old) * half - qq(model.stage_cost_matrix()) \
        + (W + W.transpose()) * half
    return Wr.to_Matrix()


def step_residual_matrix(model) -> sp.Matrix:
    """Symmetric W_r with r = v^T W_r v in the step coordinates v = (w, u) of
    :class:`~phverify.core.discrete.StepCoordinates` (x = X v, x+ = Xn v, y = Y v, d = v^T D v):
    (1/2) Xn^T Q Xn - (1/2) X^T Q X - sym(h E_u^T Y) + D, E_u = [0 I], a product of sparse matrices
    over QQ. Since (x, u) -> v is a bijection, r vanishes identically iff W_r = 0."""
    L, n, m = model.linear, model.n, model.m
    C = L.step
    Q, X, Xn = (qq(M).to_sparse() for M in (model.system.Q, C.X, C.Xn))
    Y = qq(C.Y).to_sparse()
    half = QQ(1, 2)
    supply = (qq(sp.Matrix.vstack(sp.zeros(n, m), sp.eye(m))).to_sparse() * Y) * QQ.from_sympy(model.step)
    D = qq(C.D).to_sparse()
    Wr = (Xn.transpose() * Q * Xn - X.transpose() * Q * X) * half - (supply + supply.transpose()) * half + \
        (D + D.transpose()) * half
    return Wr.to_Matrix()


def _coefficients(expr, z, degree: int) -> dict | None:
    """{monomial exponent tuple: coefficient} of a polynomial in z read off its terms, or None
    when a term is not a rational times a monomial of the given degree (then use Poly)."""
    expr = sp.sympify(expr)
    if expr == 0:
        return {}
    index = {s: i for i, s in enumerate(z)}
    out: dict = {}
    for term, coeff in expr.as_coefficients_dict().items():
        if not coeff.is_Rational:
            return None
        exps = [0] * len(z)
        for factor in sp.Mul.make_args(term):
            base, e = factor.as_base_exp()
            if base not in index or not e.is_Integer or e <= 0:
                return None
            exps[index[base]] += int(e)
        if sum(exps) != degree:
            return None
        key = tuple(exps)
        out[key] = out.get(key, 0) + coeff
    return {k: v for k, v in out.items() if v != 0}


def _linear_mismatch(exprs, M: sp.Matrix, z) -> bool | None:
    """True when some expression differs from the row of M (as linear forms in z), False when
    all agree, None when the expressions are not in expanded form (caller falls back)."""
    for i, e in enumerate(exprs):
        coeffs = _coefficients(e, z, 1)
        if coeffs is None:
            return None
        expected = {tuple(int(j == k) for k in range(len(z))): M[i, j] for j in range(M.cols) if M[i, j] != 0}
        if coeffs != expected:
            return True
    return False


def _quadratic_mismatch(expr, W: sp.Matrix, z) -> bool | None:
    coeffs = _coefficients(expr, z, 2)
    if coeffs is None:
        return None
    expected: dict[tuple[int, ...], Any] = {}
    for i in range(W.rows):
        for j in range(W.cols):
            if W[i, j] != 0:
                exponents = [0] * len(z)
                exponents[i] += 1
                exponents[j] += 1
                key = tuple(exponents)
                expected[key] = expected.get(key, 0) + W[i, j]
    return coeffs != {k: v for k, v in expected.items() if v != 0}


def maps_mismatch(model) -> str | None:
    """Which symbolic map of a linear model differs from its exact matrices (or None).

    The proof runs on the matrices; this ties it to the expressions the report shows: the
    coefficients of each expression are read off its terms and compared exactly with the matrix
    entries (sympy's Poly when not in expanded form). Needed only for a model whose maps were not
    made from its matrices (``maps_from_matrices``: a scheme of one's own); the numerics of a
    linear model are compiled from the matrices."""
    L = model.linear
    z = list(model.states) + list(model.inputs)
    checks = {
        "next_state": lambda: _linear_mismatch(model.next_state, sp.Matrix.hstack(L.A, L.Bd), z),
        "output": lambda: _linear_mismatch(model.output, sp.Matrix.hstack(L.Cy, L.Dy), z),
        "dissipation": lambda: _quadratic_mismatch(model.dissipation, L.W, z),
    }
    for name, fast in checks.items():
        verdict = fast()
        if verdict is None:
            verdict = _poly_mismatch(model, name, z)
        if verdict:
            return name
    return None


def _poly_mismatch(model, name, z) -> bool:
    L = model.linear
    expected = {
        "next_state": linear_forms(sp.Matrix.hstack(L.A, L.Bd), z),
        "output": linear_forms(sp.Matrix.hstack(L.Cy, L.Dy), z),
        "dissipation": sp.Matrix([quadratic_form(L.W, z)]),
    }[name]
    actual = {"next_state": model.next_state, "output": model.output, "dissipation": sp.Matrix([model.dissipation])}
    return any(not sp.Poly(a - e, *z).is_zero for a, e in zip(actual[name], expected))


def _linear(model, formula) -> Finding:
    mismatch = None if model.maps_from_matrices else maps_mismatch(model)   # else equal by construction
    if mismatch:
        return Finding(NAME, Status.FAILED, f"the model's symbolic {mismatch} differs from its exact matrices, so the "
                       "balance cannot be proved for the maps shown", {"method": "exact quadratic form"}, formula)
    if model.rounded:
        return _rounded(model, quadratic_residual_matrix(model), formula)
    step = model.linear.step if model.linear.step_agrees else None    # else: the dense matrices
    Wr = step_residual_matrix(model) if step is not None else quadratic_residual_matrix(model)
    if any(qq(Wr).to_sdm().values()):       # a non-zero entry (the sparse rows hold only those)
        z, value = _nonzero_point(Wr)
        if step is not None:          # back from v = (w, u) to (x, u) = (X v, u): the same residual
            z = list(step.X * sp.Matrix(z)) + z[model.n:]
        where = {"x": [str(v) for v in z[:model.n]], "u": [str(v) for v in z[model.n:]], "residual": str(value)}
        return Finding(NAME, Status.FAILED,
                       f"the residual is the quadratic form z^T W z with W != 0 (exact arithmetic): at x = "
                       f"{where['x']}, u = {where['u']} it is {value}",
                       {"method": "exact quadratic form", "counterexample": where}, formula,
                       expected_by=model.known_failures.get(NAME))
    size = Wr.rows
    how = ("made from these maps" if model.linear.dense_from_step else "shown to be these maps exactly")
    variables = (f"v = (w, u), {step.variable}, x = X v (the step's sparse coordinates, a bijection of (x, u); "
                 f"the model's dense matrices are {how})" if step is not None else "z = (x, u)")
    return Finding(NAME, Status.PROVED,
                   f"residual = z^T W z with W the {size}x{size} zero matrix (exact rational arithmetic on the "
                   f"coefficient matrices of the quadratic forms in {variables})",
                   {"method": "exact quadratic form"}, formula)


def _nonzero_point(Wr: sp.Matrix) -> tuple[list, sp.Rational]:
    """A point z with z^T Wr z != 0 and that value, for a non-zero symmetric Wr: a unit vector where
    the diagonal is non-zero, else e_i + e_j for a non-zero entry (then z^T Wr z = 2 Wr[i, j])."""
    size = Wr.rows
    for i in range(size):
        if Wr[i, i] != 0:
            z = [sp.Integer(int(k == i)) for k in range(size)]
            return z, Wr[i, i]
    i, j = next((i, j) for i in range(size) for j in range(size) if Wr[i, j] != 0)
    z = [sp.Integer(int(k in (i, j))) for k in range(size)]
    return z, 2 * Wr[i, j]


def residual(model) -> sp.Expr:
    x_next = model.next_state
    return model.hamiltonian(x_next) - model.hamiltonian() - model.stage_cost + model.dissipation


def _nonlinear(model, formula, seed) -> Finding:
    r = sp.together(residual(model))
    numerator, _ = sp.fraction(r)
    if sp.count_ops(numerator) <= SYMBOLIC_BUDGET:
        expanded = sp.expand(numerator)
        if expanded == 0:
            return Finding(NAME, Status.PROVED,
                           "the residual's numerator expands to 0 identically in (x, u) (sympy)",
                           {"method": "symbolic"}, formula)
        point = _exact_nonzero_point(model, r, seed)
        return Finding(NAME, Status.FAILED, f"the residual does not vanish; at {point['at']} it is {point['value']}",
                       {"method": "symbolic", "counterexample": point}, formula)
    return _sampled_exact(model, r, formula, seed)


def _random_point(model, rng) -> dict:
    return {s: sp.Rational(rng.randint(-40, 40), rng.randint(1, 9)) for s in list(model.states) + list(model.inputs)}


def _exact_nonzero_point(model, r, seed):
    rng = random.Random(seed)
    for _ in range(50):
        point = _random_point(model, rng)
        value = sp.nsimplify(r.xreplace(point))
        if value != 0:
            return {"at": {str(k): str(v) for k, v in point.items()}, "value": str(value)}
    return {"at": None, "value": "nonzero expression"}


def _sampled_exact(model, r, formula, seed) -> Finding:
    rng = random.Random(seed)
    for _ in range(EXACT_SAMPLES):
        point = _random_point(model, rng)
        value = sp.simplify(r.xreplace(point))
        if value != 0:
            return Finding(NAME, Status.FAILED, f"the residual is {value} at {point}",
                           {"method": "exact rational sampling"}, formula)
    return Finding(NAME, Status.PASSED,
                   f"symbolic expansion skipped (numerator beyond {SYMBOLIC_BUDGET} operations); the residual "
                   f"is exactly 0 at {EXACT_SAMPLES} random rational points (exact arithmetic, sampled)",
                   {"method": "exact rational sampling", "samples": EXACT_SAMPLES}, formula)


IMPLICIT_SAMPLES = 2000


def _implicit(ctx, formula) -> Finding:
    """Definition 5's energy balance (eq. DT-pH_energybal) for any H: with g = grad_bar H|_x^a,

        H(a + hBu) - H(x) - l + d - r(x, a)^T g == 0   identically in (x, a, u),

    which is the discrete-gradient property twice plus the skew-symmetry of J, and gives the
    balance wherever r = 0. Shown symbolically (sympy); otherwise evaluated numerically at
    Newton solutions near and far from the diagonal -> passed."""
    model = ctx.model
    system = model.system
    g = model.gradient.symbolic(list(system.states), list(model.aut))
    identity = (system.hamiltonian(model.next_state) - system.hamiltonian() - model.stage_cost + model.dissipation
                - (model.residual.T * g)[0, 0])
    formulas = formula + [("H(a + hBu) - H(x) - l + d - r(x, a)^\\top \\bar\\nabla H|_x^a", "0")]
    try:
        proved = sp.cancel(sp.together(sp.expand(identity))) == 0
    except (TypeError, ValueError, RecursionError):
        proved = False
    if proved:
        return Finding(NAME, Status.PROVED, "H(x_{k+1}) - H(x_k) - l + d = r(x, a)^T grad_bar H|_x^a holds identically "
                       "in (x, a, u) (sympy), so the energy balance holds at every solution a = x^aut of the implicit "
                       f"step ({model.gradient.kind} discrete gradient)", {"method": "symbolic identity"}, formulas)
    return _implicit_sampled(ctx, formulas)


def _implicit_sampled(ctx, formulas) -> Finding:
    import numpy as np

    from phverify.numeric.compile import batch
    f = ctx.compiled
    rng = ctx.rng(NAME, "samples")
    X = ctx.region.sample(IMPLICIT_SAMPLES, rng)
    U = np.vstack([rng.uniform(-1, 1, (len(X) // 2, ctx.model.m)),
                   rng.uniform(-1e-9, 1e-9, (len(X) - len(X) // 2, ctx.model.m))])   # near the diagonal too
    Xn = batch(f.step, X, U)
    r = ((batch(f.H, Xn) - batch(f.H, X)).ravel() - batch(f.stage_cost, X, U).ravel()
         + batch(f.dissipation, X, U).ravel())
    worst = float(np.nanmax(np.abs(r))) if np.isfinite(r).all() else float("nan")
    details = {"method": "numerical", "samples": len(X), "max_residual": worst}
    if np.isfinite(worst) and worst <= 1e-9:
        return Finding(NAME, Status.PASSED, f"sympy could not simplify the identity; |H(x+) - H(x) - l + d| <= "
                       f"{worst:.2g} at {len(X)} Newton solutions of the step in V x U (half with |u| <= 1e-9)",
                       details, formulas)
    return Finding(NAME, Status.INCONCLUSIVE, f"the energy balance misses by up to {worst:.3g} at samples",
                   details, formulas)


SPEC = PropertySpec(NAME, GROUP, {"midpoint": "energy balance of the implicit midpoint rule (Section 3)",
             "ddr": "Definition 5 and Proposition 7 (DDR energy balance)",
             None: "discrete energy balance"},
                    check, requires=())


ROUNDING_TOLERANCE = 1e-11    # rounded models: |W_r| relative to the largest term of the balance


def _rounded(model, Wr: sp.Matrix, formula) -> Finding:
    """A model of float roundings (model.rounded): the residual's coefficients are compared with the
    size of the balance's terms. Within ROUNDING_TOLERANCE it is ``passed`` (the identity the scheme
    states holds up to rounding, not proved from rounded values); far beyond it, ``failed`` at the
    coefficient's basis point (reproducible: the same exact rationals give the same residual)."""
    L, n, m = model.linear, model.n, model.m
    size = {name: float(np.abs(np.array(M, dtype=float)).max(initial=0.0))
            for name, M in (("step", sp.Matrix.hstack(L.A, L.Bd)), ("W", L.W), ("S", model.stage_cost_matrix()),
                            ("Q", model.system.Q))}
    # the largest term the balance cancels: [A Bd]^T Q [A Bd] / 2, H(x), l or d
    scale = max(1.0, size["step"] ** 2 * size["Q"], size["Q"], size["S"], size["W"])
    R = np.abs(np.array(Wr, dtype=float))
    worst = float(R.max(initial=0.0))
    details = {"method": "float64 coefficient residual (rounded model)", "max_residual": worst,
               "relative_to": scale, "tolerance": ROUNDING_TOLERANCE}
    if worst <= ROUNDING_TOLERANCE * scale:
        return Finding(NAME, Status.PASSED,
                       f"residual = z^T W_r z with max |W_r| = {worst:.2g} <= {ROUNDING_TOLERANCE:g} x {scale:.3g} "
                       f"(float64 tolerance, rule: rounded-coefficients); the matrices are roundings "
                       f"({model.rounded})", details, formula)
    i, j = np.unravel_index(int(np.argmax(R)), R.shape)
    z = sp.zeros(n + m, 1)
    z[i] = 1
    z[j] += 1
    value = (z.T * Wr * z)[0, 0]
    where = {"x": [str(v) for v in z[:n]], "u": [str(v) for v in z[n:]], "residual": str(value)}
    return Finding(NAME, Status.FAILED, f"the residual's coefficient W_r[{i},{j}] = {float(Wr[i, j]):.3g} is far above "
                   f"rounding; at x = {where['x']}, u = {where['u']} the residual is {float(value):.3g}",
                   {**details, "counterexample": where}, formula, expected_by=model.known_failures.get(NAME))
