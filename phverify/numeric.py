"""Numeric twins of a discrete model: sympy compiled once to CasADi Functions.

Every sampled check and every OCP evaluates these Functions; nothing is
re-derived inside a loop. ``batch`` evaluates a Function column-wise over many
points through ``Function.map`` (one call, vectorised in C).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np
import sympy as sp

from .schemes.base import DiscreteModel

CASADI_FUNCTIONS = {
    "sqrt": ca.sqrt, "Abs": ca.fabs, "exp": ca.exp, "log": ca.log, "sin": ca.sin, "cos": ca.cos,
    "tan": ca.tan, "tanh": ca.tanh, "sinh": ca.sinh, "cosh": ca.cosh, "atan": ca.atan,
    "asin": ca.asin, "acos": ca.acos, "pi": np.pi, "sign": ca.sign,
}


def to_casadi(exprs, symbols, casadi_args) -> ca.SX:
    """The column of sympy expressions ``exprs`` in ``symbols`` as a CasADi SX column."""
    exprs = list(exprs)
    if not exprs:
        return ca.SX(0, 1)
    f = sp.lambdify(symbols, exprs, modules=[CASADI_FUNCTIONS, "math"])
    values = f(*[casadi_args[i] for i in range(len(symbols))])
    return ca.vertcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v for v in values])


def _dm(M: sp.Matrix) -> ca.DM:
    return ca.DM(np.array(M.evalf(17), dtype=float)) if M.rows and M.cols else ca.DM(M.rows, M.cols)


@dataclass(frozen=True)
class CompiledModel:
    """CasADi Functions of a DiscreteModel: step(x, u), stage_cost(x, u),
    dissipation(x, u), F(x), H(x)."""

    model: DiscreteModel

    @cached_property
    def _symbols(self):
        return ca.SX.sym("x", self.model.n), ca.SX.sym("u", self.model.m)

    @cached_property
    def _expressions(self) -> dict:
        x, u = self._symbols
        m = self.model
        if m.linear is not None:
            L = m.linear
            nxt = ca.mtimes(_dm(L.A), x) + ca.mtimes(_dm(L.Bd), u)
            y = ca.mtimes(_dm(L.Cy), x) + ca.mtimes(_dm(L.Dy), u)
            z = ca.vertcat(x, u)
            diss = ca.mtimes([z.T, _dm(L.W), z])
            F = ca.mtimes(_dm(L.Fx), x)
            stage = float(m.step) * ca.dot(u, y)
        else:
            syms = list(m.states) + list(m.inputs)
            args = [x[i] for i in range(m.n)] + [u[j] for j in range(m.m)]
            nxt = to_casadi(m.next_state, syms, args)
            stage = to_casadi([m.stage_cost], syms, args)
            diss = to_casadi([m.dissipation], syms, args)
            F = to_casadi(m.manifold_map, syms, args) if m.manifold_map is not None else ca.SX(0, 1)
        H = 0.5 * ca.mtimes([x.T, _dm(m.system.Q), x])
        return {"next": nxt, "stage": stage, "diss": diss, "F": F, "H": H}

    def _function(self, name: str, key: str, with_u: bool = True) -> ca.Function:
        x, u = self._symbols
        args = [x, u] if with_u else [x]
        return ca.Function(name, args, [self._expressions[key]])

    @cached_property
    def step(self) -> ca.Function:
        return self._function("step", "next")

    @cached_property
    def stage_cost(self) -> ca.Function:
        return self._function("stage_cost", "stage")

    @cached_property
    def dissipation(self) -> ca.Function:
        return self._function("dissipation", "diss")

    @cached_property
    def F(self) -> ca.Function:
        return self._function("F", "F", with_u=False)

    @cached_property
    def H(self) -> ca.Function:
        return self._function("H", "H", with_u=False)


_MAPPED: dict = {}


def batch(function: ca.Function, *arrays: np.ndarray) -> np.ndarray:
    """Evaluate ``function`` at many points: each array has shape (count, dim);
    returns shape (count, out_dim). The mapped Function is built once per (function, count)."""
    count = arrays[0].shape[0]
    key = (id(function), count)
    if key not in _MAPPED:
        _MAPPED[key] = (function, function.map(count, "serial"))   # keep function alive with its id
    mapped = _MAPPED[key][1]
    out = mapped(*[ca.DM(np.ascontiguousarray(a.T)) for a in arrays])
    return np.array(out).T
