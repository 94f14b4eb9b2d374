"""The discrete-time model type every scheme produces.

A :class:`DiscreteModel` carries, as sympy objects in the states x and inputs u,
the step map x_{k+1} = f(x_k, u_k), the passive output y_k, the stage cost
l = h u^T y, the energy dissipated over one step, J_-(x), J_+(x) and the map
F(x) whose zero set is the conservative manifold M. For constant J and R it also
carries the exact rational matrices of these maps (:class:`LinearMaps`), which is
what the exact proofs and the fast numerics use.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import flint
import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.matrices import DomainMatrix
from sympy.polys.polyerrors import CoercionFailed

from phverify.core.factor import DissipationFactor, rational_rows_times
from phverify.core.model import PHSystem
from phverify.core.modp import (
    UnluckyPrime,
    exact_rank,
    inverse_mod_p,
    is_zero,
    rank_lower_bound,
    reduce_mod_p,
)
from phverify.core.qq import (
    block_diagonal,
    det_qq,
    linear_forms,
    mul_qq,
    qq,
    quadratic_form,
    quadratic_value_qq,
    scaled_rows,
    solve_qq,
)


class _FromMatrices:
    """The value a linear scheme gives for a symbolic map that is made from its exact matrices on
    first use (:data:`FROM_MATRICES`): at n = 160 the step's n linear forms and the dissipation's
    (n + m)^2-term quadratic form take seconds to build, and only small models show them."""

    def __repr__(self) -> str:
        return "FROM_MATRICES"


FROM_MATRICES = _FromMatrices()
LAZY_MAPS = ("next_state", "output", "dissipation", "manifold_map")


class _FromStep:
    """The value a scheme with sparse :class:`StepCoordinates` gives for a dense matrix of
    :class:`LinearMaps` that is made from the step on first use (:data:`FROM_STEP`): A, W and M's
    normal rows carry J_-^{-1}, whose exact entries at n = 1000 have about 900 digits each."""

    def __repr__(self) -> str:
        return "FROM_STEP"


FROM_STEP = _FromStep()
STEP_MAPS = ("A", "Bd", "Cy", "Dy", "W", "normal")
EXACT_DENSE_MAX = 120    # up to this order the dense maps are exact (rounded to floats for the numerics);
                         # beyond it the properties work in the step coordinates and the numerics in floats


@dataclass(frozen=True)
class StepCoordinates:
    """A linear step in coordinates v = (w, u) in which every map is sparse (no J_-^{-1}):
    x = X v, x+ = Xn v, y = Y v, dissipation = v^T D v, with (x, u) = (X v, u) a bijection.
    DDR (Proposition 7): w = J_-^{-1} x, X = [J_-, 0], Xn = [J_+, hB], Y = [B^T Q J_+, (h/2) B^T Q B],
    D = diag(h Q R Q, 0) (J_- and J_+ commute, so x^aut = J_-^{-1} J_+ x = J_+ w). Midpoint rule
    (Proposition 4): w = x_bar = (x + x+)/2, X = [J_-, -(h/2) B], Xn = [J_+, (h/2) B], Y = [B^T Q, 0],
    D = diag(h Q R Q, 0). The model's A, Bd, Cy, Dy, W are these maps written in (x, u)."""

    X: sp.Matrix
    Xn: sp.Matrix
    Y: sp.Matrix
    D: sp.Matrix
    variable: str            # what w is, for the evidence


def ddr_coordinates(system, h, Jm, Jp) -> StepCoordinates:
    """The DDR's StepCoordinates (see there)."""
    B, Q, R, n, m = system.B, system.Q, system.R, system.n, system.m
    BtQ = mul_qq(B.T, Q)
    return StepCoordinates(sp.Matrix.hstack(Jm, sp.zeros(n, m)), sp.Matrix.hstack(Jp, h * B),
                           sp.Matrix.hstack(mul_qq(BtQ, Jp), h / 2 * mul_qq(BtQ, B)),
                           block_diagonal(h * mul_qq(Q, R, Q), m), "w = J_-^{-1} x")


def midpoint_coordinates(system, h, Jm, Jp) -> StepCoordinates:
    """The implicit midpoint rule's StepCoordinates (see there)."""
    B, Q, R, m = system.B, system.Q, system.R, system.m
    return StepCoordinates(sp.Matrix.hstack(Jm, -h / 2 * B), sp.Matrix.hstack(Jp, h / 2 * B),
                           sp.Matrix.hstack(mul_qq(B.T, Q), sp.zeros(m, m)),
                           block_diagonal(h * mul_qq(Q, R, Q), m), "w = (x_k + x_{k+1}) / 2")


