"""Declarations: a continuous-time pH system and an energy-optimal transition problem.

    x' = (J(x) - R(x)) grad H(x) + B u,   H(x) = 1/2 x^T Q x          (paper, eq. phODE)

Construction coerces the user's data to exact sympy matrices and checks what can be
checked without algebra (types, shapes, parameter values). The pH *structure*
(J skew, R PSD, Q PD, ...) is decided in :mod:`phverify.run.validation`.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from functools import cached_property
from typing import Any

import numpy as np
import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.matrices import DomainMatrix

from phverify.core.errors import DeclarationError, DimensionError
from phverify.core.modp import exact_rank
from phverify.core.qq import is_rational_matrix, to_exact


def _exact_entry(name: str, index: str, value: Any) -> sp.Expr:
    try:
        return to_exact(value)
    except TypeError as err:
        hint = "write it as a sympy expression of the states, e.g. x1**2 + 1"
        raise DeclarationError(f"{name}{index} is {err}, not a number or sympy expression", hint) from None


def _matrix(name: str, value: Any, rows: int, cols: int | None, allow_vector: bool = False) -> sp.Matrix:
    """Coerce nested lists / sympy matrices to an exact rows x cols sympy Matrix.

    cols=None accepts any number of columns. allow_vector accepts a flat sequence
    of length ``rows`` as a single column (for B with one input).
    """
    shape = f"{rows}x{cols}" if cols else f"{rows}xm"
    if isinstance(value, (sp.MatrixBase,)):
        entries = value.tolist()
    elif isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
        entries = value.tolist() if hasattr(value, "tolist") else list(value)
        if entries and all(not isinstance(r, (list, tuple)) for r in entries):
            if not allow_vector:
                raise DimensionError(
                    f"{name} is a flat list of {len(entries)} entries, expected a {rows}x{rows} matrix",
                    f"write {name} as a list of {rows} rows, e.g. {_example(rows)}")
            entries = [[e] for e in entries]
    else:
        if allow_vector:
            fix = f"write {name} as a list of {rows} rows, e.g. {name}={_example(rows, 1)} for one input"
        else:
            fix = f"write {name} as a list of {rows} rows, e.g. {name}={_example(rows)}"
        what = "a number" if isinstance(value, (int, float, sp.Expr)) and not isinstance(value, bool) \
            else f"a {type(value).__name__}"
        raise DimensionError(f"{name} = {value!r} is {what}, expected a {shape} matrix", fix)
    if len(entries) == 1 and rows > 1 and isinstance(entries[0], (list, tuple)):
        row = entries[0]
        if len(row) == rows and all(isinstance(r, (list, tuple)) for r in row):
            raise DimensionError(f"{name} has one pair of brackets too many: it is [[[...], ...]] with "
                                 f"1 row of {rows} lists", f"remove the outer brackets: {name}=[[...], [...]]")
        width = cols if cols is not None else (rows if not allow_vector else None)
        if width is not None and len(row) == rows * width:
            raise DimensionError(f"{name} is one row of {len(row)} entries, expected {rows} rows of {width} "
                                 "(check the brackets)",
                                 f"split it into rows: {name}={_example(rows, width)}")
    if len(entries) != rows:
        raise DimensionError(f"{name} has {_count(len(entries), 'row')}, expected {rows} (one per state)",
                             f"give {name} exactly {rows} rows, e.g. {name}={_example(rows, cols or 1)}")
    widths = {len(r) if isinstance(r, (list, tuple)) else -1 for r in entries}
    if -1 in widths or len(widths) != 1:
        raise DimensionError(f"{name} has rows of different lengths {sorted(w for w in widths if w >= 0)}",
                             f"give every row of {name} the same number of entries")
    width = widths.pop()
    if cols is not None and width != cols:
        raise DimensionError(f"{name} is {rows}x{width}, expected {rows}x{cols}",
                             f"give {name} {cols} columns")
    if width == 0:
        raise DimensionError(f"{name} has no columns", f"give {name} at least one column")
    converted: dict = {}      # plain and rational numbers repeat (a sparse matrix is mostly 0): converted once

    def exact(i: int, j: int, e):
        if type(e) not in (int, float, Fraction) and not isinstance(e, sp.Rational):
            return _exact_entry(name, f"[{i},{j}]", e)
        key = (type(e), e)
        if key not in converted:
            converted[key] = _exact_entry(name, f"[{i},{j}]", e)
        return converted[key]
    exact_rows = [[exact(i, j, e) for j, e in enumerate(r)] for i, r in enumerate(entries)]
    if all(isinstance(v, sp.Rational) for row in exact_rows for v in row):     # built from its non-zeros over QQ
        nonzero = {i: {j: QQ(int(v.p), int(v.q)) for j, v in enumerate(row) if v} for i, row in enumerate(exact_rows)}
        return DomainMatrix({i: r for i, r in nonzero.items() if r}, (len(exact_rows), width), QQ).to_Matrix()
    return sp.Matrix(exact_rows)           # (sp.Matrix sympifies each entry: seconds for 10^6 at n = 1000)


def _count(k: int, noun: str) -> str:
    return f"{k} {noun}" if k == 1 else f"{k} {noun}s"


def _example(rows: int, cols: int | None = None) -> str:
    """A bracket template with the right nesting, e.g. [[a, b], [c, d]] (short for large shapes)."""
    cols = rows if cols is None else cols
    if rows > 3 or cols > 3:
        return "[[row 1 ...], [row 2 ...], ...]"
    letters = iter("abcdefghi")
    return "[" + ", ".join("[" + ", ".join(next(letters) for _ in range(cols)) + "]" for _ in range(rows)) + "]"


def _rows_of(value):
    """Number of rows of a square-looking matrix value, or None."""
    if isinstance(value, sp.MatrixBase):
        return value.rows if value.rows == value.cols else None
    if isinstance(value, (list, tuple)) and value and all(isinstance(r, (list, tuple)) for r in value):
        return len(value) if all(len(r) == len(value) for r in value) else None
    return None


def _check_state_count(states, **matrices) -> None:
    """J, R and Q all square of one size other than the number of states: most often a
    state is missing from (or extra in) ``states``; say so instead of 'wrong number of rows'.
    (If only one of them has another size, the generic shape message of that one follows.)"""
    n = len(states)
    names = ", ".join(s.name for s in states)
    sizes = {name: _rows_of(value) for name, value in matrices.items()}
    if None in sizes.values() or len(set(sizes.values())) != 1:
        return
    k = next(iter(sizes.values()))
    if k == n:
        return
    which = "/".join(sizes)
    if k > n:
        missing = "the missing state" if k - n == 1 else f"the {k - n} missing states"
        fix = f"add {missing} to states (it lists only {names}), or give {which} as {n}x{n} matrices"
    else:
        fix = f"remove the extra states from states ({names}), or give {which} as {n}x{n} matrices"
    raise DimensionError(f"{which} are {k}x{k} but states declares {_count(n, 'state')}", fix)


def _states(states: Any) -> tuple[sp.Symbol, ...]:
    if isinstance(states, sp.Symbol):
        states = [states]
    if not isinstance(states, (list, tuple)) or not states:
        raise DeclarationError("states must be a non-empty sequence of sympy symbols",
                               "write states=sympy.symbols('x1 x2')")
    bad = [s for s in states if not isinstance(s, sp.Symbol)]
    if bad:
        raise DeclarationError(f"states contains {bad[0]!r}, which is not a sympy symbol",
                               "write states=sympy.symbols('x1 x2')")
    names = [s.name for s in states]
    if len(set(names)) != len(names):
        raise DeclarationError(f"states has repeated names {names}", "give every state its own symbol")
    return tuple(states)


@dataclass(frozen=True)
class PHSystem:
    """A continuous-time pH system x' = (J(x) - R(x)) grad H(x) + B u. With ``Q=`` (or a
    quadratic ``H=``) H(x) = 1/2 x^T Q x and ``Q`` is set; a general ``H=`` leaves Q None.

    ``states`` are replaced internally by *real* symbols of the same names, so sympy
    may use real-variable facts (x1**2 >= 0). ``params`` are substituted exactly.
    ``R_sqrt`` (optional) is a factor G with G^T G = R used in F(x) = G Q J_-^{-1} x.
    ``state_names`` / ``input_names`` (optional) name the states and inputs in figures and reports
    (e.g. ``("q_C", "phi_L")``, ``("V", "tau_L")``; mathtext such as ``"$\\phi_L$"`` is allowed).
    """

    states: tuple
    J: sp.Matrix
    R: sp.Matrix
    B: sp.Matrix
    Q: sp.Matrix | None
    name: str = "system"
    R_sqrt: sp.Matrix | None = None
    params: Mapping = field(default_factory=dict)
    H: sp.Expr = None
    state_names: tuple[str, ...] | None = None
    input_names: tuple[str, ...] | None = None

    def __init__(self, states, J, R, B, Q=None, H=None, params=None, R_sqrt=None, name=None,
                 state_names=None, input_names=None) -> None:
        declaration = dict(states=states, J=J, R=R, B=B, Q=Q, H=H, params=params, R_sqrt=R_sqrt, name=name,
                           state_names=state_names, input_names=input_names)
        self._declaration: dict[str, Any]   # declared only (not a dataclass field); set below
        user_states = _states(states)
        real_states = tuple(sp.Symbol(s.name, real=True) for s in user_states)
        n = len(real_states)
        values = self._param_values(params, user_states)
        to_real = dict(zip(user_states, real_states))

        def prepare(matrix: sp.Matrix) -> sp.Matrix:
            return matrix.xreplace(values).xreplace(to_real)

        if (Q is None) == (H is None):
            raise DeclarationError("give exactly one of Q= (H = 1/2 x^T Q x) or H= (a scalar expression)",
                                   "remove one of them" if Q is not None else "add Q=[[...]]")
        H_expr = None
        if H is not None:
            Q, H_expr = self._hamiltonian(H, user_states, real_states, values)
        _check_state_count(user_states, J=J, R=R, **({"Q": Q} if Q is not None else {}))
        object.__setattr__(self, "states", real_states)
        object.__setattr__(self, "J", prepare(_matrix("J", J, n, n)))
        object.__setattr__(self, "R", prepare(_matrix("R", R, n, n)))
        object.__setattr__(self, "Q", prepare(_matrix("Q", Q, n, n)) if Q is not None else None)
        x = sp.Matrix(real_states)
        object.__setattr__(self, "H", H_expr if H_expr is not None else sp.expand((x.T * self.Q * x)[0, 0] / 2))
        object.__setattr__(self, "B", prepare(_matrix("B", B, n, None, allow_vector=True)))
        _check_input_rank(self.B)
        sqrt = None if R_sqrt is None else prepare(_factor_matrix(R_sqrt, n))
        object.__setattr__(self, "R_sqrt", sqrt)
        object.__setattr__(self, "params", dict(values))
        object.__setattr__(self, "name", str(name) if name is not None else "system")
        object.__setattr__(self, "state_names", _names("state_names", state_names, n, "states"))
        object.__setattr__(self, "input_names", _names("input_names", input_names, self.B.cols, "inputs"))
        object.__setattr__(self, "_declaration", declaration)

    @classmethod
    def from_matrices(cls, J, R, Q, B, *, states=None, params=None, R_sqrt=None, name=None, state_names=None,
                      input_names=None) -> PHSystem:
        """A linear pH system x' = (J - R) Q x + B u from numeric matrices: numpy arrays,
        scipy.sparse matrices, sympy matrices or nested lists. Integers, Fractions and sympy
        rationals stay exact; floats become the rational they print as (0.1 -> 1/10), as in a case
        file. ``states`` default to sympy symbols x1, ..., xn (n = the order of J). Entries may be
        sympy expressions in the symbols of ``params`` ({symbol: value}, substituted exactly; what
        ``phverify study --param`` varies). The structure is validated as for any declaration
        (``phverify.run.validation``)."""
        dense = [_dense(name_, value) for name_, value in (("J", J), ("R", R), ("Q", Q), ("B", B))]
        if states is None:
            n = len(dense[0]) if not isinstance(dense[0], sp.MatrixBase) else dense[0].rows
            states = sp.symbols(f"x1:{n + 1}") if n > 1 else (sp.Symbol("x1"),)
        return cls(states=tuple(states), J=dense[0], R=dense[1], Q=dense[2], B=dense[3], params=params,
                   R_sqrt=None if R_sqrt is None else _dense("R_sqrt", R_sqrt), name=name,
                   state_names=state_names, input_names=input_names)

    @property
    def state_labels(self) -> tuple[str, ...]:
        """How figures and reports name the states: ``state_names``, else the symbols."""
        return self.state_names or tuple(str(s) for s in self.states)

    @property
    def input_labels(self) -> tuple[str, ...]:
        """How figures and reports name the inputs: ``input_names``, else u_1, ..., u_m."""
        return self.input_names or tuple(f"u_{j + 1}" for j in range(self.m))

    def with_params(self, values: Mapping) -> PHSystem:
        """The same declaration with some parameter values replaced, ``values`` = {name: number}
        (names as the case declared its param symbols): one point of a ``--param`` grid."""
        declared = dict(self._declaration)
        params = dict(declared["params"] or {})
        by_name = {str(s): s for s in params}
        for key, value in values.items():
            if str(key) not in by_name:
                known = ", ".join(sorted(by_name)) or "none"
                raise DeclarationError(f"--param {key}: the case declares no param {key} (its params: {known})",
                                       "use one of the case's params=... names")
            params[by_name[str(key)]] = value
        declared["params"] = params
        return PHSystem(**declared)

    @staticmethod
    def _param_values(params, user_states) -> dict:
        if params is None:
            return {}
        if not isinstance(params, Mapping):
            raise DeclarationError("params must be a dict {symbol: value}", "write params={k: 2, m: 1}")
        values = {}
        for symbol, value in params.items():
            if not isinstance(symbol, sp.Symbol):
                raise DeclarationError(f"params key {symbol!r} is not a sympy symbol",
                                       "use the sympy symbols of the expressions as keys")
            if symbol in user_states:
                raise DeclarationError(f"{symbol} is both a state and a param", "rename one of them")
            if value is None:
                raise DeclarationError(f"param {symbol} has no value", f"give it one, e.g. params={{{symbol}: 1}}")
            try:
                exact = to_exact(value)
            except TypeError as err:
                raise DeclarationError(f"param {symbol} is {err}, not a number", "give a number") from None
            if exact.free_symbols:
                raise DeclarationError(f"param {symbol} = {exact} is not a number", "give a number")
            values[symbol] = exact
        return values

    @staticmethod
    def _hamiltonian(H, user_states, real_states, values) -> tuple[sp.Matrix | None, sp.Expr]:
        """(Q, H) with Q the Hessian when H = 1/2 x^T Q x (Q constant), else (None, H): a general
        Hamiltonian, for which the DDR of Definition 5 uses a discrete gradient."""
        from phverify.core.hamiltonian import is_quadratic_form
        try:
            H = to_exact(H)
        except TypeError as err:
            raise DeclarationError(f"H is {err}, not a sympy expression", "write H = x1**2/2 + ...") from None
        if not isinstance(H, sp.Expr) or isinstance(H, sp.MatrixBase):
            raise DeclarationError("H must be a scalar sympy expression", "write H = x1**2/2 + ...")
        H = H.xreplace(values).xreplace(dict(zip(user_states, real_states)))
        return is_quadratic_form(H, real_states), H

    @property
    def n(self) -> int:
        """The number of states."""
        return len(self.states)

    @property
    def m(self) -> int:
        """The number of inputs (columns of B)."""
        return self.B.cols

    @property
    def x(self) -> sp.Matrix:
        """The state vector x as a column of the state symbols."""
        return sp.Matrix(self.states)

    @property
    def is_quadratic(self) -> bool:
        """H = 1/2 x^T Q x with a constant Q (the paper's Sections 3 and 5)."""
        return self.Q is not None

    @cached_property
    def is_linear(self) -> bool:
        """J and R constant (the setting of the paper's Section 3); a rational matrix is read off its
        representation's domain (n = 160: 0.8 s per call entry by entry)."""
        if is_rational_matrix(self.J) and is_rational_matrix(self.R):
            return True
        xs = set(self.states)
        return not any(e.free_symbols & xs for e in list(self.J) + list(self.R))

    def hamiltonian(self, x: sp.Matrix | None = None) -> sp.Expr:
        """H at ``x`` (default: the state symbols): 1/2 x^T Q x, or the declared H."""
        if x is None:
            return self.H
        return self.H.xreplace(dict(zip(self.states, list(x))))


def _check_input_rank(B: sp.Matrix) -> None:
    """A constant B must have full column rank m: dependent columns make the inputs
    redundant (the steady input and the reachability argument need B^T B invertible)."""
    if B.free_symbols:
        return   # a state-dependent B is refused by validation with its own message
    rank = exact_rank(B) if is_rational_matrix(B) else B.rank()     # modulo p first: B = [0; I] at m = 500
    if rank < B.cols:
        raise DimensionError(f"B has {B.cols} columns but rank {rank}: its columns are linearly dependent, so some "
                             "inputs are redundant", f"drop the dependent columns of B (keep {rank} independent ones)")


def _factor_matrix(value, n) -> sp.Matrix:
    if isinstance(value, sp.MatrixBase):
        rows = value.rows
    elif isinstance(value, (list, tuple)):
        rows = len(value)
    else:
        raise DimensionError("R_sqrt is not a matrix", "give R_sqrt as a list of rows with n columns")
    return _matrix("R_sqrt", value, rows, n)


@dataclass(frozen=True)
class TransitionProblem:
    """Energy-optimal transition x0 -> xN over a sweep of horizons (paper, DT-OCP).

    ``u_max=None`` means no input bound; a number bounds every input, |u_i| <= u_max, and
    a sequence bounds each input on its own, |u_i| <= u_max[i]. ``x_max`` likewise bounds
    the states x_1 .. x_{N-1} (the set X of the paper's Definition 2), one number or one
    per state.
    """

    x0: tuple
    xN: tuple
    u_max: float | tuple | None = None
    horizons: tuple = (10, 20, 40, 80)
    x_max: float | tuple | None = None

    def __init__(self, x0, xN, u_max=None, horizons=(10, 20, 40, 80), x_max=None):
        object.__setattr__(self, "x0", _vector("x0", x0))
        object.__setattr__(self, "xN", _vector("xN", xN))
        object.__setattr__(self, "u_max", _bounds("u_max", u_max, "u_i", "input"))
        object.__setattr__(self, "horizons", _horizons(horizons))
        object.__setattr__(self, "x_max", _bounds("x_max", x_max, "x_i", "state"))
        if self.x_max is not None:
            limit = self.state_bounds(len(self.x0)) if isinstance(self.x_max, tuple) and \
                len(self.x_max) == len(self.x0) else np.full(len(self.x0), np.max(self.x_max))
            outside = [(v, b) for point in (self.x0, self.xN) for v, b in zip(point, limit) if abs(v) > b]
            if outside:
                raise DeclarationError(f"x0 or xN has the entry {outside[0][0]:g} outside the state bound "
                                       f"|x_i| <= {outside[0][1]:g}", "raise x_max or move x0, xN inside it")

    def check_dimension(self, n: int, m: int | None = None) -> None:
        """Refuse (DimensionError) x0, xN or bounds whose lengths do not fit n states and m inputs."""
        for label, vec in (("x0", self.x0), ("xN", self.xN)):
            if len(vec) != n:
                entries = "1 entry" if len(vec) == 1 else f"{len(vec)} entries"
                raise DimensionError(f"problem.{label} has {entries}, the system has {_count(n, 'state')}",
                                     f"give {label} exactly {n} entries")
        _check_bound_lengths("problem", self.x_max, self.u_max, n, m)

    def input_bounds(self, m: int) -> np.ndarray:
        """The bound of each input (inf where unbounded)."""
        return _per_entry(self.u_max, m)

    def state_bounds(self, n: int) -> np.ndarray:
        """The bound of each state (inf where unbounded)."""
        return _per_entry(self.x_max, n)

    def describe_bounds(self) -> str:
        """The bounds as a reader writes them, e.g. '|u_1| <= 5, |u_2| <= 2; |x_i| <= 3'."""
        parts = []
        for symbol, bound in (("u", self.u_max), ("x", self.x_max)):
            if bound is None:
                continue
            if isinstance(bound, tuple):
                parts.append(", ".join(f"|{symbol}_{i + 1}| <= {b:g}" for i, b in enumerate(bound)))
            else:
                parts.append(f"|{symbol}_i| <= {bound:g}")
        return "; ".join(parts) or "no bounds"


TERMINALS = ("equality", "none")


@dataclass(frozen=True)
class MPCProblem:
    """Closed-loop energy-optimal MPC (the paper's stated future work): at closed-loop time k,
    from the state x_k, minimise sum_{j<N} l(z_j, v_j) (the scheme's supply) over the scheme's
    dynamics with z_0 = x_k, the input and state bounds, and the terminal condition; apply
    u_k = v_0 and step the same model; ``steps`` = K closed-loop steps for each horizon N.

    ``terminal``: "equality" (z_N = x_s, a steady state of the scheme) or "none" (no terminal
    condition). ``target``: x_s as one point, or a mapping scheme -> point (a zero-cost steady
    state of one scheme is in general not one of another); None means the origin. Entries are
    kept exact (a float is the rational it prints as), and a linear scheme's steady state is
    decided exactly, so write a computed target as fractions, not as rounded floats. ``u_max`` and
    ``x_max`` as in :class:`TransitionProblem`; None takes the case's TransitionProblem's bounds.
    """

    x0: tuple
    target: tuple | dict | None = None       # exact entries (floats as the rational they print as)
    terminal: str = "equality"
    horizons: tuple = (5, 10, 20, 40)
    steps: int = 60
    u_max: float | tuple | None = None
    x_max: float | tuple | None = None

    def __init__(self, x0, target=None, terminal="equality", horizons=(5, 10, 20, 40), steps=60, u_max=None,
                 x_max=None):
        object.__setattr__(self, "x0", _vector("x0", x0))
        if isinstance(target, dict):
            target = {str(k): _exact_vector(f"target[{k!r}]", v) for k, v in target.items()}
        elif target is not None:
            target = _exact_vector("target", target)
        object.__setattr__(self, "target", target)
        object.__setattr__(self, "terminal", _terminal(terminal))
        object.__setattr__(self, "horizons", _horizons(horizons))
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
            raise DeclarationError(f"steps = {steps!r} is not a positive integer (the closed-loop steps K)",
                                   "write steps=60")
        object.__setattr__(self, "steps", steps)
        object.__setattr__(self, "u_max", _bounds("u_max", u_max, "u_i", "input"))
        object.__setattr__(self, "x_max", _bounds("x_max", x_max, "x_i", "state"))

    def target_of(self, scheme: str, n: int) -> tuple:
        """x_s for ``scheme``, exact (the origin when none is given)."""
        if isinstance(self.target, dict):
            if scheme not in self.target:
                raise DeclarationError(f"MPCProblem.target names no point for the scheme {scheme!r}",
                                       f"add {scheme!r}: (...) to target, or give one point for every scheme")
            return self.target[scheme]
        return self.target if self.target is not None else (sp.Integer(0),) * n

    def with_bounds_of(self, problem: TransitionProblem | None) -> MPCProblem:
        """This problem with the TransitionProblem's bounds wherever its own are None; refused when
        no input bound results (the loop's OCPs are posed on a bounded input set)."""
        u_max = self.u_max if self.u_max is not None else (problem.u_max if problem else None)
        x_max = self.x_max if self.x_max is not None else (problem.x_max if problem else None)
        if u_max is None:
            raise DeclarationError("the MPC loop has no input bound: neither MPCProblem nor the case's "
                                   "TransitionProblem declares u_max", "give MPCProblem(..., u_max=...)")
        bounded = dataclasses.replace(self, u_max=u_max, x_max=x_max)
        if np.any(np.abs(np.array(self.x0)) > bounded.state_bounds(len(self.x0))):
            raise DeclarationError(f"MPCProblem.x0 {list(self.x0)} lies outside the state bound |x_i| <= {x_max}",
                                   "move x0 inside x_max or raise x_max")
        return bounded

    def check_dimension(self, n: int, m: int) -> None:
        """Refuse (DimensionError) a point or bound whose length does not fit n states and m inputs."""
        if isinstance(self.target, dict):
            targets = [(f"target[{k!r}]", v) for k, v in self.target.items()]
        else:
            targets = [("target", self.target)] if self.target is not None else []
        points = [("x0", self.x0), *targets]
        for label, vec in points:
            if len(vec) != n:
                raise DimensionError(f"MPCProblem.{label} has {len(vec)} entries, the system has {_count(n, 'state')}",
                                     f"give {label} exactly {n} entries")
        _check_bound_lengths("MPCProblem", self.x_max, self.u_max, n, m)

    def input_bounds(self, m: int) -> np.ndarray:
        """The bound of each input (inf where unbounded)."""
        return _per_entry(self.u_max, m)

    def state_bounds(self, n: int) -> np.ndarray:
        """The bound of each state (inf where unbounded)."""
        return _per_entry(self.x_max, n)

    def as_transition(self, x0, xN) -> TransitionProblem:
        """The bounds of this loop as a TransitionProblem from x0 to xN (what the OCP layer takes)."""
        return TransitionProblem(x0=x0, xN=xN, u_max=self.u_max, horizons=self.horizons, x_max=self.x_max)


def _exact_vector(name, value) -> tuple:
    """A point checked as :func:`_vector` checks it, kept exact: integers, fractions and sympy
    rationals as they are, floats as the rational they print as (core.qq.to_exact)."""
    _vector(name, value)
    return tuple(to_exact(v) for v in value)


def _terminal(value) -> str:
    if value not in TERMINALS:
        raise DeclarationError(f"terminal = {value!r} is not a terminal condition",
                               f"write terminal={TERMINALS[0]!r} (z_N = target) or {TERMINALS[1]!r}")
    return value


def _check_bound_lengths(owner: str, x_max, u_max, n: int, m: int | None) -> None:
    """Refuse (DimensionError) a per-entry bound whose length does not fit n states or m inputs."""
    for label, bound, size, what in (("x_max", x_max, n, "state"), ("u_max", u_max, m, "input")):
        if isinstance(bound, tuple) and size is not None and len(bound) != size:
            raise DimensionError(f"{owner}.{label} has {len(bound)} entries, the system has {_count(size, what)}",
                                 f"give {label} one number, or exactly {size} (one per {what})")


def _per_entry(bound, size: int) -> np.ndarray:
    if bound is None:
        return np.full(size, np.inf)
    if isinstance(bound, tuple):
        return np.array(bound, dtype=float)
    return np.full(size, float(bound))


def _bounds(name, value, symbol, kind):
    """One bound (a number, or None) or one per entry (a tuple of positive numbers)."""
    if isinstance(value, (list, tuple)) or (hasattr(value, "__len__") and not isinstance(value, (str, bytes))
                                            and not isinstance(value, sp.Basic)):
        entries = tuple(_bound(f"{name}[{i}]", v, symbol, kind) for i, v in enumerate(value))
        if not entries or any(e is None for e in entries):
            raise DeclarationError(f"{name} = {value!r} must hold one positive number per {kind}",
                                   f"write {name}=(5, 2), or one number, or {name}=None for no {kind} bound")
        return entries
    return _bound(name, value, symbol, kind)


def _bound(name, value, symbol, kind) -> float | None:
    """A positive finite bound |symbol| <= value, or None for no bound. Exact numbers of any
    kind (sympy Rational, Fraction, numpy scalars) are accepted."""
    if value is None:
        return None
    if not isinstance(value, (bool, str, int, float)):
        try:
            exact = to_exact(value)
            value = value if exact.free_symbols else float(exact)
        except (TypeError, ValueError):
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise DeclarationError(f"{name} = {value!r} must be a positive number (the bound |{symbol}| <= {name})",
                               f"give {name} > 0, e.g. {name}=10, or {name}=None for no {kind} bound")
    if not math.isfinite(value):
        raise DeclarationError(f"{name} = {value!r} is not a finite bound", f"write {name}=None for no {kind} bound")
    return float(value)


def _vector(name, value) -> tuple:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise DeclarationError(f"{name} = {value!r} is not a sequence of numbers",
                               f"write {name}=(1.0, 2.0, ...) with one number per state")
    out = []
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float, sp.Number)) and not hasattr(v, "__float__"):
            raise DeclarationError(f"{name}[{i}] = {v!r} is not a number",
                                   f"write {name} with plain numbers, e.g. (1.0, 2.0)")
        try:
            out.append(float(v))
        except (TypeError, ValueError):
            raise DeclarationError(f"{name}[{i}] = {v!r} is not a number", "use plain numbers") from None
        if not math.isfinite(out[-1]):
            raise DeclarationError(f"{name}[{i}] = {v!r} is not a finite number",
                                   f"give {name} finite numbers, e.g. (1.0, 2.0)")
    return tuple(out)


