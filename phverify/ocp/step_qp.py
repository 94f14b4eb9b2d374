"""The DT-OCP of a large linear model solved in its sparse step coordinates (no dense map):

    min  H(x_N) - H(x_0) + sum_{k<N} v_k^T D v_k,    v_k = (w_k, u_k),
    s.t. X v_0 = x0,  Xn v_k = X v_{k+1} (k < N - 1),  Xn v_{N-1} = xN,  |u_k,i| <= u_max,

with x_k = X v_k, x_{k+1} = Xn v_k and the dissipation v^T D v of the scheme's StepCoordinates
(phverify.core.discrete; the DDR: w = J_-^{-1} x, the midpoint rule: w = (x_k + x_{k+1}) / 2). The
energy balance turns the supplied energy sum_k l(x_k, u_k) into H(x_N) - H(x_0) + sum_k v_k^T D v_k,
so this is the DT-OCP of phverify.ocp.linear_qp in other variables; there the dynamics
x+ = A x + Bd u is dense in n (A = J_-^{-1} J_+), here every matrix is as sparse as J, R, Q, B.

The same method as linear_qp's: proximal Newton steps (rho on the primal and -rho on the dual
diagonal, the exact KKT residual on the right-hand side, so a fixed point is a KKT point of the
unregularised QP) on one factorisation while no input bound is active, else a Mehrotra
predictor-corrector loop with one factorisation per iteration. The KKT matrix is factored by
scipy's SuperLU in a symmetric minimum-degree order without pivoting: the proximal terms make it
quasi-definite, which every symmetric order factors (pivoting for size destroys that order: at
n = 1000, N = 40 it had not finished after ten minutes, against 0.5 s without). Where those proximal
steps stall or settle on an inaccurate point (an ill-conditioned transfer), a second pass takes
Newton steps on the KKT matrix without the multipliers' proximal term, factored by SuperLU with
partial pivoting in a COLAMD column order: backward stable, and about twice the fill (n = 1000,
N = 160: 67 million entries against 28 million). State bounds are not taken (x_k = X v_k is not a
box in v); :meth:`StepQP.refusal` says so.
"""
from __future__ import annotations

import time
from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sps
from scipy.sparse.linalg import LinearOperator, gmres, splu

from phverify.core.errors import UnsupportedError
from phverify.numeric.compile import sparse_floats
from phverify.ocp import interior_point as ipm
from phverify.ocp.interior_point import cost_error, judged, max_step
from phverify.ocp.solution import OCPSolution

FILL_TRIAL = 10              # the horizon whose factorisation measures the fill of longer ones
FILL_GROWTH = 1.5            # fill(N) <= fill(FILL_TRIAL) (N / FILL_TRIAL)^FILL_GROWTH (chain, n = 1000: 1.29)
FIRST_PASS_STEPS = 6         # proximal steps on the quasi-definite factors before the second pass takes over
SPARSE_PROXIMAL_STEPS = 40   # Newton steps of the second pass (without the multipliers' proximal term) at most
GMRES_TOLERANCE = 1e-15      # backward error of each Newton solve (GMRES corrects a factorisation that misses it)
GMRES_RESTART = 40
GMRES_CYCLES = 3
PRECONDITIONER_SHIFTS = (0.0, 1e3, 1e6)   # extra diagonal of the preconditioner, times rho, tried in turn
PRECONDITIONER_ACCURACY = 0.5             # relative residual on a probe above which its factors are useless
PIVOTED_FILL_RATIO = 2.5     # the pivoted LU's fill over the quasi-definite factors' (n = 1000: 1.9 to 2.4)
BYTES_PER_FACTOR_ENTRY = 24  # value and index of L and U, and the matrix and its copies beside them
LP_SECONDS = 5.0             # time limit of each HiGHS method in the feasibility LP (n = 40: milliseconds;
                             # n = 1000, N = 20: undecided after 60 s, so a longer limit buys nothing there)