@dataclass(frozen=True)
class InputsModP:
    """D P = [top; bottom] and block = P^T D P = W_uu, reduced modulo p (P = S^{-1} [0; I])."""

    top: flint.nmod_mat
    bottom: flint.nmod_mat
    block: flint.nmod_mat


@dataclass(frozen=True, repr=False)
class LinearMaps:
    """Exact matrices: x+ = A x + Bd u, y = Cy x + Dy u, dissipation = z^T W z with
    z = (x, u), F(x) = Fx x, and ``normal`` (rational rows) with ker normal = M. ``coordinates``
    T and ``coordinate_gram`` T^T F^T F T, when the scheme knows them, let Assumption 8's constant
    be certified on sparse matrices (:mod:`phverify.certify.linear_constant`)."""

    A: sp.Matrix
    Bd: sp.Matrix
    Cy: sp.Matrix
    Dy: sp.Matrix
    W: sp.Matrix
    Fx: sp.Matrix
    normal: sp.Matrix | None
    det_J_minus: sp.Rational
    gram: sp.Matrix | None = None       # F^T F exactly, when F is not the factor G of R times a rational matrix
    coordinates: sp.Matrix | None = None        # invertible T, x = T w, F T sparse: J_- (DDR, midpoint)
    coordinate_gram: sp.Matrix | None = None    # T^T F^T F T exactly: Q R Q for the DDR and the midpoint rule
    step: StepCoordinates | None = None         # the step in sparse coordinates (DDR, midpoint)
    row_scales: tuple | None = None             # Fx = diag(row_scales) normal, when Fx is given FROM_MATRICES
    coordinate_normal: sp.Matrix | None = None  # normal T (sparse rows), when normal is given FROM_STEP

    def __post_init__(self) -> None:
        if self.__dict__.get("Fx") is FROM_MATRICES:
            if self.row_scales is None or self.__dict__.get("normal") is None:
                raise ValueError("Fx can be made from the matrices only with row_scales and normal")
            object.__delattr__(self, "Fx")          # made on first use by __getattr__
        from_step = frozenset(name for name in STEP_MAPS if self.__dict__.get(name) is FROM_STEP)
        if from_step and (self.step is None or self.coordinates is None):
            raise ValueError("dense maps can be made from the step only with step coordinates")
        if "normal" in from_step and self.coordinate_normal is None:
            raise ValueError("normal can be made from the step only with coordinate_normal")
        object.__setattr__(self, "_from_step", from_step)
        for name in from_step:
            object.__delattr__(self, name)          # made on first use by __getattr__

    def __getattr__(self, name: str):
        """A map given as FROM_MATRICES (Fx: diag(row_scales) normal, the square roots of the factor's
        pivots times rational rows, which only the symbolic F needs) or FROM_STEP (:meth:`_from_step_map`),
        made now, once."""
        if name == "Fx" and self.__dict__.get("row_scales") is not None:
            value = scaled_rows(self.row_scales, self.normal)
        elif name in STEP_MAPS and name in self.__dict__.get("_from_step", ()):
            value = self._from_step_map(name)
        else:
            raise AttributeError(f"'LinearMaps' object has no attribute '{name}'")
        object.__setattr__(self, name, value)
        return value

    def __repr__(self) -> str:
        """Which maps exist and which are still to be made (printing one must not make them: at
        n = 1000 each is an exact solve with ~900-digit entries)."""
        made = [name for name in ("A", "Bd", "Cy", "Dy", "W", "Fx", "normal") if name in self.__dict__]
        lazy = sorted(self.__dict__.get("_from_step", ())) + ([] if "Fx" in self.__dict__ else ["Fx"])
        return f"LinearMaps(det_J_minus={self.det_J_minus}, made={made}, to_be_made={lazy})"

    def _stepped(self) -> tuple[StepCoordinates, sp.Matrix]:
        """(step, coordinates T) of a LinearMaps that has them (every caller checks first)."""
        assert self.step is not None and self.coordinates is not None, "needs the step coordinates"
        return self.step, self.coordinates

    def _from_step_map(self, name: str) -> sp.Matrix:
        """A dense map written in (x, u) from the step coordinates, exactly: z = S v with S = [[X_w, X_u],
        [0, I]], so S^{-1} = [[X_w^{-1}, -X_w^{-1} X_u], [0, I]], [A Bd] = Xn S^{-1}, [Cy Dy] = Y S^{-1},
        W = S^{-T} D S^{-1} and normal = (normal T) X_w^{-1} (exact solves with X_w = T = J_-)."""
        C, T = self._stepped()
        n = T.rows
        Xu, Xn_w, Xn_u, Y_w, Y_u = C.X[:, n:], C.Xn[:, :n], C.Xn[:, n:], C.Y[:, :n], C.Y[:, n:]
        if name == "A":
            return solve_qq(T.T, Xn_w.T).T
        if name == "Bd":
            return Xn_u - mul_qq(Xn_w, self._solved_inputs) if Xu.cols else Xn_u
        if name == "Cy":
            return solve_qq(T.T, Y_w.T).T
        if name == "Dy":
            return Y_u - mul_qq(self.Cy, Xu) if Xu.cols else Y_u
        if name == "normal":
            assert self.coordinate_normal is not None, "FROM_STEP normal needs coordinate_normal"
            return solve_qq(T.T, self.coordinate_normal.T).T
        inverse = solve_qq(T, sp.eye(n))
        S_inv = sp.Matrix.vstack(sp.Matrix.hstack(inverse, -self._solved_inputs),
                                 sp.Matrix.hstack(sp.zeros(Xu.cols, n), sp.eye(Xu.cols)))
        return mul_qq(S_inv.T, C.D, S_inv)

    @cached_property
    def _solved_inputs(self) -> sp.Matrix:
        """X_w^{-1} X_u (exact; m right-hand sides)."""
        C, T = self._stepped()
        return solve_qq(T, C.X[:, T.rows:])

    @cached_property
    def _input_columns(self) -> sp.Matrix:
        """S^{-1} [0; I] = [-X_w^{-1} X_u; I]: the step coordinates of a unit input at x = 0."""
        C, T = self._stepped()
        return sp.Matrix.vstack(-self._solved_inputs, sp.eye(C.X.cols - T.rows))

    @cached_property
    def dissipation_involves_input(self) -> bool:
        """Whether z^T W z involves u, i.e. the symmetric W has a non-zero u column; from the step when
        the dense W is not cheap: W [0; I] = S^{-T} D S^{-1} [0; I] vanishes iff D S^{-1} [0; I] does."""
        if self._dense_W:
            W, n = self.W, self.W.rows - self.Dy.cols           # n + m rows, m inputs
            return any(W[i, j] + W[j, i] != 0 for i in range(n, W.rows) for j in range(W.cols))
        reduced = self._inputs_mod_p
        if reduced is not None and not (is_zero(reduced.top) and is_zero(reduced.bottom)):
            return True             # an entry non-zero modulo p is non-zero over QQ
        return not mul_qq(self._stepped()[0].D, self._input_columns).is_zero_matrix

    def dissipation_input_block(self) -> sp.Matrix:
        """W's u-block W_uu, the dissipation at x = 0 as a form in u (exact): from the step when the
        dense W is not cheap, W_uu = P^T D P with P = S^{-1} [0; I]."""
        if self._dense_W:
            n = self.W.rows - self.Dy.cols
            return self.W[n:, n:]
        return self._input_block

    @property
    def _dense_W(self) -> bool:
        """Whether the dissipation's facts are read off the dense W (cheap, or already made)."""
        return self.dense_is_cheap or self.made("W")

    def input_block_is_definite(self) -> bool:
        """Whether W_uu (positive semidefinite, a principal block of W) is definite, i.e. has full rank
        m, decided exactly. Without the dense W, first modulo p: rank_p(W_uu) = m proves it (a reduction
        cannot raise a rank), at word-size cost where the exact block has ~900-digit entries at n = 1000;
        otherwise from the exact block (:func:`phverify.core.modp.exact_rank`)."""
        if not self._dense_W:
            reduced = self._inputs_mod_p
            if reduced is not None and rank_lower_bound(reduced.block) == reduced.block.nrows():
                return True
        W_uu = self.dissipation_input_block()
        return all(v.is_Rational for v in W_uu) and exact_rank(W_uu) == W_uu.rows

    @cached_property
    def coordinates_inverse_mod_p(self) -> flint.nmod_mat:
        """T^{-1} modulo p (T = X_w = J_-), once per LinearMaps: the input facts and the Krylov data of
        the step route share it. UnluckyPrime when p divides a denominator of T or det T."""
        return inverse_mod_p(self._stepped()[1])

    @cached_property
    def _inputs_mod_p(self) -> InputsModP | None:
        """D P and P^T D P modulo p, P = S^{-1} [0; I] = [-S_u; I] with S_u = X_w^{-1} X_u (T^{-1} modulo
        p applied to X_u); None when p divides a denominator or det T, or a map is not rational."""
        C, T = self._stepped()
        n = T.rows
        X_u = C.X[:, n:]
        try:
            top, bottom = reduce_mod_p(C.D[:n, n:]), reduce_mod_p(C.D[n:, n:])
            if X_u.is_zero_matrix:                              # the DDR: P = [0; I]
                return InputsModP(top, bottom, bottom)
            S_u = self.coordinates_inverse_mod_p * reduce_mod_p(X_u)
            top -= reduce_mod_p(C.D[:n, :n]) * S_u                  # (D P) by blocks
            bottom -= reduce_mod_p(C.D[n:, :n]) * S_u
        except (UnluckyPrime, CoercionFailed):
            return None
        return InputsModP(top, bottom, bottom - S_u.transpose() * top)

    @cached_property
    def _input_block(self) -> sp.Matrix:
        """P^T D P with P = S^{-1} [0; I] (see dissipation_input_block)."""
        P = self._input_columns
        return mul_qq(P.T, self._stepped()[0].D, P)

    @property
    def dense_from_step(self) -> bool:
        """Whether every dense map of the step (A, Bd, Cy, Dy, W) was given FROM_STEP, so that they are
        the step's maps written in (x, u) by construction."""
        return self.__dict__["_from_step"] >= {"A", "Bd", "Cy", "Dy", "W"}

    @property
    def dense_is_cheap(self) -> bool:
        """Whether the properties and the numerics use the exact dense maps: given densely, or made
        from the step up to EXACT_DENSE_MAX states. Otherwise they work in the step coordinates and
        the numerics in floats from a sparse LU of T (:func:`phverify.numeric.compile.float_maps`);
        a dense map asked for is still made exactly, only slowly."""
        return not self.__dict__["_from_step"] or self._stepped()[1].rows <= EXACT_DENSE_MAX

    def made(self, name: str) -> bool:
        """Whether the map ``name`` exists (given, or already made from the step or the matrices)."""
        return name in self.__dict__

    def exact_step(self, x: sp.Matrix, u: sp.Matrix) -> tuple[sp.Matrix, sp.Matrix, sp.Expr]:
        """(x+, y, dissipation) at one exact point (x, u): from the dense maps when they are cheap,
        else from v = S^{-1} (x, u) (one exact solve with T)."""
        z = sp.Matrix.vstack(x, u)
        if self.dense_is_cheap:
            return (mul_qq(sp.Matrix.hstack(self.A, self.Bd), z), mul_qq(sp.Matrix.hstack(self.Cy, self.Dy), z),
                    quadratic_value_qq(self.W, z))
        C, T = self._stepped()
        n = T.rows
        w = solve_qq(T, x - mul_qq(C.X[:, n:], u)) if C.X.cols > n else solve_qq(T, x)
        v = sp.Matrix.vstack(w, u)
        return mul_qq(C.Xn, v), mul_qq(C.Y, v), quadratic_value_qq(C.D, v)

    def F_latex(self, variables, limit: int = 8) -> str:
        """``latex_matrix`` of F(x) = Fx x, making Fx only when the column is short enough to be shown."""
        rows = self.Fx.rows if self.Fx_made else self.normal_rows
        return forms_latex(self.Fx, variables, limit) if rows <= limit else latex_matrix(sp.zeros(rows, 1), limit)

    @cached_property
    def step_agrees(self) -> bool:
        """Whether ``step`` is this model's step: [A Bd] S = Xn, [Cy Dy] S = Y and S^T W S = D exactly,
        S = [[X], [0, I]] with X's w-block the invertible ``coordinates`` (det J_- != 0). Sparse exact
        products, O(n^2) times the few non-zeros per column of S; the energy balance is proved in the
        step coordinates only then, else on the dense matrices."""
        C, T = self.step, self.coordinates
        if C is None or T is None or self.det_J_minus == 0 or C.X[:, :T.rows] != T:
            return False
        n, m = T.rows, C.X.cols - T.rows
        if self.dense_from_step:
            return True        # the dense maps are (made from) the step's: equal by construction
        S = _sparse(sp.Matrix.vstack(C.X, sp.Matrix.hstack(sp.zeros(m, n), sp.eye(m))))
        return (_sparse(sp.Matrix.hstack(self.A, self.Bd)) * S == _sparse(C.Xn)
                and _sparse(sp.Matrix.hstack(self.Cy, self.Dy)) * S == _sparse(C.Y)
                and S.transpose() * _sparse(self.W) * S == _sparse(C.D))

    @cached_property
    def gram_agrees(self) -> bool:
        """Whether ``coordinate_gram`` is T^T F^T F T for F = diag(row_scales) normal and T =
        ``coordinates``: (N T)^T diag(s^2) (N T) = G_T exactly (N T is sparse for the DDR and the
        midpoint rule: the factor's rational rows times Q). M's normal basis and Assumption 8's
        constant use the step coordinates only then."""
        T, G = self.coordinates, self.coordinate_gram
        if T is None or G is None or self.row_scales is None or self.det_J_minus == 0:
            return False
        if not self.has_normal:
            return False
        squares = [sp.sympify(s) ** 2 for s in self.row_scales]
        if not all(v.is_Rational for v in squares):
            return False
        NT = _sparse(self.coordinate_normal) if "normal" in self.__dict__["_from_step"] \
            else _sparse(self.normal) * _sparse(T)      # made from the step: normal T is coordinate_normal
        scaled = DomainMatrix.diag([QQ.from_sympy(v) for v in squares], QQ, (len(squares), len(squares)))
        return NT.transpose() * scaled.to_sparse() * NT == _sparse(G) if squares else G.is_zero_matrix

    @property
    def has_normal(self) -> bool:
        """Whether rational normal rows exist (given, or to be made from the step), without making them."""
        return "normal" in self.__dict__["_from_step"] or self.__dict__.get("normal") is not None

    @property
    def normal_rows(self) -> int:
        """How many rows F has (those of ``normal``, or of Fx when there are none), without making them."""
        if "normal" in self.__dict__["_from_step"]:
            assert self.coordinate_normal is not None, "FROM_STEP normal needs coordinate_normal"
            return self.coordinate_normal.rows
        return self.normal.rows if self.normal is not None else self.Fx.rows

    @property
    def Fx_made(self) -> bool:
        """Whether Fx exists as a sympy matrix (not still to be made from row_scales and normal)."""
        return "Fx" in self.__dict__


