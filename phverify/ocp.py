"""The discrete-time energy-optimal transition problem (paper, DT-OCP):

    min sum_{k<N} l(x_k, u_k)  s.t.  x_{k+1} = f(x_k, u_k),  x_0 = x0,  x_N = xN,  |u_k| <= u_max.

Transcribed once per model and horizon with the scheme's CasADi Functions mapped over
the horizon (``Function.map``), states and inputs as decision variables (multiple
shooting), solved by IPOPT. A :class:`TransitionOCP` is built once and solved from
several initial guesses; every :class:`OCPSolution` carries the solver's verdict.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import DeclarationError
from .model import TransitionProblem
from .numeric import CompiledModel

IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-10,
                 "ipopt.acceptable_tol": 1e-8, "ipopt.max_iter": 3000}
LINEAR_QP_OPTIONS = {"ipopt.hessian_constant": "yes", "ipopt.jac_c_constant": "yes", "ipopt.jac_d_constant": "yes"}


@dataclass
class OCPSolution:
    x: np.ndarray          # (N + 1, n)
    u: np.ndarray          # (N, m)
    cost: float
    status: str            # IPOPT's return status
    success: bool
    iterations: int
    constraint_violation: float
    seconds: float
    start: str = "cold"

    @property
    def horizon(self) -> int:
        return self.u.shape[0]

    def summary(self) -> dict:
        return {"N": self.horizon, "cost": self.cost, "status": self.status, "success": self.success,
                "iterations": self.iterations, "constraint_violation": self.constraint_violation,
                "start": self.start}   # wall time is reported in the run section, not here (reproducibility)


class TransitionOCP:
    """DT-OCP for one compiled model, one problem and one horizon N."""

    def __init__(self, compiled: CompiledModel, problem: TransitionProblem, N: int, timeout: float | None = None,
                 x0=None, xN=None):
        self.compiled, self.N = compiled, N
        n, m = compiled.model.n, compiled.model.m
        self.n, self.m = n, m
        X = ca.MX.sym("X", n, N + 1)
        U = ca.MX.sym("U", m, N)
        step = compiled.step.map(N, "serial")
        stage = compiled.stage_cost.map(N, "serial")
        defects = X[:, 1:] - step(X[:, :-1], U)
        cost = ca.sum2(stage(X[:, :-1], U))
        w = ca.vertcat(ca.vec(X), ca.vec(U))
        options = dict(IPOPT_OPTIONS, expand=compiled.model.linear is None)
        if compiled.model.linear is not None:   # a QP: constant Hessian and Jacobians
            options.update(LINEAR_QP_OPTIONS)
        if timeout:
            options["ipopt.max_wall_time"] = float(timeout)
        self.solver = ca.nlpsol("dtocp", "ipopt", {"x": w, "f": cost, "g": ca.vec(defects)}, options)
        start = np.asarray(problem.x0 if x0 is None else x0, dtype=float)
        end = np.asarray(problem.xN if xN is None else xN, dtype=float)
        self.x0, self.xN = start, end
        state_bound = problem.x_max if problem.x_max is not None else np.inf
        lbx = np.full((n, N + 1), -state_bound)
        ubx = np.full((n, N + 1), state_bound)
        lbx[:, 0] = ubx[:, 0] = start
        lbx[:, N] = ubx[:, N] = end
        bound = problem.u_max if problem.u_max is not None else np.inf
        self.lbw = np.concatenate([lbx.ravel(order="F"), np.full(m * N, -bound)])
        self.ubw = np.concatenate([ubx.ravel(order="F"), np.full(m * N, bound)])
        self.ng = n * N

    def cold_start(self) -> tuple[np.ndarray, np.ndarray]:
        """States on the straight line from x0 to xN, zero input."""
        s = np.linspace(0, 1, self.N + 1)[:, None]
        return (1 - s) * self.x0 + s * self.xN, np.zeros((self.N, self.m))

    def solve(self, guess: tuple[np.ndarray, np.ndarray] | None = None, start: str = "cold") -> OCPSolution:
        X0, U0 = guess if guess is not None else self.cold_start()
        X0 = X0.copy()
        X0[0], X0[-1] = self.x0, self.xN
        w0 = np.concatenate([X0.T.ravel(order="F"), np.clip(U0.T.ravel(order="F"), self.lbw[-self.m * self.N:],
                                                                    self.ubw[-self.m * self.N:])])
        t = time.perf_counter()
        sol = self.solver(x0=w0, lbx=self.lbw, ubx=self.ubw, lbg=np.zeros(self.ng), ubg=np.zeros(self.ng))
        seconds = time.perf_counter() - t
        stats = self.solver.stats()
        w = np.array(sol["x"]).ravel()
        nx = self.n * (self.N + 1)
        x = w[:nx].reshape(self.N + 1, self.n)
        u = w[nx:].reshape(self.N, self.m)
        violation = float(np.max(np.abs(np.array(sol["g"])))) if self.ng else 0.0
        return OCPSolution(x, u, float(sol["f"]), stats["return_status"], bool(stats["success"]),
                           int(stats.get("iter_count", -1)), violation, seconds, start)


class UnreachableError(DeclarationError):
    """x_N cannot be reached from x_0 within the horizon under the input bound."""


def check_reachable(model, problem: TransitionProblem, N: int) -> None:
    """Linear models: decide x_N in reach(x_0, N, |u| <= u_max) by an LP (HiGHS) on the
    dynamics x_{k+1} = A x_k + Bd u_k; raise :class:`UnreachableError` when infeasible."""
    import scipy.optimize as so
    import scipy.sparse as sps
    L = model.linear
    if L is None:
        return
    A = np.array(L.A, dtype=float)
    Bd = np.array(L.Bd, dtype=float)
    n, m = A.shape[0], Bd.shape[1]
    # variables: x_0..x_N (n(N+1)), u_0..u_{N-1} (mN); rows: x_{k+1} - A x_k - Bd u_k = 0
    I = sps.identity(n, format="csr")
    shift = sps.diags([1.0] * N, 1, shape=(N, N + 1), format="csr")
    keep = sps.diags([1.0] * N, 0, shape=(N, N + 1), format="csr")
    dyn = sps.kron(shift, I) - sps.kron(keep, sps.csr_matrix(A))
    inputs = -sps.kron(sps.identity(N), sps.csr_matrix(Bd))
    A_eq = sps.hstack([dyn, inputs]).tocsr()
    b_eq = np.zeros(n * N)
    ub = problem.u_max if problem.u_max is not None else None
    xb = problem.x_max
    bounds = [(v, v) for v in problem.x0] + [(-xb if xb else None, xb)] * (n * (N - 1)) + [(v, v) for v in problem.xN] \
        + [(-ub if ub else None, ub)] * (m * N)
    res = so.linprog(np.zeros(A_eq.shape[1]), A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs")
    if res.status == 2:
        raise UnreachableError(f"x_N = {list(problem.xN)} cannot be reached from x_0 = {list(problem.x0)} in "
                               f"{N} steps of the {model.scheme} model with |u| <= {problem.u_max}"
                               + (f" and |x| <= {problem.x_max}" if problem.x_max else ""),
                               "raise u_max, lengthen the horizons or choose a reachable x_N")


def solve_ocp(model, problem: TransitionProblem, horizon: int, guess=None, timeout: float | None = None) -> OCPSolution:
    """Solve the DT-OCP of ``model`` (a DiscreteModel) for one horizon from a cold start or ``guess``."""
    compiled = model if isinstance(model, CompiledModel) else CompiledModel(model)
    return TransitionOCP(compiled, problem, horizon, timeout).solve(guess)


def steady_input(compiled: CompiledModel, x: np.ndarray) -> np.ndarray:
    """The input u minimising ||f(x, u) - x|| (f is affine in u for both schemes)."""
    m = compiled.model.m
    f0 = np.array(compiled.step(x, np.zeros(m))).ravel()
    cols = [np.array(compiled.step(x, e)).ravel() - f0 for e in np.eye(m)]
    u, *_ = np.linalg.lstsq(np.column_stack(cols), x - f0, rcond=None)
    return u


def extend_through_turnpike(compiled: CompiledModel, previous: OCPSolution, N: int, distance) -> tuple:
    """Turnpike-aware continuation: hold the previous solution at its point nearest M
    for the N - N_prev extra steps (a longer horizon may rest at a steady state)."""
    extra = N - previous.horizon
    k = int(np.argmin(distance(previous.x[1:-1]))) + 1 if previous.horizon > 1 else 0
    x_rest = previous.x[k]
    u_rest = steady_input(compiled, x_rest)
    X = np.vstack([previous.x[:k + 1], np.repeat(x_rest[None], extra, axis=0), previous.x[k + 1:]])
    U = np.vstack([previous.u[:k], np.repeat(u_rest[None], extra, axis=0), previous.u[k:]])
    return X, U


def manifold_bridge(ocp: TransitionOCP, project) -> tuple:
    """Go straight to the point of M nearest x0 in a quarter of the horizon, rest, then go to xN."""
    N = ocp.N
    rest = project(ocp.x0[None])[0]
    knots = [0, N / 4, 3 * N / 4, N]
    points = np.array([ocp.x0, rest, rest, ocp.xN])
    k = np.arange(N + 1)
    X = np.column_stack([np.interp(k, knots, points[:, i]) for i in range(ocp.n)])
    return X, np.zeros((N, ocp.m))