FACTOR_BUDGET = 2**31        # bytes a horizon's factorisation may take (n = 1000, N = 160: about 1.6 GiB)


class NewtonSystem(NamedTuple):
    """One Newton step's matrix K, SuperLU factors of K or of its preconditioner and |K|_1 (the
    largest column sum, the scale of the backward error)."""

    K: sps.csc_matrix
    lu: Any
    norm: float


def uses_step_coordinates(model) -> bool:
    """Whether a linear model's DT-OCP goes to :class:`StepQP`: its maps come from sparse step
    coordinates and are not cheap to make dense (more than EXACT_DENSE_MAX states)."""
    L = getattr(model, "linear", None)
    return L is not None and getattr(L, "step", None) is not None and not L.dense_is_cheap


class StepQP:
    """Structured solver of a large linear model's DT-OCP in its step coordinates; build once, solve many."""

    def __init__(self, model):
        L = model.linear
        if L is None or L.step is None:
            raise UnsupportedError("the sparse step-coordinate QP needs a linear model with step coordinates "
                                   "(the DDR or the midpoint rule)", "use phverify.solve_ocp (IPOPT)")
        self.model = model
        self.X, self.Xn = sparse_floats(L.step.X), sparse_floats(L.step.Xn)
        D = sparse_floats(L.step.D)
        self.D = ((D + D.T) / 2).tocsr()
        self.Q = sparse_floats(model.system.Q)
        self.n, nv = self.X.shape
        self.m, self.nv = nv - self.n, nv
        self.G, self.support = _factor_rows(self.D)           # v^T D v = ||G v[support]||^2, without cancellation
        self.rho = ipm.PROXIMAL * max(1.0, 2 * float(np.abs(self.D).max()))
        self._constraints: dict[int, sps.csr_matrix] = {}
        self._hessians: dict[int, sps.csr_matrix] = {}
        self._fill: int | None = None
        self._proximal_pass_failed = False      # once it has, later solves go to the pivoted pass at once
        self.solutions: dict = {}

    # ---- structure -------------------------------------------------------------------------------------------
    def constraints(self, N: int) -> sps.csr_matrix:
        """C of C v = (x0, 0, ..., 0, xN): X v_0, Xn v_k - X v_{k+1}, Xn v_{N-1}; (N + 1) n rows."""
        if N not in self._constraints:
            blocks: list[list] = [[None] * N for _ in range(N + 1)]
            blocks[0][0] = self.X
            for k in range(N - 1):
                blocks[k + 1][k], blocks[k + 1][k + 1] = self.Xn, -self.X
            blocks[N][N - 1] = self.Xn
            if len(self._constraints) > 4:
                self._constraints.clear()
            self._constraints[N] = sps.bmat(blocks, format="csr")
        return self._constraints[N]

    def hessian(self, N: int) -> sps.csr_matrix:
        """2 D on each of the N stages: the Hessian of sum_k v_k^T D v_k."""
        if N not in self._hessians:
            if len(self._hessians) > 4:
                self._hessians.clear()
            self._hessians[N] = sps.block_diag([2 * self.D] * N, format="csr")
        return self._hessians[N]

    def kkt(self, N: int, diagonal: np.ndarray, shift: float) -> sps.csc_matrix:
        """[[2 D (per stage) + diag(diagonal), C^T], [C, -shift I]]."""
        C = self.constraints(N)
        H = self.hessian(N) + sps.diags(diagonal)
        return sps.bmat([[H, C.T], [C, -shift * sps.eye(C.shape[0])]], format="csc")

    def newton_system(self, N: int, diagonal: np.ndarray, dual_shift: float) -> NewtonSystem:
        """One Newton step's matrix K, with ``diagonal`` on the primal and -dual_shift I on the dual
        diagonal, and SuperLU factors: with a dual shift, of the quasi-definite preconditioner with
        -rho I there (it factors in any symmetric order without pivoting; see :meth:`_preconditioner`);
        without one, of K itself with partial pivoting (:meth:`pivoted`), or, where SuperLU finds K
        exactly singular, of the quasi-definite preconditioner again (GMRES then does what it can, and
        the end of the solve is judged as always)."""
        K = self.kkt(N, diagonal, dual_shift)
        norm = float(abs(K).sum(axis=0).max())
        if dual_shift > 0:
            return NewtonSystem(K, self._preconditioner(N, diagonal), norm)
        try:
            return NewtonSystem(K, self.pivoted(K), norm)
        except np.linalg.LinAlgError:
            return NewtonSystem(K, self._preconditioner(N, diagonal), norm)

    def _preconditioner(self, N: int, diagonal: np.ndarray):
        """SuperLU factors of the quasi-definite [[H + diag(diagonal) + delta, C^T], [C, -(rho + delta) I]]
        with the smallest delta in PRECONDITIONER_SHIFTS (relative to rho) whose factors solve it to
        PRECONDITIONER_ACCURACY on a probe: without pivoting a tiny rho can cancel to an exactly zero or
        useless pivot (a 3-state system with rank-1 R did). K itself is not changed, so the Newton steps'
        fixed points are not either; only GMRES's preconditioner is."""
        probe = np.random.default_rng(0).standard_normal(N * self.nv + self.constraints(N).shape[0])
        for shift in PRECONDITIONER_SHIFTS:
            delta = shift * self.rho
            P = self.kkt(N, diagonal + delta, self.rho + delta)
            try:
                lu = self.factor(P)
            except RuntimeError:          # SuperLU: "Factor is exactly singular"
                continue
            error = np.linalg.norm(probe - P @ lu.solve(probe))
            if np.isfinite(error) and error <= PRECONDITIONER_ACCURACY * np.linalg.norm(probe):
                return lu
        raise np.linalg.LinAlgError("no regularisation of the sparse KKT matrix factors accurately without pivoting")

    def factor(self, K: sps.csc_matrix):
        """SuperLU of the quasi-definite K in a symmetric minimum-degree order, no pivoting."""
        return splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})

    @staticmethod
    def pivoted(K: sps.csc_matrix):
        """SuperLU of K with partial pivoting in a COLAMD column order: backward stable for any
        non-singular K (the KKT matrix without the multipliers' proximal term is not quasi-definite)."""
        try:
            return splu(K, permc_spec="COLAMD")
        except RuntimeError as error:       # SuperLU: "Factor is exactly singular"
            raise np.linalg.LinAlgError(f"the sparse KKT matrix is singular ({error})") from error

    def factor_bytes(self, N: int) -> int:
        """Memory of horizon N's factorisations (the larger: the quasi-definite factors of the first
        pass or the pivoted LU of the second): measured at FILL_TRIAL (once per model), extrapolated
        with the exponent FILL_GROWTH (n = 1000 chain, N = 40 to 160: N^1.25 and N^1.42)."""
        if self._fill is None:
            trial, diagonal = FILL_TRIAL, np.full(FILL_TRIAL * self.nv, self.rho)
            quasi_definite = _entries(self.factor(self.kkt(trial, diagonal, self.rho)))
            try:
                pivoted = _entries(self.pivoted(self.kkt(trial, diagonal, 0.0)))
            except np.linalg.LinAlgError:    # singular at the trial horizon (N m < n leaves C rank-deficient)
                pivoted = int(PIVOTED_FILL_RATIO * quasi_definite)
            self._fill = max(quasi_definite, pivoted)
        return int(BYTES_PER_FACTOR_ENTRY * self._fill * max(1.0, N / FILL_TRIAL) ** FILL_GROWTH)

    @staticmethod
    def refusal(problem) -> str | None:
        """Why this solver cannot take the problem's bounds, or None."""
        if getattr(problem, "x_max", None) is not None:
            return ("the sparse step-coordinate QP takes input bounds only (a state bound |x_k| <= x_max is not "
                    "a box in the step coordinates)")
        if isinstance(problem.u_max, tuple):
            return "the sparse step-coordinate QP takes one bound for all inputs"
        return None

    def _take(self, problem) -> None:
        """Raise UnsupportedError with the :meth:`refusal` of the problem's bounds, if any."""
        why = self.refusal(problem)
        if why:
            raise UnsupportedError(why, "drop the state bound, or reduce the model to at most "
                                   "core.discrete.EXACT_DENSE_MAX states")

    def _right_hand_side(self, N: int, x0, xN) -> np.ndarray:
        """c of C v = c: (x0, 0, ..., 0, xN)."""
        c = np.zeros((N + 1) * self.n)
        c[:self.n], c[-self.n:] = x0, xN
        return c

    def feasible(self, problem, N: int) -> bool | None:
        """Whether x_N is reachable from x_0 in N steps under the input bound: the feasibility LP
        C v = (x0, 0, ..., 0, xN), |u_k,i| <= u_max in the step coordinates (HiGHS; as sparse as
        the QP, where transcription.reachable's LP on x_{k+1} = A x_k + Bd u_k is dense in n).
        HiGHS's dual simplex decides (True: a feasible v, False: the LP is infeasible) within
        LP_SECONDS; after that its interior-point method may still find a feasible v (True), but its
        "infeasible" is not taken: on the ill-conditioned midpoint chain of the tests it called a
        target infeasible that the simplex and the QP reach. None: undecided. State bounds are
        refused (:meth:`refusal`)."""
        simplex = self._lp_status(problem, N, "highs-ds")
        if simplex in (0, 2):
            return simplex == 0
        return True if self._lp_status(problem, N, "highs-ipm") == 0 else None

    def infeasible(self, problem, N: int) -> bool:
        """Whether the feasibility LP of :meth:`feasible` is decided infeasible: the dual simplex alone
        (the interior-point stage can only find a feasible v, which does not answer this)."""
        return self._lp_status(problem, N, "highs-ds") == 2

    def _lp_status(self, problem, N: int, method: str) -> int:
        """scipy's linprog status of the feasibility LP by ``method`` within LP_SECONDS (0: a feasible
        v, 2: infeasible, else undecided)."""
        import scipy.optimize as so
        self._take(problem)
        C, c = self.constraints(N), self._right_hand_side(N, problem.x0, problem.xN)
        ub = float(problem.u_max) if problem.u_max is not None else None
        stage = [(None, None)] * self.n + [(-ub if ub is not None else None, ub)] * self.m
        return so.linprog(np.zeros(C.shape[1]), A_eq=C, b_eq=c, bounds=stage * N, method=method,
                          options={"time_limit": LP_SECONDS}).status

    # ---- solve -----------------------------------------------------------------------------------------------
    def solve(self, problem, N: int, x0=None, xN=None, start: str = "structured",
              timeout: float | None = None) -> OCPSolution:
        """The optimum for horizon N (x0, xN default to the problem's), as LinearQP.solve."""
        self._take(problem)
        t0 = time.perf_counter()
        deadline = t0 + timeout if timeout else np.inf
        x0 = np.asarray(problem.x0 if x0 is None else x0, dtype=float)
        xN = np.asarray(problem.xN if xN is None else xN, dtype=float)
        ub = float(problem.u_max) if problem.u_max is not None else np.inf
        C, c = self.constraints(N), self._right_hand_side(N, x0, xN)
        bounded = np.zeros((N, self.nv), dtype=bool)
        bounded[:, self.n:] = np.isfinite(ub)
        bounded = bounded.ravel()
        v, y = np.zeros(N * self.nv), np.zeros(C.shape[0])
        v, y, iterations, converged, dual_shift = self._equality_phase(N, C, c, v, y, x0, xN, deadline)
        if time.perf_counter() > deadline:
            status = "Maximum_WallTime_Exceeded"
        elif np.abs(v[bounded]).max(initial=0.0) > ub:
            v, y, more, status = self._interior_point(N, C, c, v, y, bounded, ub, dual_shift, deadline)
            iterations += more
        else:
            status = "Solve_Succeeded" if converged else "Maximum_Iterations_Exceeded"
        return self._solution(N, C, c, v, y, ub, bounded, status, iterations, time.perf_counter() - t0, start)

    def _solution(self, N, C, c, v, y, ub, bounded, status, iterations, seconds, start) -> OCPSolution:
        V = v.reshape(N, self.nv)
        X = np.vstack([(self.X @ V.T).T, (self.Xn @ V[-1])[None]])
        U = np.ascontiguousarray(V[:, self.n:])
        defects = C @ v - c
        violation = float(np.abs(defects).max(initial=0.0))
        bound_violation = max(float(np.abs(v[bounded]).max(initial=0.0) - ub), 0.0) if np.isfinite(ub) else 0.0
        cost = self._cost(V, X[0], X[-1])
        scale = 1.0 + np.abs(X).max() + np.abs(U).max(initial=0.0)
        error = cost_error(y, defects)
        status, success = judged(status, violation, bound_violation, scale, cost, error)
        return OCPSolution(X, U, cost, status, success, iterations, max(violation, bound_violation), seconds,
                           start, engine="linear_qp", cost_error=error)

    def _cost(self, V: np.ndarray, x_first: np.ndarray, x_last: np.ndarray) -> float:
        """H(x_N) - H(x_0) + sum_k ||G v_k||^2: the supplied energy on the dynamics (the energy balance)."""
        dH = 0.5 * float(x_last @ (self.Q @ x_last)) - 0.5 * float(x_first @ (self.Q @ x_first))
        return dH + self._dissipation(V)

    def _dissipation(self, V: np.ndarray) -> float:
        """sum_k v_k^T D v_k as sum_k ||G v_k[support]||^2 (no cancellation) for the stages V (N, nv)."""
        return float(np.square(V[:, self.support] @ self.G.T).sum())

    def _residuals(self, N, C, c, v, y, z=None):
        """Gradient of the Lagrangian 2 D v + C^T y (+ z, the net bound multipliers) and C v - c."""
        rd = self.hessian(N) @ v + C.T @ y
        if z is not None:
            rd = rd + z
        return rd, C @ v - c

    def _newton(self, system: NewtonSystem, rd, rp):
        """Solve K d = -(rd, rp): GMRES on K preconditioned by the factorisation (the factors of a
        quasi-definite matrix without pivoting lose digits where rho is small; GMRES restores them in a
        few solves, where plain iterative refinement can diverge), until the backward error
        |r| / (|K| |d| + |rhs|) is below GMRES_TOLERANCE (a residual relative to |rhs| alone is
        unattainable where d is large)."""
        K, lu = system.K, system.lu
        rhs = -np.concatenate([rd, rp])
        d = lu.solve(rhs)
        r = rhs - K @ d
        target = GMRES_TOLERANCE * (system.norm * np.linalg.norm(d) + np.linalg.norm(rhs))
        if np.linalg.norm(r) > target:
            size = len(rhs)
            M = LinearOperator((size, size), matvec=lu.solve, dtype=float)
            correction, _ = gmres(K, r, M=M, rtol=target / np.linalg.norm(r), atol=0.0,
                                  restart=GMRES_RESTART, maxiter=GMRES_CYCLES)
            d = d + correction
        return d[:len(rd)], d[len(rd):]

    def _equality_phase(self, N, C, c, v, y, x0, xN, deadline):
        """The equality-constrained QP: proximal Newton steps with the multipliers' proximal term -rho I
        (as LinearQP's; each step one solve on the quasi-definite factorisation), and, when they stall
        or settle where the cost-error estimate refuses the point (an ill-conditioned transfer: the
        multipliers reach 10^4 on a chain driven at every tenth mass), Newton steps without it from
        where they ended, on the pivoted LU. A well-conditioned transfer settles in 3-4 proximal steps
        (n = 1000, m = 500); an ill-conditioned one had not in 40 (m = 50: 21 s at N = 160, against
        6 s from the pivoted LU), so the first pass gets FIRST_PASS_STEPS, and once it has failed on a
        model the later solves (longer horizons, Theorem 15's legs) start with the second: without the
        proximal term a step is an exact Newton step of the equality-constrained QP, which converges from
        any start. Returns (v, y, steps, converged, the dual shift of the last pass: the interior-point
        loop's too)."""
        total = 0
        passes = ((self.rho, FIRST_PASS_STEPS), (0.0, SPARSE_PROXIMAL_STEPS))
        for dual_shift, steps in passes[1:] if self._proximal_pass_failed else passes:
            system = self.newton_system(N, np.full(N * self.nv, self.rho), dual_shift)
            v, y, iterations, converged = self._proximal_steps(N, C, c, v, y, x0, xN, system, steps, deadline)
            total += iterations
            if (converged and self._accurate(N, C, c, v, y)) or time.perf_counter() > deadline:
                break
            self._proximal_pass_failed = True
        return v, y, total, converged, dual_shift

    def _accurate(self, N, C, c, v, y) -> bool:
        """Whether the cost-error estimate of the point (v, y) lets it stand (ocp.interior_point.judged)."""
        V = v.reshape(N, self.nv)
        cost = self._cost(V, self.X @ V[0], self.Xn @ V[-1])
        return not ipm.too_inaccurate(cost_error(y, C @ v - c), cost)

    def _proximal_steps(self, N, C, c, v, y, x0, xN, system: NewtonSystem, steps, deadline):
        """Proximal Newton steps from (v, y) until the last is negligible or the objective settled
        (as LinearQP's), at most ``steps``; after them converged only if the KKT residuals are small."""
        cost_scale = 1.0 + 0.5 * abs(float(x0 @ (self.Q @ x0))) + 0.5 * abs(float(xN @ (self.Q @ xN)))
        settled, previous = 0, np.inf
        for iteration in range(1, steps + 1):
            if time.perf_counter() > deadline:
                return v, y, iteration - 1, False
            dv, dy = self._newton(system, *self._residuals(N, C, c, v, y))
            v, y = v + dv, y + dy
            if np.abs(dv).max() <= ipm.STEP_TOLERANCE * (1.0 + np.abs(v).max()):
                return v, y, iteration, True
            value = self._dissipation(v.reshape(N, self.nv))
            settled = settled + 1 if abs(previous - value) <= ipm.COST_TOLERANCE * cost_scale else 0
            previous = value
            if settled >= 2:
                return v, y, iteration, True
        rd, rp = self._residuals(N, C, c, v, y)
        return v, y, steps, self._kkt_small(v, y, rd, rp)

    def _kkt_small(self, v, y, rd, rp) -> bool:
        """Both KKT residuals at the rounding level of the terms they sum (relative TOLERANCE)."""
        size = max(1.0, float(np.abs(self.X).max()), float(np.abs(self.Xn).max()))
        dual_scale = 1.0 + 2 * float(np.abs(self.D).max()) * np.abs(v).max() + np.abs(y).max(initial=0) * size
        primal_scale = 1.0 + np.abs(v).max() * size
        return bool(np.abs(rd).max() <= ipm.TOLERANCE * dual_scale and np.abs(rp).max() <= ipm.TOLERANCE * primal_scale)

    def _interior_point(self, N, C, c, v, y, bounded, ub, dual_shift, deadline):
        """Mehrotra predictor-corrector on the input bounds |u| <= ub (the components ``bounded`` of v), its
        Newton matrices with -dual_shift I on the dual diagonal (the equality phase's last pass)."""
        margin = 1e-2 * 2 * ub
        v = np.where(bounded, np.clip(v, -ub + margin, ub - margin), v)
        scale = 1.0 + 2 * float(np.abs(self.D).max()) * (1.0 + np.abs(v).max())
        zl = np.where(bounded, scale * 1e-2, 0.0)
        zu = zl.copy()
        sl = np.where(bounded, v + ub, 1.0)        # slacks are variables of their own (no cancellation at a bound)
        su = np.where(bounded, ub - v, 1.0)
        count = max(int(bounded.sum()), 1)
        status, iteration = "Maximum_Iterations_Exceeded", 0
        for iteration in range(1, ipm.MAX_ITERATIONS + 1):  # noqa: B007 (the count is read after the loop)
            if time.perf_counter() > deadline:
                status = "Maximum_WallTime_Exceeded"
                break
            rd, rp = self._residuals(N, C, c, v, y, zu - zl)
            gap = float((sl * zl)[bounded].sum() + (su * zu)[bounded].sum())
            cost_scale = 1.0 + self._dissipation(v.reshape(N, self.nv))
            if np.abs(rp).max() <= ipm.TOLERANCE * (1 + np.abs(v).max()) and np.abs(rd).max() <= ipm.TOLERANCE * scale \
                    and gap <= ipm.TOLERANCE * 1e-2 * cost_scale:
                status = "Solve_Succeeded"
                break
            sigma_diag = np.where(bounded, zl / sl + zu / su, 0.0)
            system = self.newton_system(N, sigma_diag + self.rho, dual_shift)

            def direction(target, corr_l, corr_u):
                b = np.where(bounded, (target - corr_l) / sl - zl - (target - corr_u) / su + zu, 0.0)
                dv, dy = self._newton(system, rd - b, rp)
                dzl = np.where(bounded, (target - corr_l - sl * zl - zl * dv) / sl, 0.0)
                dzu = np.where(bounded, (target - corr_u - su * zu + zu * dv) / su, 0.0)
                return dv, dy, dzl, dzu

            def lengths(dv, dzl, dzu):
                return (min(max_step(sl, dv, bounded), max_step(su, -dv, bounded)),
                        min(max_step(zl, dzl, bounded), max_step(zu, dzu, bounded)))

            zero = np.zeros_like(v)
            dv, dy, dzl, dzu = direction(0.0, zero, zero)
            ap, ad = lengths(dv, dzl, dzu)
            ap, ad = min(ap, 1.0), min(ad, 1.0)
            gap_affine = float(((sl + ap * dv) * (zl + ad * dzl))[bounded].sum()
                               + ((su - ap * dv) * (zu + ad * dzu))[bounded].sum())
            sigma = (gap_affine / gap) ** 3 if gap > 0 else 0.0
            dv, dy, dzl, dzu = direction(sigma * gap / count, dv * dzl, -dv * dzu)
            ap, ad = lengths(dv, dzl, dzu)
            ap, ad = min(1.0, ipm.FRACTION_TO_BOUNDARY * ap), min(1.0, ipm.FRACTION_TO_BOUNDARY * ad)
            v, y = v + ap * dv, y + ad * dy
            sl, su = np.where(bounded, sl + ap * dv, 1.0), np.where(bounded, su - ap * dv, 1.0)
            zl, zu = zl + ad * dzl, zu + ad * dzu
            if not np.abs(v).max() <= ipm.DIVERGING:
                status = ipm.DIVERGED
                break
        return v, y, iteration + 1, status


def _entries(lu) -> int:
    """Stored entries of SuperLU factors."""
    return int(lu.L.nnz + lu.U.nnz)


def _factor_rows(D: sps.csr_matrix) -> tuple[np.ndarray, np.ndarray]:
    """(G, support) with D = G^T G restricted to the rows and columns where D is non-zero (its
    eigen-decomposition there, eigenvalues below 1e-12 of the largest dropped): the dissipation
    ||G v[support]||^2 is a sum of squares, which does not cancel where v is large and G v small."""
    support = np.unique(D.nonzero()[0])
    if not len(support):
        return np.zeros((0, 0)), support
    block = D[support][:, support].toarray()
    lam, V = np.linalg.eigh((block + block.T) / 2)
    keep = lam > 1e-12 * max(1.0, float(np.abs(lam).max()))
    return np.sqrt(lam[keep])[:, None] * V[:, keep].T, support