@dataclass(frozen=True)
class DiscreteModel:
    scheme: str
    system: PHSystem
    step: sp.Rational
    inputs: tuple
    J_minus: sp.Matrix
    J_plus: sp.Matrix
    det_J_minus: sp.Expr
    next_state: sp.Matrix
    output: sp.Matrix
    dissipation: sp.Expr
    manifold_map: sp.Matrix | None                   # None when R(x) has no symbolic factor
    factor: DissipationFactor | None
    linear: LinearMaps | None = None
    equations: list = field(default_factory=list)  # (label, LaTeX) for the report
    factor_problem: str | None = None              # why there is no factor (and so no F)
    aut: tuple = ()                                # implicit schemes: the symbols a of x^aut
    residual: sp.Matrix | None = None              # implicit schemes: r(x, a) = 0 defines a = x^aut(x)
    gradient: object = None                        # the discrete gradient (phverify.schemes.gradients), if any
    proposition_4: bool = False                    # the midpoint rule's dissipation (Proposition 4 decides)
    covered_by_theorem_9: bool = True              # False for schemes the paper's Theorems 9 and 15 do not treat
    known_failures: dict = field(default_factory=dict)   # property -> why the scheme's own construction fails it
    F_text: str = "R^(1/2) Q J_-^(-1)"             # F's matrix as the evidence names it (linear models)
    rounded: str | None = None                     # why the exact matrices are float roundings (None: exact)
    exact_under_rounding: tuple = ()               # properties whose verdict rests on exact structure only
    exact_dissipation_kernel: bool = False         # rounded W whose kernel the scheme made exact (ZOH)

    def __post_init__(self) -> None:
        lazy = [self.__dict__.get(name) is FROM_MATRICES for name in LAZY_MAPS]
        object.__setattr__(self, "_maps_from_matrices", all(lazy[:3]) and (lazy[3] or self.manifold_map is None))
        for name in LAZY_MAPS:
            if self.__dict__.get(name) is FROM_MATRICES:
                if self.linear is None:
                    raise ValueError(f"{name} can be made from the matrices only of a linear model")
                object.__delattr__(self, name)       # made on first use by __getattr__

    def __getattr__(self, name: str):
        """A map given as FROM_MATRICES, made from ``linear`` now (called only when the attribute is
        missing, i.e. once per map): x+ = [A Bd] z, y = [Cy Dy] z, d = z^T W z, F = Fx x, z = (x, u)."""
        L = self.__dict__.get("linear")
        if name not in LAZY_MAPS or L is None:
            raise AttributeError(f"'DiscreteModel' object has no attribute '{name}'")
        x = self.system.x
        z = sp.Matrix.vstack(x, sp.Matrix(self.inputs))
        value = {"next_state": lambda: linear_forms(sp.Matrix.hstack(L.A, L.Bd), z),
                 "output": lambda: linear_forms(sp.Matrix.hstack(L.Cy, L.Dy), z),
                 "dissipation": lambda: quadratic_form(L.W, z),
                 "manifold_map": lambda: linear_forms(L.Fx, x)}[name]()
        object.__setattr__(self, name, value)
        return value

    @property
    def maps_from_matrices(self) -> bool:
        """Whether the scheme gave every symbolic map as FROM_MATRICES: then they are the forms of
        ``linear``'s matrices by construction (a copy made by ``dataclasses.replace`` passes the maps
        themselves, so it is compared like a scheme of one's own)."""
        return self.__dict__["_maps_from_matrices"]

    @property
    def has_manifold_map(self) -> bool:
        """Whether the model has an F, without making a lazy one (given as FROM_MATRICES)."""
        return self.__dict__.get("manifold_map", FROM_MATRICES) is not None

    @property
    def implicit(self) -> bool:
        """True when the step is given by a residual r(x, a) = 0 (no closed-form next state):
        next_state, output and stage cost are then expressions in (a, u), the dissipation
        and F in (x, a)."""
        return self.residual is not None

    @property
    def theorems_apply(self) -> bool:
        """The paper's Theorems 9 and 15 are proved for quadratic H (Proposition 7's DDR), and for
        the schemes the paper treats (not e.g. Gauss collocation or explicit Euler)."""
        return self.covered_by_theorem_9 and self.system.is_quadratic and not self.implicit

    @property
    def factor_description(self) -> str:
        return self.factor.description if self.factor else f"none ({self.factor_problem})"

    @property
    def states(self) -> tuple:
        return self.system.states

    @property
    def n(self) -> int:
        return self.system.n

    @property
    def m(self) -> int:
        return self.system.m

    @property
    def u(self) -> sp.Matrix:
        return sp.Matrix(self.inputs)

    @property
    def dissipation_depends_on_input(self) -> bool:
        """False for DDR (the dissipated energy h||F(x_k)||^2 does not involve u_k), True for
        the midpoint rule: the fact that decides between Theorem 9 and Proposition 4."""
        if self.linear is not None:     # z^T W z involves u iff the symmetric W has a non-zero u row
            return self.linear.dissipation_involves_input
        return bool(self.dissipation.free_symbols & set(self.inputs))

    @property
    def stage_cost(self) -> sp.Expr:
        """l(x, u) = h u^T y (the supplied energy over one step)."""
        return self.step * (self.u.T * self.output)[0, 0]

    def hamiltonian(self, x: sp.Matrix | None = None) -> sp.Expr:
        return self.system.hamiltonian(x)

    def stage_cost_matrix(self) -> sp.Matrix:
        """Symmetric S with l(x, u) = z^T S z, z = (x, u) (linear models only)."""
        L, n, m = self.linear, self.n, self.m
        assert L is not None, "stage_cost_matrix needs a linear model"
        E = self.step * sp.Matrix.vstack(sp.zeros(n, n + m), sp.Matrix.hstack(L.Cy, L.Dy))   # l = z^T E z
        return (E + E.T) / 2


