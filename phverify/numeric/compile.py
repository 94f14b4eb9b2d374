"""Numeric twins of a discrete model: sympy compiled once to CasADi Functions.

Every sampled check and every OCP evaluates these Functions; nothing is
re-derived inside a loop. ``batch`` evaluates a Function at many points at once: through
the Function's closed-form NumPy twin when the model has one (linear models: the exact
matrices as floats; state-dependent models: the sympy expressions lambdified to NumPy,
built once per model), else through ``Function.map`` (one call, vectorised in C).
The twins compute the same formulas as the CasADi Functions (tests compare them);
converting large arrays to CasADi's DM costs more than the arithmetic itself.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import casadi as ca
import numpy as np
import sympy as sp
from sympy.polys.matrices import DomainMatrix
from sympy.printing.numpy import NumPyPrinter

from phverify.core.cache import RUN_CACHE
from phverify.core.discrete import DiscreteModel
from phverify.core.qq import qq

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


class NumericModel(Protocol):
    """What the numeric twins of an explicit (:class:`CompiledModel`) and an implicit model
    (:class:`phverify.numeric.implicit.ImplicitCompiledModel`) share: the discrete model and its
    CasADi Functions step(x, u), stage_cost(x, u), dissipation(x, u), F(x), H(x)."""

    @property
    def model(self) -> DiscreteModel: ...

    @property
    def step(self) -> ca.Function: ...

    @property
    def stage_cost(self) -> ca.Function: ...

    @property
    def dissipation(self) -> ca.Function: ...

    @property
    def F(self) -> ca.Function: ...

    @property
    def H(self) -> ca.Function: ...


def _dm(M: sp.Matrix) -> ca.DM:
    return ca.DM(_np(M)) if M.rows and M.cols else ca.DM(M.rows, M.cols)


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
            f = float_maps(m.linear)
            nxt = ca.mtimes(_dm_float(f.A), x) + ca.mtimes(_dm_float(f.Bd), u)
            y = ca.mtimes(_dm_float(f.Cy), x) + ca.mtimes(_dm_float(f.Dy), u)
            z = ca.vertcat(x, u)
            diss = ca.mtimes([z.T, _dm_float(f.W), z])
            F = ca.mtimes(_dm_float(f.Fx), x)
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
        function = ca.Function(name, args, [self._expressions[key]])
        twin = self.numpy.get(key)
        if twin is not None:
            RUN_CACHE.numpy_twins.put(function, twin)
        return function

    @cached_property
    def numpy(self) -> dict:
        """Closed-form NumPy twins of the Functions: key -> f(X[, U]) with X (count, n),
        U (count, m), returning (count, out_dim). Built once per model; {} if unavailable."""
        try:
            return _numpy_twins(self.model)
        except Exception:   # an expression NumPy cannot evaluate: the CasADi path stays
            return {}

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


def _numpy_twins(model: DiscreteModel) -> dict:
    Q = _np(model.system.Q)

    def H(X):
        return 0.5 * np.einsum("ij,ij->i", _mul(X, Q), X)[:, None]

    if model.linear is not None:
        f = float_maps(model.linear)
        A, Bd, Cy, Dy, W, Fx = f.A, f.Bd, f.Cy, f.Dy, f.W, f.Fx
        h = float(model.step)

        def step(X, U):
            return _mul(X, A.T) + _mul(U, Bd.T)

        def stage(X, U):
            return h * np.einsum("ij,ij->i", U, _mul(X, Cy.T) + _mul(U, Dy.T))[:, None]

        def diss(X, U):
            Z = np.hstack([X, U])
            return np.einsum("ij,jk,ik->i", Z, W, Z)[:, None]

        def F(X):
            return _mul(X, Fx.T)
        return {"next": step, "stage": stage, "diss": diss, "F": F, "H": H}
    symbols = list(model.states) + list(model.inputs)
    n = model.n
    out = {"next": _lambdified(model.next_state, symbols, n), "stage": _lambdified([model.stage_cost], symbols, n),
           "diss": _lambdified([model.dissipation], symbols, n), "H": H}
    if model.manifold_map is not None:
        out["F"] = _lambdified(model.manifold_map, list(model.states), n, with_u=False)
    return out


@dataclass(frozen=True)
class FloatMaps:
    """A linear model's maps in double precision: x+ = A x + Bd u, y = Cy x + Dy u, d = z^T W z,
    F(x) = Fx x; ``method`` says how they were obtained."""

    A: np.ndarray
    Bd: np.ndarray
    Cy: np.ndarray
    Dy: np.ndarray
    W: np.ndarray
    Fx: np.ndarray
    method: str


def float_maps(L) -> FloatMaps:
    """The float maps of LinearMaps L, once per L: the exact dense matrices correctly rounded when they
    are cheap (``L.dense_is_cheap``), else from the sparse step coordinates through one sparse LU of
    T = J_- (:func:`_maps_from_step`), with no exact J_-^{-1}."""
    return RUN_CACHE.float_maps.get(L, _float_maps)


def _float_maps(L) -> FloatMaps:
    if L.dense_is_cheap:
        return FloatMaps(_np(L.A), _np(L.Bd), _np(L.Cy), _np(L.Dy), _np(L.W), _float_factor(L),
                         "exact matrices, correctly rounded")
    return _maps_from_step(L)


def _maps_from_step(L) -> FloatMaps:
    """z = S v with S = [[T, X_u], [0, I]]: [A Bd] = Xn S^{-1}, [Cy Dy] = Y S^{-1}, W = S^{-T} D S^{-1}
    and Fx = diag(row_scales) (normal T) T^{-1}, with T^{-1} from scipy's sparse LU (SuperLU) of the
    rounded T (entries small rationals; the error is that of one well-conditioned solve)."""
    import scipy.sparse as sps
    from scipy.sparse.linalg import splu
    C, T = L.step, L.coordinates
    n = T.rows
    m = C.X.cols - n
    lu = splu(sps.csc_matrix(_np(T)))
    T_inv = lu.solve(np.eye(n))
    X_u = _np(C.X[:, n:]) if m else np.zeros((n, 0))
    S_inv = np.block([[T_inv, -T_inv @ X_u], [np.zeros((m, n)), np.eye(m)]])
    AB, CD = _np(C.Xn) @ S_inv, _np(C.Y) @ S_inv
    W = S_inv.T @ (_np(C.D) @ S_inv)
    if L.made("Fx") or not L.has_normal:
        Fx = _np(L.Fx)
    else:
        scales = np.array([float(sp.sympify(v).evalf(17)) for v in L.row_scales])
        Fx = scales[:, None] * (_np(L.coordinate_normal) @ T_inv) if len(scales) else np.zeros((0, n))
    return FloatMaps(AB[:, :n], AB[:, n:], CD[:, :n], CD[:, n:], (W + W.T) / 2, Fx,
                     f"from the sparse step coordinates ({C.variable}) through a sparse LU of T (float64)")


def _dm_float(M: np.ndarray) -> ca.DM:
    return ca.DM(M) if M.size else ca.DM(*M.shape)


BLAS_FROM = 64 * 64      # entries of M from which X @ M goes to BLAS (n = 160: 10x faster than einsum)


def _float_factor(L) -> np.ndarray:
    """F's matrix as floats; when Fx = diag(row_scales) normal is still to be made (``Fx_made``), entry
    by entry as :func:`_np` would round the product s q (the rational c q of s = c * rest, times rest
    evaluated once), without making the sympy matrix."""
    if L.Fx_made or not L.has_normal:
        return _np(L.Fx)
    normal, out = L.normal, np.zeros(L.normal.shape)
    factors: dict = {}
    for i, row in (qq(normal).to_sdm().items() if normal.rows else []):
        c, rest = sp.sympify(L.row_scales[i]).as_coeff_Mul()
        if rest not in factors:
            factors[rest] = float(rest.evalf(17)) if rest != 1 else 1.0
        cp, cq = int(c.p), int(c.q)
        for j, v in row.items():     # int / int is the correctly rounded value of the (unreduced) fraction
            value = (cp * int(v.numerator)) / (cq * int(v.denominator))
            out[i, j] = value * factors[rest] if rest != 1 else value
    return out


def _mul(X: np.ndarray, M: np.ndarray) -> np.ndarray:
    """X @ M for many rows X; a small M without BLAS: on shared cores a threaded BLAS call on this
    shape is 10x slower, and its spinning worker threads slow the NumPy code that follows. From
    BLAS_FROM entries on, the O(n^2) work per row makes BLAS the faster (64 x 64: 8x)."""
    if M.size >= BLAS_FROM:
        return X @ M
    return np.einsum("ij,jk->ik", X, M)


def _np(M: sp.Matrix) -> np.ndarray:
    """M as floats. Rational entries p/q by Python's correctly rounded integer division (an 80 x 80
    matrix with 23-digit denominators: 20 ms, where evalf takes 0.1-0.3 s), read off the matrix's
    internal QQ representation when it has one (no sympy number made); others by evalf(17)."""
    if not (M.rows and M.cols):
        return np.zeros(M.shape)
    rep = getattr(M, "_rep", None)
    if isinstance(rep, DomainMatrix) and (rep.domain.is_QQ or rep.domain.is_ZZ):
        out = np.zeros(M.shape)
        for i, row in rep.to_sdm().items():
            for j, v in row.items():
                out[i, j] = int(v.numerator) / int(v.denominator) if rep.domain.is_QQ else float(int(v))
        return out
    rows = M.tolist()
    if all(e.is_Rational for row in rows for e in row):
        return np.array([[int(e.p) / int(e.q) for e in row] for row in rows], dtype=float)
    if not M.free_symbols:    # e.g. c sqrt(3): the rational c exactly, each irrational factor evaluated once
        factors: dict = {}

        def value(e):
            if e.is_Rational:
                return int(e.p) / int(e.q)
            c, rest = e.as_coeff_Mul()
            if rest not in factors:
                factors[rest] = float(rest.evalf(17))
            return (int(c.p) / int(c.q)) * factors[rest] if c.is_Rational else float(e.evalf(17))
        return np.array([[value(e) for e in row] for row in rows], dtype=float)
    return np.array(M.evalf(17), dtype=float).reshape(M.rows, M.cols)


def sparse_floats(M: sp.Matrix):
    """M as a scipy CSR matrix of floats, read off its non-zeros (rationals correctly rounded, as
    :func:`_np`) without a dense array when M is stored over QQ or ZZ."""
    import scipy.sparse as sps
    rep = getattr(M, "_rep", None)
    if not (isinstance(rep, DomainMatrix) and (rep.domain.is_QQ or rep.domain.is_ZZ)):
        return sps.csr_matrix(_np(M))
    rows, cols, values = [], [], []
    for i, row in rep.to_sdm().items():
        for j, v in row.items():
            rows.append(i)
            cols.append(j)
            values.append(int(v.numerator) / int(v.denominator) if rep.domain.is_QQ else float(int(v)))
    return sps.csr_matrix((values, (rows, cols)), shape=M.shape)


class _ProductPowers(NumPyPrinter):
    """x**k for small integers k printed as a product (NumPy's power is fast only for k = 2 and
    k = -1: np.power takes ~20 ns per element for k = 3, 4, 5, a product ~1 ns per factor)."""

    def _print_Pow(self, expr, rational=False):
        base, k = expr.base, expr.exp
        if k.is_Integer and 3 <= abs(int(k)) <= 8:
            product = "*".join([f"({self._print(base)})"] * abs(int(k)))
            return f"({product})" if k > 0 else f"(1.0/({product}))"
        return super()._print_Pow(expr, rational=rational)


def _lambdified(exprs, symbols, n: int, with_u: bool = True):
    """Column of sympy expressions -> f(X[, U]) -> (count, len(exprs)), evaluated by NumPy."""
    exprs = list(exprs)
    f = sp.lambdify(symbols, exprs, modules="numpy", cse=True, printer=_ProductPowers)

    def twin(X, U=None):
        # contiguous columns: NumPy's elementwise loops on strided columns of a (count, n) array run
        # 4-5x slower
        XT = np.ascontiguousarray(X.T)
        cols = list(XT[:n]) + (list(np.ascontiguousarray(U.T)) if with_u else [])
        with np.errstate(all="ignore"):
            values = f(*cols)
        count = X.shape[0]
        return np.column_stack([np.broadcast_to(np.asarray(v, dtype=float), (count,)) for v in values]) \
            if exprs else np.zeros((count, 0))
    return twin


def batch(function: ca.Function, *arrays: np.ndarray) -> np.ndarray:
    """Evaluate ``function`` at many points: each array has shape (count, dim);
    returns shape (count, out_dim). The mapped Function is built once per (function, count)."""
    twin = RUN_CACHE.numpy_twins.peek(function)
    if twin is not None:
        return twin(*[np.asarray(a, dtype=float) for a in arrays])
    count = arrays[0].shape[0]
    mapped = RUN_CACHE.mapped.get((id(function), count),
                                  lambda: (function, function.map(count, "serial")))[1]   # keeps function alive
    out = mapped(*[ca.DM(np.ascontiguousarray(a.T)) for a in arrays])
    return np.array(out).T
