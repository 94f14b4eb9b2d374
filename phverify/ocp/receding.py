"""The receding-horizon loop of energy-optimal MPC on a discrete model (the paper's stated future
work; economic MPC in the sense of Grüne 2013):

    at closed-loop time k, from x_k: minimise sum_{j<N} l(z_j, v_j) s.t. z_{j+1} = f(z_j, v_j),
    z_0 = x_k, the input and state bounds, and z_N = x_s ("equality") or nothing ("none");
    apply u_k = v_0 and step the same model, x_{k+1} = f(x_k, u_k), for k = 0 .. K-1.

One :class:`TransitionOCP` is built per horizon N and re-posed from each x_k (only its bounds
change); each step starts from the previous solution shifted by one step and closed with the
steady input u_s (admissible for "equality": the shifted solution stays feasible, which is
why recursive feasibility holds), plus, for a nonlinear model, the straight-line and zero
starts. A linear model's OCP with "equality" is the structured QP (a global optimum); with
"none" it is qrqp on the convex form H(z_N) + sum d (TransitionOCP._convex_qp), IPOPT as fallback.

Numbers only: the verdicts are :mod:`phverify.properties.closed_loop`'s.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from phverify.core.model import MPCProblem
from phverify.numeric.compile import NumericModel, batch
from phverify.ocp import starts
from phverify.ocp.linear_qp import INACCURATE
from phverify.ocp.solution import OCPSolution
from phverify.ocp.transcription import MultiStart, TransitionOCP, best_of, energy_lower_bound


@dataclass
class ClosedLoopRun:
    """The closed loop of one horizon N: states x_0..x_k (k <= K), inputs u_0..u_{k-1}, and
    the stage costs l(x_j, u_j) actually paid. ``feasible`` is False when some step's OCP had no
    solution; the loop stops there and ``failure`` says where and why."""

    N: int
    x: np.ndarray
    u: np.ndarray
    stage_costs: np.ndarray
    dissipation: np.ndarray
    feasible: bool
    failure: str | None = None
    ocp_costs: list[float] = field(default_factory=list)   # each step's optimal OCP value
    solves: int = 0
    solve_seconds: float = 0.0

    @property
    def cost(self) -> float:
        """J_cl(K) = sum_k l(x_k, u_k), exactly rounded."""
        return math.fsum(self.stage_costs)

    @property
    def steps(self) -> int:
        return self.u.shape[0]


def receding_horizon(compiled: NumericModel, mpc: MPCProblem, N: int, target: np.ndarray, u_s: np.ndarray,
                     engine: str | None = None, progress=None) -> ClosedLoopRun:
    """Run the loop for ``mpc.steps`` steps with horizon N towards x_s = ``target`` (steady input
    ``u_s``); ``mpc`` carries the bounds, x_0 and the terminal condition."""
    n, m = compiled.model.n, compiled.model.m
    free = mpc.terminal == "none"
    x = np.asarray(mpc.x0, dtype=float)
    ocp = TransitionOCP(compiled, mpc.as_transition(mpc.x0, tuple(target)), N, x0=x, xN=target, engine=engine,
                        free_end=free)
    xs: list[np.ndarray] = [x]
    us: list[np.ndarray] = []
    costs: list[float] = []
    diss: list[float] = []
    values: list[float] = []
    previous: OCPSolution | None = None
    began, solves = time.perf_counter(), 0
    for k in range(mpc.steps):
        if progress and k % 10 == 0:
            progress(f"{compiled.model.scheme}: MPC N = {N}, step {k}/{mpc.steps}")
        ocp.restart_from(x)
        solve = _step(ocp, compiled, previous, target, u_s)
        solves += len(solve.attempts)
        if not solve.best.success:
            found = "no accurate solution" if INACCURATE in solve.best.status else "no solution"
            return _run(N, xs, us, costs, diss, values, solves, began, n, m,
                        f"the OCP at closed-loop step k = {k} (x_k = {np.round(x, 6).tolist()}) has {found}: "
                        f"{solve.best.status}")
        previous = solve.best
        u = previous.u[0]
        values.append(previous.cost)
        costs.append(float(compiled.stage_cost(x, u)))
        diss.append(float(compiled.dissipation(x, u)))
        x = np.array(compiled.step(x, u)).ravel()
        xs.append(x)
        us.append(u)
    return _run(N, xs, us, costs, diss, values, solves, began, n, m, None)


def _run(N, xs, us, costs, diss, values, solves, began, n, m, failure) -> ClosedLoopRun:
    return ClosedLoopRun(N, np.array(xs).reshape(-1, n), np.array(us).reshape(-1, m), np.array(costs),
                         np.array(diss), failure is None, failure, values, solves, time.perf_counter() - began)


def _step(ocp: TransitionOCP, compiled: NumericModel, previous: OCPSolution | None, target, u_s) -> MultiStart:
    """The best start of one step's OCP: the shifted previous solution first, then (nonlinear
    models) the straight line and the zero start."""
    N, m = ocp.N, ocp.m
    guesses = []
    if previous is not None:
        tail = np.array(compiled.step(previous.x[-1], u_s)).ravel()
        guesses.append(("shifted", (np.vstack([previous.x[1:], tail]), np.vstack([previous.u[1:], u_s[None, :]]))))
    if previous is None or compiled.model.linear is None:
        guesses += [("straight-line", starts.straight_line(N, ocp.x0, target, m)),
                    ("zero", starts.zero(N, ocp.x0, target, m))]
    return best_of(ocp, guesses, -math.inf)


def open_loop_reference(compiled: NumericModel, mpc: MPCProblem, run: ClosedLoopRun,
                        engine: str | None = None) -> MultiStart:
    """V_K: the optimal open-loop transition x_0 -> x_K in the same K steps under the same bounds
    (the best of the closed-loop trajectory itself, the straight line and the zero start; a global
    optimum for a linear model)."""
    K = run.steps
    x0, xK = run.x[0], run.x[-1]
    ocp = TransitionOCP(compiled, mpc.as_transition(tuple(x0), tuple(xK)), K, x0=x0, xN=xK, engine=engine)
    guesses = [("closed-loop", (run.x.copy(), run.u.copy())),
               ("straight-line", starts.straight_line(K, x0, xK, ocp.m)), ("zero", starts.zero(K, x0, xK, ocp.m))]
    return best_of(ocp, guesses, energy_lower_bound(compiled, x0, xK))


def energy_identity_residual(compiled: NumericModel, run: ClosedLoopRun) -> float:
    """|J_cl - (H(x_K) - H(x_0) + sum_k d(x_k, u_k))| relative to the sizes involved (the discrete
    energy balance summed along the closed loop)."""
    if run.steps == 0:
        return 0.0
    H = batch(compiled.H, run.x[[0, -1]]).ravel()
    rhs = float(H[1] - H[0]) + math.fsum(run.dissipation)
    return abs(run.cost - rhs) / (1 + abs(run.cost) + abs(rhs))


UNIQUENESS_TOLERANCE = 1e-9   # relative: eigenvalues of the reduced Hessian below this times the largest are zero


def first_input_unique(model, N: int, terminal: str) -> bool | None:
    """Whether a linear model's OCP of horizon N has a unique optimal first input v_0, ignoring the
    input bounds: the cost is a quadratic form in the inputs V = (v_0, ..., v_{N-1}) (states
    z_k = A^k x_k + sum_{j<k} A^(k-1-j) Bd v_j); on the inputs that keep z_N fixed ("equality") or on
    all of them ("none") its Hessian is PSD, and v_0 is unique unless a direction of its kernel moves
    v_0. None for a nonlinear model (no such test here)."""
    L = model.linear
    if L is None:
        return None
    A, Bd = np.array(L.A, dtype=float), np.array(L.Bd, dtype=float)
    S = np.array(model.stage_cost_matrix(), dtype=float)
    n, m = Bd.shape
    reach = np.zeros((n, m * N))          # z_k as a map of V (x_k = 0: only the quadratic part matters)
    hessian = np.zeros((m * N, m * N))
    for k in range(N):
        T = np.vstack([reach, np.eye(m * N)[k * m:(k + 1) * m]])      # V -> (z_k, v_k)
        hessian += 2 * T.T @ S @ T
        reach = A @ reach
        reach[:, k * m:(k + 1) * m] += Bd
    basis = np.eye(m * N)
    if terminal == "equality":            # the inputs that leave z_N where it is
        _, sv, vt = np.linalg.svd(reach)
        rank = int(np.sum(sv > 1e-12 * max(1.0, sv.max(initial=0.0))))
        basis = vt[rank:].T
        if basis.shape[1] == 0:
            return True
    reduced = basis.T @ hessian @ basis
    values, vectors = np.linalg.eigh((reduced + reduced.T) / 2)
    flat = values <= UNIQUENESS_TOLERANCE * max(1.0, float(np.abs(values).max(initial=0.0)))
    moves = basis[:m] @ vectors[:, flat]
    return not bool(flat.any()) or float(np.abs(moves).max(initial=0.0)) <= 1e-9