def step_maps(system: PHSystem, step: StepCoordinates, J_minus: sp.Matrix, factor: DissipationFactor | None) \
        -> LinearMaps:
    """The LinearMaps of a linear scheme given by its sparse step coordinates with T = J_- (the DDR and
    the midpoint rule): every dense map FROM_STEP (made exactly when first asked for), F T = G Q
    (F = R^{1/2} Q J_-^{-1} with R = G^T G), so T^T F^T F T = Q R Q and M's normal rows in the
    coordinates are the factor's rational rows times Q: sparse, with no J_-^{-1}."""
    Q, R = system.Q, system.R
    assert Q is not None, "a linear scheme's system has a quadratic H"
    gram = mul_qq(Q, R, Q)
    if factor is not None and factor.rational_rows is not None:
        return LinearMaps(FROM_STEP, FROM_STEP, FROM_STEP, FROM_STEP, FROM_STEP, FROM_MATRICES, FROM_STEP,
                          det_qq(J_minus), coordinates=J_minus, coordinate_gram=gram, step=step,
                          row_scales=factor.row_scales, coordinate_normal=rational_rows_times(factor, Q))
    QJi = solve_qq(J_minus.T, Q.T).T           # Q J_-^{-1} (Q symmetric)
    Fx = factor.G * QJi if factor is not None else sp.zeros(0, system.n)
    return LinearMaps(FROM_STEP, FROM_STEP, FROM_STEP, FROM_STEP, FROM_STEP, Fx, None, det_qq(J_minus),
                      coordinates=J_minus, coordinate_gram=gram, step=step)


