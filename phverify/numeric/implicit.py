"""Numeric twins of an implicit model (the DDR of Definition 5 for a general H).

The autonomous step a = x^aut(x) solves r(x, a) = a - x - h (J(x) - R(x)) grad_bar H|_x^a = 0;
sampling and simulation solve it with CasADi's Newton rootfinder (started at a = x), while
the DT-OCP keeps a as decision variables with r = 0 as equality constraints (see
:mod:`phverify.ocp.transcription`). The discrete gradients are evaluated in their CasADi form, which is
finite on the diagonal a = x. The interface matches :class:`phverify.numeric.compile.CompiledModel`:
step(x, u), stage_cost(x, u), dissipation(x, u), F(x), H(x), plus residual(x, a),
next_from_aut(a, u) and stage_from_aut(a, u) for the OCP.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import cast

import casadi as ca
import numpy as np
import sympy as sp

from phverify.core.discrete import DiscreteModel
from phverify.numeric.compile import CompiledModel, NumericModel, to_casadi
from phverify.numeric.gradients import casadi_gradient
from phverify.schemes.gradients import DiscreteGradient

NEWTON_OPTIONS = {"abstol": 1e-13, "max_iter": 100, "error_on_fail": False}


def _matrix(M: sp.Matrix, states, x) -> ca.SX:
    if M.rows == 0:
        return ca.SX(0, M.cols)
    entries = to_casadi(list(M), list(states), [x[i] for i in range(len(states))])
    return ca.reshape(entries, M.cols, M.rows).T


def implicit_expressions(model: DiscreteModel, x, a, u) -> dict:
    """The implicit DDR's pieces as CasADi expressions in x, a (= x^aut) and u."""
    system, h = model.system, float(model.step)
    grad = cast(DiscreteGradient, model.gradient)   # an implicit model's gradient (typed object in core, a layer below)
    K = _matrix(system.J - system.R, system.states, x)
    R = _matrix(system.R, system.states, x)
    B = ca.DM(np.array(system.B, dtype=float))
    g_aut = casadi_gradient(grad)(x, a)
    x_next = a + h * ca.mtimes(B, u)
    out = {"residual": a - x - h * ca.mtimes(K, g_aut), "next": x_next,
           "stage": h * ca.dot(u, ca.mtimes(B.T, casadi_gradient(grad)(a, x_next))),
           "diss": h * ca.mtimes([g_aut.T, R, g_aut]),
           "H": to_casadi([system.H], list(system.states), [x[i] for i in range(system.n)])}
    G = model.factor.G if model.factor is not None else None
    out["F"] = ca.mtimes(_matrix(G, system.states, x), g_aut) if G is not None else ca.SX(0, 1)
    return out


@dataclass(frozen=True)
class ImplicitCompiledModel:
    model: DiscreteModel

    @cached_property
    def _symbols(self):
        m = self.model
        return ca.SX.sym("x", m.n), ca.SX.sym("a", m.n), ca.SX.sym("u", m.m)

    @cached_property
    def _expressions(self) -> dict:
        return implicit_expressions(self.model, *self._symbols)

    @cached_property
    def residual(self) -> ca.Function:
        x, a, _ = self._symbols
        return ca.Function("residual", [x, a], [self._expressions["residual"]])

    @cached_property
    def aut(self) -> ca.Function:
        """x -> a = x^aut(x) by Newton's method from a = x."""
        x, a, _ = self._symbols
        newton = ca.rootfinder("aut_newton", "newton", ca.Function("r", [a, x], [self._expressions["residual"]]),
                               NEWTON_OPTIONS)
        return ca.Function("aut", [x], [newton(x, x)])

    def _of_x(self, name: str, key: str, with_u: bool = True) -> ca.Function:
        """A Function of (x[, u]) with a = x^aut(x) substituted through the rootfinder."""
        x, a, u = self._symbols
        inner = ca.Function(f"{name}_xa", [x, a, u], [self._expressions[key]])
        X, U = ca.MX.sym("x", self.model.n), ca.MX.sym("u", self.model.m)
        value = inner(X, self.aut(X), U if with_u else ca.MX.zeros(self.model.m))
        return ca.Function(name, [X, U] if with_u else [X], [value])

    @cached_property
    def step(self) -> ca.Function:
        return self._of_x("step", "next")

    @cached_property
    def stage_cost(self) -> ca.Function:
        return self._of_x("stage_cost", "stage")

    @cached_property
    def dissipation(self) -> ca.Function:
        return self._of_x("dissipation", "diss")

    @cached_property
    def F(self) -> ca.Function:
        return self._of_x("F", "F", with_u=False)

    @cached_property
    def H(self) -> ca.Function:
        x, _, _ = self._symbols
        return ca.Function("H", [x], [self._expressions["H"]])

    @cached_property
    def next_from_aut(self) -> ca.Function:
        _, a, u = self._symbols
        return ca.Function("next_from_aut", [a, u], [self._expressions["next"]])

    @cached_property
    def stage_from_aut(self) -> ca.Function:
        x, a, u = self._symbols
        return ca.Function("stage_from_aut", [a, u], [ca.substitute(self._expressions["stage"], x, a)])

    def aut_residual(self, X: np.ndarray) -> np.ndarray:
        """||r(x, x^aut(x))|| at each row of X: how well Newton solved the implicit step."""
        from phverify.numeric.compile import batch
        A = batch(self.aut, X)
        return np.linalg.norm(batch(self.residual, X, A), axis=1)


def compile_model(model: DiscreteModel) -> NumericModel:
    """The numeric twin of a discrete model, explicit or implicit: one per model, so that the checks,
    the figures and the OCPs share its compiled Functions."""
    from phverify.core.cache import RUN_CACHE
    return RUN_CACHE.compiled.get(model, lambda m: ImplicitCompiledModel(m) if m.implicit else CompiledModel(m))
