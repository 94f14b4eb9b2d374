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

import sympy as sp

from ..exact import linear_forms, qq, quadratic_form
from ..findings import Finding, Status
from .base import SchemeContext

NAME = "energy_balance"
GROUP = "energy"
SYMBOLIC_BUDGET = 20000   # count_ops of the residual's numerator beyond which we sample
EXACT_SAMPLES = 24


def check(ctx: SchemeContext) -> Finding:
    model = ctx.model
    formula = [("H(x_{k+1}) - H(x_k) - l(x_k,u_k) + d(x_k,u_k)", "0")]
    if model.linear is not None:
        return _linear(model, formula)
    return _nonlinear(model, formula, ctx.seed)


def quadratic_residual_matrix(model) -> sp.Matrix:
    """Symmetric W_r with r(x, u) = z^T W_r z, z = (x, u), from the exact maps."""
    L, m = model.linear, model.m
    Q = model.system.Q
    step = sp.Matrix.hstack(L.A, L.Bd)                        # x+ = [A Bd] z
    old = sp.diag(Q, sp.zeros(m, m)) if m else Q
    Wr = (qq(step.T) * qq(Q) * qq(step)).to_Matrix() / 2 - old / 2 - model.stage_cost_matrix() + (L.W + L.W.T) / 2
    return Wr


def maps_mismatch(model) -> str | None:
    """Which symbolic map of a linear model differs from its exact matrices (or None).

    The proof runs on the matrices; this ties it to the expressions the report shows
    and the numerics compile."""
    L = model.linear
    z = list(model.states) + list(model.inputs)
    expected = {
        "next_state": linear_forms(sp.Matrix.hstack(L.A, L.Bd), z),
        "output": linear_forms(sp.Matrix.hstack(L.Cy, L.Dy), z),
        "dissipation": sp.Matrix([quadratic_form(L.W, z)]),
    }
    actual = {"next_state": model.next_state, "output": model.output, "dissipation": sp.Matrix([model.dissipation])}
    for name, value in expected.items():
        if any(not sp.Poly(a - e, *z).is_zero for a, e in zip(actual[name], value)):
            return name
    return None


def _linear(model, formula) -> Finding:
    mismatch = maps_mismatch(model)
    if mismatch:
        return Finding(NAME, Status.FAILED, f"the model's symbolic {mismatch} differs from its exact matrices, so the "
                       "balance cannot be proved for the maps shown", {"method": "exact quadratic form"}, formula)
    Wr = quadratic_residual_matrix(model)
    nonzero = [(i, j) for i in range(Wr.rows) for j in range(Wr.cols) if Wr[i, j] != 0]
    if nonzero:
        i, j = nonzero[0]
        return Finding(NAME, Status.FAILED,
                       f"the residual is the quadratic form z^T W z with W[{i},{j}] = {Wr[i, j]} != 0 "
                       f"(exact arithmetic); e.g. z = e_{i} + e_{j}",
                       {"method": "exact quadratic form", "counterexample": _unit_counterexample(model, i, j)},
                       formula)
    size = Wr.rows
    return Finding(NAME, Status.PROVED,
                   f"residual = z^T W z with W the {size}x{size} zero matrix (exact rational arithmetic on the "
                   "coefficient matrices of the quadratic forms in z = (x, u))",
                   {"method": "exact quadratic form"}, formula)


def _unit_counterexample(model, i, j) -> dict:
    z = [0] * (model.n + model.m)
    z[i] += 1
    z[j] += 1
    return {"x": z[:model.n], "u": z[model.n:]}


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