def _sparse(M: sp.Matrix) -> DomainMatrix:
    """M over QQ in sparse form (products cost what their non-zeros cost)."""
    return qq(M).to_sparse()


def input_symbols(m: int) -> tuple:
    return tuple(sp.Symbol(f"u{i + 1}" if m > 1 else "u", real=True) for i in range(m))


def exact_step(step) -> sp.Rational:
    """The step size h as an exact positive rational."""
    from phverify.core.errors import DeclarationError
    from phverify.core.qq import to_exact
    try:
        h = to_exact(step)
    except TypeError as err:
        raise DeclarationError(f"step is {err}, not a number", "give step=1 or --step 0.1") from None
    if not (h.is_Rational and h > 0):
        raise DeclarationError(f"step h = {step!r} must be a positive number", "give step=1 or --step 0.1")
    return h


def j_minus_plus(system: PHSystem, h: sp.Rational) -> tuple[sp.Matrix, sp.Matrix]:
    """J_-(x) = I - (h/2) K(x) Q and J_+(x) = I + (h/2) K(x) Q with K = J - R."""
    KQ = (system.J - system.R) * system.Q
    eye = sp.eye(system.n)
    return eye - h / 2 * KQ, eye + h / 2 * KQ


def exact_inverse(Jm: sp.Matrix) -> tuple[sp.Matrix, sp.Rational]:
    """J_-^{-1} and det J_- of a constant rational J_-, in exact QQ arithmetic
    (fraction-free elimination for the inverse, sparse exact LU for the determinant)."""
    from phverify.core.qq import inverse_det_qq
    return inverse_det_qq(Jm)


