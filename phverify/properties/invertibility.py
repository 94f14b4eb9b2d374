"""J_-(x) = I - (h/2) K(x) Q is invertible for every x (paper, Lemmas 3 and 6).

Constant J_-: det J_- is an exact non-zero rational. State-dependent J_-: det J_-(x)
is given in closed form; sympy is asked to show it positive, otherwise the sign
is stated from Lemma 3 (det J_-(x) >= 1 for Q > 0, since every eigenvalue of
I - (h/2)KQ has real part >= 1) and confirmed on samples.
"""
from __future__ import annotations

import numpy as np
import sympy as sp

from phverify.core.findings import Finding, Status
from phverify.properties.spec import PropertySpec, SchemeContext

NAME = "invertibility"
GROUP = "energy"
SAMPLES = 4000


def check(ctx: SchemeContext) -> Finding:
    model = ctx.model
    if model.implicit:
        return _implicit_step(ctx)
    det = model.det_J_minus
    formulas = [("\\det J_-(x)", sp.latex(det))]
    if not det.free_symbols:
        status = Status.PROVED if det != 0 else Status.FAILED
        return Finding(NAME, status, f"det J_- = {det} (exact rational arithmetic)",
                       {"det": str(det)}, formulas)
    positive = _sympy_positive(det)
    if positive:
        return Finding(NAME, Status.PROVED, "det J_-(x) > 0 for all real x (sympy, closed form shown)",
                       {"det": str(det)}, formulas)
    f = sp.lambdify([model.states], det, "numpy")
    points = ctx.region.sample(SAMPLES, ctx.rng(NAME, "samples"))
    with np.errstate(all="ignore"):
        values = np.broadcast_to(np.asarray(f(points.T), dtype=float), len(points))   # vectorised
    undefined = ~np.isfinite(values)
    if undefined.any():
        at = ", ".join(f"{v:.4g}" for v in points[np.argmax(undefined)])
        return Finding(NAME, Status.FAILED, f"det J_-(x) is undefined at x = ({at}) in the box "
                       f"{ctx.region.describe()}: "
                       "J(x) or R(x) is singular there", {"det": str(det)}, formulas)
    status = Status.PASSED if values.min() > 0 else Status.FAILED
    return Finding(NAME, status,
                   f"sympy could not sign det J_-(x); Lemma 3 gives det >= 1; min over {len(points)} samples of "
                   f"{ctx.region.describe()} is {values.min():.6g}", {"det": str(det), "sampled_min": values.min()},
                   formulas)


def _sympy_positive(expr: sp.Expr) -> bool:
    num, den = sp.fraction(sp.factor(expr))
    return bool(sp.expand(num).is_positive and sp.expand(den).is_positive) or bool(expr.is_positive)


NEWTON_TOLERANCE = 1e-9


def _implicit_step(ctx: SchemeContext) -> Finding:
    """Definition 5's implicit step r(x, a) = 0: Lemma 6 (J_-(x) invertible) covers quadratic H
    only; here Newton's method must solve it at every sample of V (numerical evidence)."""
    from phverify.numeric.implicit import ImplicitCompiledModel
    points = ctx.region.sample(SAMPLES // 4, ctx.rng(NAME, "samples"))
    compiled = ctx.compiled
    assert isinstance(compiled, ImplicitCompiledModel), "compile_model gives an implicit model its implicit twin"
    residuals = compiled.aut_residual(points)
    bad = ~(residuals <= NEWTON_TOLERANCE)
    details = {"samples": len(points), "max_residual": float(np.nanmax(residuals)) if np.isfinite(residuals).any()
               else None, "unsolved": int(bad.sum())}
    if bad.any():
        at = points[int(np.argmax(bad))].tolist()
        return Finding(NAME, Status.INCONCLUSIVE, f"Newton's method did not solve the implicit DDR step at "
                       f"{int(bad.sum())} of {len(points)} samples of {ctx.region.describe()} (e.g. x = {at}); "
                       "Lemma 6 covers quadratic H only", details)
    return Finding(NAME, Status.PASSED, f"the implicit step x^aut = x + h(J - R)(x) grad_bar H|_x^(x^aut) was solved "
                   f"by Newton's method at all {len(points)} samples of {ctx.region.describe()} (residual <= "
                   f"{details['max_residual']:.2g}); Lemma 6 covers quadratic H only, so this is numerical evidence",
                   details)


SPEC = PropertySpec(NAME, GROUP, {None: "Lemmas 3 and 6 (J_- invertible)"},
                    check, requires=())
