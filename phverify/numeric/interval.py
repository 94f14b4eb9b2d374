"""Rigorous enclosures of sympy expressions over boxes (mpmath's ``iv`` intervals, outward
rounding) and a branch-and-bound for certified lower bounds of a function's minimum.

An expression is compiled once into a tree of closures over interval arithmetic; the
enclosure of f over a box contains f(x) for every x in the box (rationals are enclosed
exactly, e.g. 1/3 -> [0.333..2, 0.333..4]). Branch-and-bound splits the box with the
smallest lower bound along its widest side until the certified bound is within a stated
fraction of the best value seen at box centres, or a box budget is spent.
"""
from __future__ import annotations

import heapq
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy as sp
from mpmath import iv

from phverify.core.region import Box

UNARY = {sp.sin: iv.sin, sp.cos: iv.cos, sp.exp: iv.exp, sp.log: iv.log,
         **{f: getattr(iv, f.__name__) for f in (sp.tan, sp.atan, sp.sinh, sp.cosh) if hasattr(iv, f.__name__)}}


class NotEnclosable(ValueError):
    """The expression holds a construct without an interval extension here."""


def _constant(value: sp.Expr):
    if value.is_Rational:
        return iv.mpf(int(value.p)) / iv.mpf(int(value.q))
    if value is sp.pi:
        return iv.pi
    if value.is_number:
        v = sp.N(value, 30)
        if v.is_real:
            return iv.mpf([str(sp.N(v - abs(v) * sp.Rational(1, 10**25), 30)),
                           str(sp.N(v + abs(v) * sp.Rational(1, 10**25), 30))])
    raise NotEnclosable(f"constant {value}")


def compile_interval(expr: sp.Expr, states) -> Callable:
    """A function mapping a list of interval states to an enclosure of ``expr``."""
    index = {s: i for i, s in enumerate(states)}

    def build(e: sp.Expr) -> Callable:
        if e in index:
            i = index[e]
            return lambda X: X[i]
        if e.is_number:
            c = _constant(e)
            return lambda X: c
        args = [build(a) for a in e.args] if not e.is_Pow else []   # a power reads e.base and e.exp
        if e.is_Add:
            return lambda X: _fold(args, X, lambda a, b: a + b)
        if e.is_Mul:
            return lambda X: _fold(args, X, lambda a, b: a * b)
        if e.is_Pow:
            base, exp = build(e.base), e.exp
            if exp.is_Integer and exp > 0:
                k = int(exp)
                return lambda X: base(X) ** k            # even powers enclose to [0, ...]
            if exp.is_Integer:
                k = -int(exp)
                return lambda X: iv.mpf(1) / base(X) ** k
            if exp == sp.Rational(1, 2):
                return lambda X: iv.sqrt(base(X))
            if exp == sp.Rational(-1, 2):
                return lambda X: iv.mpf(1) / iv.sqrt(base(X))
            if exp.is_Rational:
                p, q = int(exp.p), int(exp.q)
                return lambda X: iv.exp(iv.log(base(X)) * p / q)
            raise NotEnclosable(f"power {e}")
        if isinstance(e, sp.Abs):
            inner = args[0]
            return lambda X: _abs(inner(X))
        if e.func in UNARY:
            f, inner = UNARY[e.func], args[0]
            return lambda X: f(inner(X))
        raise NotEnclosable(f"{e.func.__name__} in {e}")

    return build(sp.sympify(expr))


def _fold(parts, X, op):
    out = parts[0](X)
    for p in parts[1:]:
        out = op(out, p(X))
    return out


def _abs(a):
    lo, hi = float(a.a), float(a.b)
    if lo >= 0:
        return a
    if hi <= 0:
        return -a
    return iv.mpf([0, max(-lo, hi)])


def box_intervals(lower, upper) -> list:
    return [iv.mpf([float(a), float(b)]) for a, b in zip(lower, upper)]


@dataclass(frozen=True)
class CertifiedMinimum:
    """lower <= min_{x in region} f(x) <= upper (upper: the best value seen at a point)."""

    lower: float
    upper: float
    argmin: tuple
    boxes: int
    complete: bool          # the target ratio lower >= ratio * upper was reached

    @property
    def ratio(self) -> float:
        return self.lower / self.upper if self.upper > 0 else float("nan")


def certified_minimum(lower_bound: Callable, value: Callable, region: Box, ratio: float = 0.95,
                      max_boxes: int = 4000) -> CertifiedMinimum:
    """Branch-and-bound for min f over ``region``: ``lower_bound(lo, hi)`` returns a
    rigorous lower bound of f on the box [lo, hi]; ``value(x)`` evaluates f at a point.
    Stops when every open box's bound is >= ratio * (best point value) or after
    ``max_boxes`` boxes; the certified bound is then the smallest bound of an open box."""
    lo0, hi0 = np.asarray(region.lower, float), np.asarray(region.upper, float)
    best_x = (lo0 + hi0) / 2
    best = value(best_x)
    heap = [(lower_bound(lo0, hi0), 0, lo0, hi0)]
    counter = 1
    while counter < max_boxes:
        bound, _, lo, hi = heap[0]
        if bound >= ratio * best:
            break
        heapq.heappop(heap)
        axis = int(np.argmax(hi - lo))
        mid = (lo[axis] + hi[axis]) / 2
        for a, b in ((lo, _replace(hi, axis, mid)), (_replace(lo, axis, mid), hi)):
            centre = (a + b) / 2
            v = value(centre)
            if v < best:
                best, best_x = v, centre
            heapq.heappush(heap, (lower_bound(a, b), counter, a, b))
            counter += 1
    certified = min(heap[0][0], best)
    return CertifiedMinimum(float(certified), float(best), tuple(float(v) for v in best_x), counter,
                            heap[0][0] >= ratio * best)


def _replace(v: np.ndarray, i: int, value: float) -> np.ndarray:
    w = v.copy()
    w[i] = value
    return w