def forms_latex(M: sp.Matrix, variables, limit: int = 8) -> str:
    """``latex_matrix`` of the column of linear forms M v, without building the forms when the
    column is too long to be shown."""
    if M.rows > limit:
        return latex_matrix(sp.zeros(M.rows, 1), limit)
    return latex_matrix(linear_forms(M, variables), limit)


def latex_matrix(M: sp.Matrix, limit: int = 8) -> str:
    if M.rows > limit or M.cols > limit:
        return rf"\text{{({M.rows}\times{M.cols} matrix, not shown)}}"
    return sp.latex(M)


def latex_map(L: LinearMaps, name: str, shape: tuple[int, int], limit: int = 8) -> str:
    """``latex_matrix`` of the map ``name`` of L (of the given shape), made only when it is shown."""
    if shape[0] > limit or shape[1] > limit:
        return rf"\text{{({shape[0]}\times{shape[1]} matrix, not shown)}}"
    return sp.latex(getattr(L, name))


def output_latex(L: LinearMaps, variables, limit: int = 8) -> str:
    """``forms_latex`` of y = [Cy Dy] z, made only when shown: up to ``limit`` outputs, and, beyond
    EXACT_DENSE_MAX states (forms of that many terms with coefficients of hundreds of digits), not at all."""
    rows = L.step.Y.rows if L.step is not None else L.Cy.rows
    if rows > limit or not L.dense_is_cheap:
        return latex_matrix(sp.zeros(rows, 1), 0 if rows <= limit else limit)
    return forms_latex(sp.Matrix.hstack(L.Cy, L.Dy), variables, limit)