def _dense(name: str, value):
    """A matrix given as numbers, as nested lists or a sympy matrix (scipy.sparse and numpy arrays are
    read entry by entry; their entries are then converted exactly like any declared number)."""
    if isinstance(value, sp.MatrixBase):
        return value
    if hasattr(value, "toarray"):                   # scipy.sparse
        value = value.toarray()
    if hasattr(value, "tolist"):                    # numpy
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise DimensionError(f"{name} = {value!r} is not a matrix", f"give {name} as an array, a sparse matrix or "
                             "nested lists")
    return [list(row) if isinstance(row, (list, tuple)) else row for row in value]


def _names(argument: str, names, count: int, what: str) -> tuple[str, ...] | None:
    """Display names of the states or inputs: None, or exactly ``count`` strings."""
    if names is None:
        return None
    if isinstance(names, str) or not all(isinstance(s, str) for s in names):
        raise DeclarationError(f"{argument} must be a sequence of strings, one per {what[:-1]}",
                               f'write e.g. {argument}=("q_C", "phi_L")')
    names = tuple(names)
    if len(names) != count:
        raise DimensionError(f"{argument} names {len(names)} {what}, the system has {count}",
                             f"give one name per {what[:-1]}")
    return names


def _horizons(value) -> tuple:
    if isinstance(value, int):
        value = (value,)
    if not isinstance(value, (list, tuple)) or not value:
        raise DeclarationError(f"horizons = {value!r} is not a sequence of positive integers",
                               "write horizons=(10, 20, 40)")
    for N in value:
        if isinstance(N, bool) or not isinstance(N, int) or N < 1:
            raise DeclarationError(f"horizon {N!r} is not a positive integer",
                                   "write horizons as positive integers, e.g. (10, 20, 40)")
    return tuple(sorted(set(value)))
