"""The discrete-time energy-optimal transition problem (paper, DT-OCP):

    min sum_{k<N} l(x_k, u_k)  s.t.  x_{k+1} = f(x_k, u_k),  x_0 = x0,  x_N = xN,  |u_k| <= u_max.

Transcribed once per model and horizon with the scheme's CasADi Functions mapped over
the horizon (``Function.map``), states and inputs as decision variables (multiple
shooting), solved by IPOPT. A :class:`TransitionOCP` is built once and solved from
several initial guesses; every :class:`OCPSolution` carries the solver's verdict.
"""
from __future__ import annotations

import math
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import NamedTuple

import casadi as ca
import numpy as np

from phverify.core.cache import RUN_CACHE
from phverify.core.errors import DeclarationError
from phverify.core.findings import vector_text
from phverify.core.model import TransitionProblem
from phverify.numeric.compile import CompiledModel, NumericModel, batch, float_maps
from phverify.ocp.linear_qp import settled, structured_attempt, structured_solver, uniform_bounds
from phverify.ocp.reachability import certified_spanning, certified_unreachable
from phverify.ocp.solution import OCPFailure, OCPSolution, advice
from phverify.ocp.step_qp import StepQP, uses_step_coordinates

# max_iter: a start not converged in 1000 iterations is reported unconverged. On cases/ and the five trust
# systems no best needed more than 539; with 3000 one start of the pendulum at N = 320 spent 7.7 s failing.
IPOPT_OPTIONS: dict[str, str | int | float] = {
    "ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-8,
    "ipopt.max_iter": 1000}
LINEAR_QP_OPTIONS = {"ipopt.hessian_constant": "yes", "ipopt.jac_c_constant": "yes", "ipopt.jac_d_constant": "yes"}


@contextmanager
def interruptible():
    """Ctrl-C during an IPOPT solve: CasADi catches the KeyboardInterrupt and returns
    'NonIpopt_Exception_Thrown' as if the solve had merely failed. Record the signal and
    raise KeyboardInterrupt after the solve returns, so the run stops (exit 130)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    interrupted = []

    def handler(signum, frame):
        interrupted.append(signum)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if interrupted:
        raise KeyboardInterrupt


ENGINES = ("ipopt", "fatrop")
ENGINE = "ipopt"   # the default engine of a nonlinear DT-OCP (or a linear one the structured QP cannot take)
FATROP_OPTIONS: dict[str, str | int | float] = {
    "fatrop.print_level": 0, "print_time": 0, "fatrop.tol": 1e-10, "fatrop.max_iter": 3000}


def interruptible_build(build):
    """``build()`` (CasADi constructing a solver: expanding the graph, generating derivatives in
    C++) in a helper thread while the main thread waits in short joins: Python's SIGINT handler
    runs only in the main thread between bytecodes, so a build in the main thread ignored Ctrl-C for
    up to 10 s on long horizons. CasADi releases the GIL while it builds, so the wait is answered at
    once; the process then exits with 130 at once (phverify.core.interrupts). Only when the command
    line asked for it; otherwise the build runs in the calling thread."""
    from phverify.core import interrupts
    if not interrupts.EXIT_ON_INTERRUPT or threading.current_thread() is not threading.main_thread():
        return build()
    outcome: dict = {}

    def run():
        try:
            outcome["value"] = build()
        except BaseException as err:   # handed to the main thread as it is
            outcome["error"] = err
    helper = threading.Thread(target=run, name="casadi-build", daemon=True)
    helper.start()
    try:
        while helper.is_alive():
            helper.join(0.05)
    except KeyboardInterrupt:             # the helper is still inside CasADi: exit before anything unwinds
        import os
        import sys
        print(interrupts.MESSAGE, file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(130)
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


def lean(f: ca.Function) -> ca.Function:
    """An SX Function with its common subexpressions eliminated (``ca.cse``): the same formulas, each
    shared subexpression computed once (a stage of Example 2: 86 instructions instead of 123), one
    per Function (RUN_CACHE.lean). Other Functions are returned as they are."""
    def build(f):
        if not f.is_a("SXFunction"):
            return f
        inputs = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
        outputs = [ca.cse(v) for v in f.call(inputs)]
        return ca.Function(f.name(), inputs, outputs, f.name_in(), f.name_out())
    return RUN_CACHE.lean.get(f, build)


def solver_label(engine: str) -> str:
    """How a finding names the solver that produced a solution."""
    return {"ipopt": "IPOPT", "linear_qp": "the structured QP"}.get(engine, engine)


class TransitionOCP:
    """DT-OCP for one compiled model, one problem and one horizon N.

    ``engine`` names the NLP solver: "ipopt" (the reference: states, then inputs, as decision
    variables) or "fatrop" (a structure-exploiting interior-point method: a Riccati recursion over
    the stages, with the variables declared stage by stage, x_0, u_0, x_1, u_1, ..., x_N, and each
    stage's dynamics constraint before its path constraints). The solver is built once and every
    start of the portfolio reuses it; ``x0``/``xN`` of a solve may differ from the construction's
    (they enter as bounds), which is what a receding-horizon loop needs."""

    def __init__(self, compiled: NumericModel, problem: TransitionProblem, N: int, timeout: float | None = None,
                 x0=None, xN=None, solver: str = "auto", engine: str | None = None, free_end: bool = False):
        """``solver``: "auto" solves a linear model's QP by its structure (phverify.ocp.linear_qp), falling
        back to the engine when that does not report success; "ipopt" always uses the engine.
        ``free_end``: no terminal condition (x_N free; ``xN`` then only shapes the cold start)."""
        if solver not in ("auto", "ipopt"):
            raise ValueError(f"solver must be 'auto' or 'ipopt', not {solver!r}")
        engine = engine or ENGINE
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, not {engine!r}")
        if engine == "fatrop" and timeout:
            raise DeclarationError("the fatrop engine has no wall-clock limit, so --timeout cannot be honoured",
                                   "drop --timeout or use --engine ipopt")
        self.compiled, self.N, self.engine = compiled, N, engine
        self.problem, self.timeout = problem, timeout
        n, m = compiled.model.n, compiled.model.m
        self.n, self.m = n, m
        self.implicit = bool(getattr(compiled.model, "implicit", False))
        self.by_stage = engine == "fatrop"
        if self.by_stage:
            w, cost, g, X, U = self._transcribe_by_stage(compiled, N)
            self.symbols: tuple | None = None
        else:
            X = ca.MX.sym("X", n, N + 1)
            U = ca.MX.sym("U", m, N)
            w, cost, g = self._transcribe(compiled, X, U, N)
            self.symbols = (X, U, w, cost, g)   # kept for second-stage problems on the same data
        self.options = self._engine_options(compiled, timeout)
        self._nlp = {"x": w, "f": cost, "g": g}
        self._solver = None                        # built on first use (a linear model may never need it)
        self.x0 = np.asarray(problem.x0 if x0 is None else x0, dtype=float)
        self.xN = np.asarray(problem.xN if xN is None else xN, dtype=float)
        self.free_end = free_end
        self.lbw, self.ubw = self.bounds(self.x0, None if free_end else self.xN)
        self.ng = int(g.numel())
        self.structured = (solver == "auto" and compiled.model.linear is not None and not self.implicit
                           and uniform_bounds(problem) and not free_end)
        self._structured_solution: OCPSolution | None = None
        # a linear model without terminal condition: the convex form of the same QP for qrqp (see _convex_qp)
        self.convex = solver == "auto" and compiled.model.linear is not None and not self.implicit and free_end
        self._qp = None

    def restart_from(self, x0) -> None:
        """Pose the same DT-OCP from another initial state (the receding-horizon loop's next x_k):
        only the bounds change, the built solver is reused."""
        self.x0 = np.asarray(x0, dtype=float)
        self.lbw, self.ubw = self.bounds(self.x0, None if self.free_end else self.xN)
        self._structured_solution = None

    def _engine_options(self, compiled, timeout) -> dict:
        N, n, m = self.N, self.n, self.m
        if self.engine == "fatrop":
            controls = m + (n if self.implicit else 0)      # an implicit scheme's x^aut_{k+1} is a stage control
            return dict(FATROP_OPTIONS, expand=True, structure_detection="manual", N=N, nx=[n] * (N + 1),
                        nu=[controls] * N + [0], ng=[n if self.implicit else 0] * N + [0],
                        equality=[True] * ((2 if self.implicit else 1) * n * N))
        options = dict(IPOPT_OPTIONS, expand=compiled.model.linear is None)
        if compiled.model.linear is not None:   # a QP: constant Hessian and Jacobians
            options.update(LINEAR_QP_OPTIONS)
        if timeout:
            options["ipopt.max_wall_time"] = float(timeout)
        return options

    @property
    def solver(self):
        """The engine's nlpsol of this DT-OCP, built on first access and shared through the run cache
        by every DT-OCP of the same stage Functions, horizon, engine and options: x_0, x_N and the
        bounds are arguments of a solve, not part of the solver, so the theorem-15 legs, the sweep's
        passes and two cases of one model (Example 2 with and without its state box) build it once."""
        if self._solver is None:
            self._solver = RUN_CACHE.ocp_solvers.get(self._solver_key(), lambda: interruptible_build(
                lambda: ca.nlpsol("dtocp", self.engine, self._nlp, self.options)))
        return self._solver

    def _stage(self, name: str) -> ca.Function:
        """The compiled model's stage Function ``name`` as the transcription maps it: for a nonlinear
        model with common subexpressions eliminated (:func:`lean`), so the expanded NLP and the
        Hessian of its Lagrangian that the engine generates are smaller."""
        f = getattr(self.compiled, name)
        return f if self.compiled.model.linear is not None else lean(f)

    def _solver_key(self) -> tuple:
        """What the nlpsol depends on: the serialized stage Functions the transcription maps (by content,
        so that equal models of different cases share it), N, the engine and its options."""
        names = ("residual", "next_from_aut", "stage_from_aut") if self.implicit else ("step", "stage_cost")
        stages = tuple(self._stage(name).serialize() for name in names)
        return stages, self.N, self.engine, self.by_stage, repr(sorted(self.options.items()))

    def _transcribe(self, compiled, X, U, N: int):
        """(w, cost, defects): multiple shooting x_{k+1} = f(x_k, u_k) for an explicit scheme;
        for an implicit one (Definition 5's DDR) the autonomous states A_k = x^aut_{k+1} are
        decision variables too, with r(x_k, A_k) = 0 and x_{k+1} = A_k + h B u_k as equality
        constraints (no Newton solve nested in the NLP)."""
        if not self.implicit:
            defects = X[:, 1:] - self._stage("step").map(N, "serial")(X[:, :-1], U)
            cost = ca.sum2(self._stage("stage_cost").map(N, "serial")(X[:, :-1], U))
            return ca.vertcat(ca.vec(X), ca.vec(U)), cost, ca.vec(defects)
        A = ca.MX.sym("A", self.n, N)
        residual = self._stage("residual").map(N, "serial")(X[:, :-1], A)
        defects = X[:, 1:] - self._stage("next_from_aut").map(N, "serial")(A, U)
        cost = ca.sum2(self._stage("stage_from_aut").map(N, "serial")(A, U))
        return ca.vertcat(ca.vec(X), ca.vec(U), ca.vec(A)), cost, ca.vertcat(ca.vec(residual), ca.vec(defects))

    def _transcribe_by_stage(self, compiled, N: int):
        """The same DT-OCP with the stage layout fatrop needs: stage k holds [x_k; u_k] (and A_k for
        an implicit scheme) as one column of W, x_N comes last, and stage k's constraints are its
        dynamics x_{k+1} - f(x_k, u_k) followed by its path constraint r(x_k, A_k) = 0."""
        n, m = self.n, self.m
        W = ca.MX.sym("W", n + m + (n if self.implicit else 0), N)
        last = ca.MX.sym("xN", n)
        X, U = ca.horzcat(W[:n, :], last), W[n:n + m, :]
        if not self.implicit:
            defects = X[:, 1:] - self._stage("step").map(N, "serial")(X[:, :-1], U)
            cost = ca.sum2(self._stage("stage_cost").map(N, "serial")(X[:, :-1], U))
            g = ca.vec(defects)
        else:
            A = W[n + m:, :]
            defects = X[:, 1:] - self._stage("next_from_aut").map(N, "serial")(A, U)
            residual = self._stage("residual").map(N, "serial")(X[:, :-1], A)
            cost = ca.sum2(self._stage("stage_from_aut").map(N, "serial")(A, U))
            g = ca.vec(ca.vertcat(defects, residual))
        return ca.vertcat(ca.vec(W), last), cost, g, X, U

    def pack(self, X: np.ndarray, U: np.ndarray, A: np.ndarray | None = None, by_stage: bool | None = None
             ) -> np.ndarray:
        """The decision vector of states X (N+1, n), inputs U (N, m) and, for an implicit
        scheme, autonomous states A (N, n), in the engine's layout (``by_stage`` overrides it)."""
        aut = [A] if self.implicit and A is not None else []
        if self.by_stage if by_stage is None else by_stage:
            return np.concatenate([np.hstack([X[:-1], U, *aut]).ravel(), X[-1]])
        return np.concatenate([X.ravel(), U.ravel(), *(a.ravel() for a in aut)])

    def unpack(self, w: np.ndarray, by_stage: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(X, U) of a decision vector in the engine's layout (``by_stage`` overrides it)."""
        N, n, m = self.N, self.n, self.m
        if self.by_stage if by_stage is None else by_stage:
            W = w[:-n].reshape(N, -1)
            return np.vstack([W[:, :n], w[-n:]]), W[:, n:n + m]
        nx = n * (N + 1)
        return w[:nx].reshape(N + 1, n), w[nx:nx + m * N].reshape(N, m)

    def bounds(self, x0, xN, by_stage: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(lbw, ubw): the problem's state and input bounds, x_0 = x0 and x_N = xN fixed (no
        terminal condition when xN is None), autonomous states unbounded."""
        N, n, m = self.N, self.n, self.m
        state_bound = self.problem.state_bounds(n)
        upper_x = np.tile(state_bound, (N + 1, 1))
        lower_x = -upper_x
        lower_x[0] = upper_x[0] = x0
        if xN is not None:
            lower_x[N] = upper_x[N] = xN
        upper_u = np.tile(self.problem.input_bounds(m), (N, 1))
        aut = np.full((N, n), np.inf) if self.implicit else None
        return (self.pack(lower_x, -upper_u, None if aut is None else -aut, by_stage),
                self.pack(upper_x, upper_u, aut, by_stage))

    def cold_start(self) -> tuple[np.ndarray, np.ndarray]:
        """States on the straight line from x0 to xN, zero input."""
        from phverify.ocp.starts import straight_line
        return straight_line(self.N, self.x0, self.xN, self.m)

    def solve(self, guess: tuple[np.ndarray, np.ndarray] | None = None, start: str = "straight-line") -> OCPSolution:
        """Solve from ``guess``. A linear model's QP (convex: the optimum does not depend on the start) is
        solved once by phverify.ocp.linear_qp, status "linear_qp: optimal"; when that solve does not report
        success, the engine decides and the status is its own return status."""
        if self.structured:
            structured = self._solve_structured(start)
            if structured is not None:
                return structured
        if self.convex:
            convex = self._solve_convex(start)
            if convex is not None:
                return convex
        X0, U0 = guess if guess is not None else self.cold_start()
        X0 = X0.copy()
        X0[0] = self.x0
        if not self.free_end:
            X0[-1] = self.xN
        lower_u, upper_u = self.unpack(self.lbw)[1], self.unpack(self.ubw)[1]
        U0 = np.clip(U0, lower_u, upper_u)
        A0 = None
        if self.implicit:     # x^aut_{k+1} = x_{k+1} - h B u_k is consistent with the second constraint
            B = np.array(self.compiled.model.system.B, dtype=float)
            A0 = X0[1:] - float(self.compiled.model.step) * U0 @ B.T
        t = time.perf_counter()
        with interruptible():
            sol = self.solver(x0=self.pack(X0, U0, A0), lbx=self.lbw, ubx=self.ubw, lbg=np.zeros(self.ng),
                              ubg=np.zeros(self.ng))
        seconds = time.perf_counter() - t
        stats = self.solver.stats()
        x, u = self.unpack(np.array(sol["x"]).ravel())
        violation = float(np.max(np.abs(np.array(sol["g"])))) if self.ng else 0.0
        status = stats["return_status"] if self.engine == "ipopt" else f"fatrop: {stats['unified_return_status']}"
        return OCPSolution(x, u, float(sol["f"]), status, bool(stats["success"]), int(stats.get("iter_count", -1)),
                           violation, seconds, start, self.engine)

    def _convex_qp(self):
        """The free-end DT-OCP of a linear model in convex form, built once: by the energy balance
        sum_k l(z_k, v_k) = H(z_N) - H(z_0) + sum_k d(z_k, v_k), and with z_0 fixed the minimisers of
        H(z_N) + sum_k [z_k; v_k]^T W [z_k; v_k] (W the PSD dissipation form) are those of the supply,
        which as written is an indefinite form that a convex QP solver refuses. Solved by CasADi's
        active-set QP solver qrqp; states then inputs, as IPOPT's layout."""
        if self._qp is None:
            L, n, m, N = self.compiled.model.linear, self.n, self.m, self.N
            A, Bd = ca.DM(np.array(L.A, dtype=float)), ca.DM(np.array(L.Bd, dtype=float))
            W, Q = ca.DM(np.array(L.W, dtype=float)), ca.DM(np.array(self.compiled.model.system.Q, dtype=float))
            X, U = ca.SX.sym("X", n, N + 1), ca.SX.sym("U", m, N)
            Z = ca.vertcat(X[:, :-1], U)
            f = ca.mtimes([X[:, N].T, Q, X[:, N]]) / 2 + ca.sum2(ca.sum1(Z * ca.mtimes(W, Z)))
            g = ca.vec(X[:, 1:] - ca.mtimes(A, X[:, :-1]) - ca.mtimes(Bd, U))
            problem = {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "f": f, "g": g}
            self._qp = interruptible_build(lambda: ca.qpsol(
                "dtocp_qp", "qrqp", problem, {"print_iter": False, "print_header": False, "print_info": False,
                                              "print_time": 0, "error_on_fail": False}))
        return self._qp

    def _solve_convex(self, start: str) -> OCPSolution | None:
        """The convex form's optimum with its supply cost recomputed from the stage costs, or None
        when qrqp does not report success (the engine decides that start)."""
        lower, upper = self.bounds(self.x0, None, by_stage=False)
        ng = self.n * self.N
        t = time.perf_counter()
        with interruptible():
            sol = self._convex_qp()(lbx=lower, ubx=upper, lbg=np.zeros(ng), ubg=np.zeros(ng))
        seconds = time.perf_counter() - t
        stats = self._convex_qp().stats()
        if not stats.get("success", False):
            return None
        x, u = self.unpack(np.array(sol["x"]).ravel(), by_stage=False)
        violation = float(np.max(np.abs(np.array(sol["g"])))) if ng else 0.0
        cost = math.fsum(batch(self.compiled.stage_cost, x[:-1], u).ravel())
        return OCPSolution(x, u, cost, "qrqp: optimal", True, int(stats.get("iter_count", -1)), violation, seconds,
                           start, "qrqp")

    def _solve_structured(self, start: str) -> OCPSolution | None:
        """The structured QP's optimum (solved once), or None when it did not report success (the
        engine decides from then on); an optimum flagged inaccurate is kept, unsuccessful (IPOPT in
        double precision is no more accurate), and so is an unsuccessful solve of a large model's sparse
        step-coordinate QP (the engine's transcription would be dense in n)."""
        if self._structured_solution is None:
            model = self.compiled.model
            sol = structured_attempt(model, self.problem, self.N, self.x0, self.xN, self.timeout)
            if sol is not None and not settled(sol) and uses_step_coordinates(model):
                sol = replace(sol, status=f"{sol.status} (no fallback: an NLP of {model.n} dense states is larger "
                                          "still)")
            elif sol is None or not settled(sol):
                self.structured = False
                return None
            status = "linear_qp: optimal" if sol.success else f"linear_qp: {sol.status}"
            self._structured_solution = replace(sol, status=status, engine="linear_qp")
        best = self._structured_solution
        return replace(best, x=best.x.copy(), u=best.u.copy(), start=start)


def ipopt_linear_qp(A: np.ndarray, Bd: np.ndarray, S: np.ndarray, problem: TransitionProblem, N: int,
                    timeout: float | None = None, zero_start: bool = False) -> OCPSolution:
    """min sum_k z_k^T S z_k over x_{k+1} = A x_k + Bd u_k, x_0 and x_N fixed, the problem's input and
    state bounds (per component too), by IPOPT on a direct transcription (Function.map dynamics,
    constant derivatives) from float matrices: the exact scheme's fallback and the benchmarks' baseline.
    Starts from the straight line with zero input (``zero_start``: from all zeros)."""
    n, m = Bd.shape
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
    z = ca.vertcat(x, u)
    step = ca.Function("f", [x, u], [ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(Bd), u)]).map(N)
    stage = ca.Function("l", [x, u], [ca.mtimes([z.T, ca.DM((S + S.T) / 2), z])]).map(N)
    X, U = ca.MX.sym("X", n, N + 1), ca.MX.sym("U", m, N)
    nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "f": ca.sum2(stage(X[:, :-1], U)),
           "g": ca.vec(X[:, 1:] - step(X[:, :-1], U))}
    options = dict(IPOPT_OPTIONS, **LINEAR_QP_OPTIONS)   # not expanded: at N = 1e4 expansion costs 3 s, the solve 1 s
    if timeout:
        options["ipopt.max_wall_time"] = float(timeout)
    solver = ca.nlpsol("linear_qp_ipopt", "ipopt", nlp, options)
    x_bound = problem.state_bounds(n)[:, None]
    lbx, ubx = np.repeat(-x_bound, N + 1, axis=1), np.repeat(x_bound, N + 1, axis=1)
    lbx[:, 0] = ubx[:, 0] = problem.x0
    lbx[:, N] = ubx[:, N] = problem.xN
    u_bound = np.tile(problem.input_bounds(m), N)
    from phverify.ocp.starts import straight_line
    X0, U0 = straight_line(N, np.asarray(problem.x0, float), np.asarray(problem.xN, float), m)
    w0 = np.zeros(X0.size + U0.size) if zero_start else np.concatenate([X0.ravel(), U0.ravel()])
    start = "zero" if zero_start else "straight-line"
    began = time.perf_counter()
    sol = solver(x0=w0, lbg=0, ubg=0, lbx=np.concatenate([lbx.ravel(order="F"), -u_bound]),
                 ubx=np.concatenate([ubx.ravel(order="F"), u_bound]))
    stats = solver.stats()
    w = np.array(sol["x"]).ravel()
    violation = float(np.max(np.abs(np.array(sol["g"])))) if N else 0.0
    return OCPSolution(w[:n * (N + 1)].reshape(N + 1, n), w[n * (N + 1):].reshape(N, m), float(sol["f"]),
                       stats["return_status"], bool(stats["success"]), int(stats.get("iter_count", -1)), violation,
                       time.perf_counter() - began, start)


SECOND_STAGE_EPSILON = 1e-7     # relative: the eps-optimal set {cost <= J* + eps (1 + |J*|)}
SECOND_STAGE_ITERATIONS = 300   # per second-stage solve; an unfinished one leaves the bound at the optimum's sum


class SumRange(NamedTuple):
    """sum_{k<N} dist^2(x_k, M) over the eps-optimal set: its least value, the largest found, and how
    many of the maximisations converged (none: the set may be unbounded in directions where the sum
    grows, as when no input bound holds and the cost is flat along the optimal set)."""
    low: float
    high: float
    maxima_converged: int
    maxima_tried: int


def sum_dist2_extremes(compiled: NumericModel, problem: TransitionProblem, best: OCPSolution, manifold,
                       timeout: float | None = None) -> SumRange:
    """(min, max) of sum_{k<N} dist^2(x_k, M) over the eps-optimal set of a linear DT-OCP
    (M a subspace). The min is a convex problem; the max is not, so it is the best of
    IPOPT's local maxima from the optimum itself and from two perturbed starts — a lower
    bound of the true max, which the caller states. The optimum's own sum belongs to the
    set, so it bounds both ends when a solve does not finish."""
    N = best.horizon
    ocp = TransitionOCP(compiled, problem, N, timeout, engine="ipopt")   # its symbols are the IPOPT layout
    assert ocp.symbols is not None, "the IPOPT layout keeps its symbols"
    X, U, w, cost, defects = ocp.symbols
    P = ca.DM(manifold._normal_orthonormal)
    s = ca.sumsqr(ca.mtimes(P.T, X[:, :-1]))
    g = ca.vertcat(defects, cost)
    J = best.cost + SECOND_STAGE_EPSILON * (1 + abs(best.cost))
    lbg = np.concatenate([np.zeros(ocp.ng), [-np.inf]])
    ubg = np.concatenate([np.zeros(ocp.ng), [J]])
    opts = {k: v for k, v in ocp.options.items() if k not in LINEAR_QP_OPTIONS}   # g holds the quadratic cost
    opts["ipopt.max_iter"] = SECOND_STAGE_ITERATIONS
    w0 = np.concatenate([best.x.ravel(), best.u.ravel()])
    at_optimum = float(np.sum(manifold.distance(best.x[:-1]) ** 2))    # the optimum itself lies in the set
    values, converged = {}, {}
    for sense in (1, -1):
        solver = ca.nlpsol("second_stage", "ipopt", {"x": w, "f": sense * s, "g": g}, opts)
        found = []
        rng = np.random.default_rng(0)
        guesses = [w0] if sense > 0 else [w0, w0 + 1e-3 * rng.standard_normal(w0.size),
                                          w0 + 1e-2 * rng.standard_normal(w0.size)]
        for guess in guesses:
            with interruptible():
                sol = solver(x0=guess, lbx=ocp.lbw, ubx=ocp.ubw, lbg=lbg, ubg=ubg)
            if solver.stats()["success"]:
                found.append(sense * float(sol["f"]))
        converged[sense] = len(found), len(guesses)
        found.append(at_optimum)
        values[sense] = min(found) if sense > 0 else max(found)
    return SumRange(values[1], values[-1], *converged[-1])


class UnreachableError(DeclarationError):
    """x_N cannot be reached from x_0 within the horizon under the input bound."""


def check_reachable(model, problem: TransitionProblem, N: int) -> None:
    """Linear models: raise :class:`UnreachableError` when x_N is not in reach(x_0, N, bounds). The
    verdict is kept for the run (the sweep asks before solving and again when no start succeeded)."""
    if model.linear is None:
        return
    verdicts = RUN_CACHE.reach_verdicts.get(model, lambda _: {})
    key = (tuple(map(float, problem.x0)), tuple(map(float, problem.xN)), repr((problem.u_max, problem.x_max)), N)
    if key not in verdicts:
        verdicts[key] = _unreachable_why(model, problem, N)
    if verdicts[key] is not None:
        raise UnreachableError(*verdicts[key])


def _unreachable_why(model, problem: TransitionProblem, N: int) -> tuple[str, str] | None:
    """(problem, fix) of an unreachable x_N: the rank certificate modulo a prime, else the feasibility
    LP and then why no input helps (none when the Krylov columns provably span R^n), or None."""
    L = model.linear
    where = f"from x_0 = {vector_text(problem.x0)} in {N} steps of the {model.scheme} model"
    structural = certified_unreachable(model, problem.x0, problem.xN, N)
    large = uses_step_coordinates(model)         # A is dense in n: no exact span check on it
    if structural is None and _lp_infeasible(model, problem, N):
        if not large and not certified_spanning(model, N):
            structural = outside_reachable_subspace(L.A, L.Bd, problem, N)
        if not structural:
            how = " (feasibility LP in the step coordinates)" if large else ""
            return (f"x_N = {vector_text(problem.xN)} cannot be reached {where} with {problem.describe_bounds()}{how}",
                    "raise u_max, lengthen the horizons or choose a reachable x_N")
    if structural:
        return (f"x_N = {vector_text(problem.xN)} cannot be reached {where} with any input: {structural}",
                "choose x_N in A^N x_0 + the reachable subspace, add an input, or lengthen the horizons (no input "
                "bound helps)")
    return None


def _lp_infeasible(model, problem: TransitionProblem, N: int) -> bool:
    """Whether the feasibility LP declares x_N out of reach under the bounds: in the sparse step
    coordinates beyond EXACT_DENSE_MAX states (StepQP.infeasible), else on the dense A, Bd (reachable)."""
    if uses_step_coordinates(model):
        solver = structured_solver(model)
        assert isinstance(solver, StepQP)
        return solver.infeasible(problem, N)
    L = model.linear
    return reachable(np.array(L.A, dtype=float), np.array(L.Bd, dtype=float), problem, N) is False


def outside_reachable_subspace(A, Bd, problem: TransitionProblem, N: int) -> str | None:
    """Why x_N is unreachable in N steps whatever the input (exact rationals), or None: x_N - A^N x_0
    outside span[Bd, A Bd, ..., A^{N-1} Bd], the subspace that unbounded inputs reach. The Krylov
    columns stop growing after n steps, so at most n blocks are stacked."""
    import sympy as sp

    from phverify.core.qq import is_rational_matrix, rank_qq, to_exact
    A, Bd = sp.Matrix(A), sp.Matrix(Bd)
    if not (is_rational_matrix(A) and is_rational_matrix(Bd)):
        return None
    n = A.rows
    blocks, block = [], Bd
    for _ in range(min(N, n)):
        blocks.append(block)
        block = A * block
    K = sp.Matrix.hstack(*blocks)
    x0 = sp.Matrix([to_exact(v) for v in problem.x0])
    target = sp.Matrix([to_exact(v) for v in problem.xN]) - A**N * x0
    rank = rank_qq(K)
    if rank_qq(K.row_join(target)) == rank:
        return None
    return (f"x_N - A^N x_0 lies outside the reachable subspace span[Bd, A Bd, ..., A^(N-1) Bd] of dimension "
            f"{rank} < n = {n} (exact)" if rank < n else "x_N - A^N x_0 lies outside the reachable subspace (exact)")


def reachable(A: np.ndarray, Bd: np.ndarray, problem: TransitionProblem, N: int) -> bool | None:
    """x_N in reach(x_0, N, input and state bounds) for x_{k+1} = A x_k + Bd u_k, by the feasibility
    LP (HiGHS): True when it finds a feasible (x, u), False when it declares the LP infeasible, None
    when both its simplex and its interior-point method stop in numerical trouble (undecided)."""
    import scipy.optimize as so
    import scipy.sparse as sps
    n, m = A.shape[0], Bd.shape[1]
    # variables: x_0..x_N (n(N+1)), u_0..u_{N-1} (mN); rows: x_{k+1} - A x_k - Bd u_k = 0
    I = sps.identity(n, format="csr")
    shift = sps.diags([1.0] * N, 1, shape=(N, N + 1), format="csr")
    keep = sps.diags([1.0] * N, 0, shape=(N, N + 1), format="csr")
    dyn = sps.kron(shift, I) - sps.kron(keep, sps.csr_matrix(A))
    inputs = -sps.kron(sps.identity(N), sps.csr_matrix(Bd))
    A_eq = sps.hstack([dyn, inputs]).tocsr()
    b_eq = np.zeros(n * N)
    ub = [b if np.isfinite(b) else None for b in problem.input_bounds(m)]
    xb = [b if np.isfinite(b) else None for b in problem.state_bounds(n)]
    interior = [(-b if b else None, b) for b in xb] * (N - 1)     # x_1 .. x_{N-1}, state by state
    inputs = [(-b if b else None, b) for b in ub] * N
    bounds = [(v, v) for v in problem.x0] + interior + [(v, v) for v in problem.xN] + inputs
    for method in ("highs", "highs-ipm"):    # the simplex can fail numerically where the IPM decides
        res = so.linprog(np.zeros(A_eq.shape[1]), A_eq=A_eq, b_eq=b_eq, bounds=bounds, method=method)
        if res.status in (0, 2):
            return res.status == 0
    return None


@dataclass(frozen=True)
class CrossCheck:
    """The best start re-solved by the other engine from the best solution: ``cost`` and ``status``
    are that engine's; ``improved`` says it found a lower cost (beyond MultiStart.COST_AGREEMENT),
    so the engines disagreed and the lower one was kept."""

    engine: str
    cost: float
    status: str
    success: bool
    improved: bool

    def to_json(self) -> dict:
        return {"engine": self.engine, "cost": self.cost, "status": self.status, "success": self.success,
                "improved": self.improved}


@dataclass
class MultiStart:
    """The best of K starts of one DT-OCP, with how the starts agreed and how far the best
    is from the energy lower bound (so a nonlinear optimum is never silently 'the optimum')."""

    best: OCPSolution
    attempts: list
    lower_bound: float
    convex: bool                 # a linear model's QP: the optimum is global
    cross_check: CrossCheck | None = None

    COST_AGREEMENT = 1e-7        # relative: starts within this of the best 'reached the best'

    @property
    def converged(self) -> list:
        return [a for a in self.attempts if a.success]

    @property
    def reached_best(self) -> int:
        tol = self.COST_AGREEMENT * (1 + abs(self.best.cost))
        return sum(1 for a in self.converged if a.cost <= self.best.cost + tol)

    @property
    def gap(self) -> float:
        return self.best.cost - self.lower_bound

    @property
    def spread(self) -> float:
        costs = [a.cost for a in self.converged]
        return max(costs) - min(costs) if costs else float("nan")

    def starts_summary(self) -> dict:
        summary = {"tried": len(self.attempts), "converged": len(self.converged), "reached_best": self.reached_best,
                   "spread": self.spread, "best_start": self.best.start, "global": self.convex,
                   "engine": self.best.engine}
        if self.cross_check is not None:
            summary["cross_check"] = self.cross_check.to_json()
        return summary


def best_of(ocp: TransitionOCP, guesses: list, lower_bound: float, cross_check: bool = False) -> MultiStart:
    """Solve from every (name, guess) and keep the lowest cost among the successes (the least
    infeasible attempt when none succeeded). ``cross_check``: re-solve the best with the other
    engine (see :func:`cross_checked`)."""
    attempts = [ocp.solve(g, name) for name, g in guesses]
    good = [s for s in attempts if s.success]
    best = min(good, key=lambda s: s.cost) if good else min(attempts, key=lambda s: s.constraint_violation)
    result = MultiStart(best, attempts, lower_bound, ocp.compiled.model.linear is not None)
    return cross_checked(ocp, result) if cross_check and best.success else result


def cross_checked(ocp: TransitionOCP, result: MultiStart) -> MultiStart:
    """The cross-check mode: the other engine (fatrop for IPOPT and the structured QP, IPOPT for
    fatrop) solves the same DT-OCP from the best solution. A lower cost it finds replaces the best
    (its attempt is appended) and is recorded as a disagreement; the cross-check runs without a
    wall-clock limit when the other engine is fatrop."""
    best = result.best
    other = "ipopt" if best.engine == "fatrop" else "fatrop"
    twin = TransitionOCP(ocp.compiled, ocp.problem, ocp.N, ocp.timeout if other == "ipopt" else None,
                         ocp.x0, ocp.xN, solver="ipopt", engine=other)
    again = twin.solve((best.x, best.u), f"cross-check of {best.start}")
    tol = MultiStart.COST_AGREEMENT * (1 + abs(best.cost))
    improved = again.success and again.cost < best.cost - tol
    check = CrossCheck(other, again.cost, str(again.status), again.success, improved)
    if not improved:
        return replace(result, cross_check=check)
    return replace(result, best=again, attempts=[*result.attempts, again], cross_check=check)


def energy_lower_bound(compiled: NumericModel, x0, xN) -> float:
    """J* >= H(x_N) - H(x_0) + min_u d(x_0, u): the energy balance sums to
    cost = H(x_N) - H(x_0) + sum_k d(x_k, u_k) with d >= 0, and x_0 is fixed. For DDR
    d does not depend on u (d(x_0) = h||F(x_0)||^2); for a quadratic d(x, u) = z^T W z the
    minimum over u is a Schur complement; otherwise only d >= 0 is used."""
    model = compiled.model
    x0 = np.asarray(x0, dtype=float)
    dH = float(compiled.H(np.asarray(xN, dtype=float))) - float(compiled.H(x0))
    if not model.dissipation_depends_on_input:
        return dH + float(compiled.dissipation(x0, np.zeros(model.m)))
    if model.linear is not None:
        W = float_maps(model.linear).W         # no exact dense W beyond EXACT_DENSE_MAX states
        n = model.n
        Wxu, Wuu = (W[:n, n:] + W[n:, :n].T) / 2, W[n:, n:]
        u, *_ = np.linalg.lstsq(Wuu, -Wxu.T @ x0, rcond=None)
        z = np.concatenate([x0, u])
        return dH + max(0.0, float(z @ W @ z))
    return dH


def solve_ocp(model, problem: TransitionProblem, horizon: int, guess=None, timeout: float | None = None,
              check: bool = False, engine: str | None = None) -> OCPSolution:
    """Solve the DT-OCP of ``model`` (a DiscreteModel) for one horizon.

    Without ``guess``: the straight-line and zero starts (and, for a nonlinear model, the
    manifold starts), keeping the lowest cost; the returned solution's ``start`` names the
    winner. When no start succeeded the least infeasible attempt is returned with ``success=False``
    and IPOPT's ``status``; with ``check=True`` that raises :class:`OCPFailure` instead.
    """
    from phverify.numeric.geometry import derive_manifold
    from phverify.numeric.implicit import ImplicitCompiledModel, compile_model
    from phverify.ocp import starts
    compiled = model if isinstance(model, (CompiledModel, ImplicitCompiledModel)) else compile_model(model)
    ocp = TransitionOCP(compiled, problem, horizon, timeout, engine=engine)
    m = compiled.model.m
    if guess is not None:
        guesses = [("given", guess)]
    else:
        guesses = [("straight-line", starts.straight_line(horizon, ocp.x0, ocp.xN, m)),
                   ("zero", starts.zero(horizon, ocp.x0, ocp.xN, m))]
        if compiled.model.linear is None and compiled.model.manifold_map is not None:
            rest = starts.rest_point(ocp.x0, derive_manifold(compiled.model).project)
            guesses += [("rest-on-M", starts.rest_on_manifold(compiled, horizon, ocp.x0, ocp.xN, rest)),
                        ("manifold-bridge", starts.manifold_bridge(horizon, ocp.x0, ocp.xN, m, rest))]
    result = best_of(ocp, guesses, energy_lower_bound(compiled, ocp.x0, ocp.xN))
    if check and not result.best.success:
        raise OCPFailure(f"{solver_label(result.best.engine)} did not solve the DT-OCP with N = {horizon} "
                         f"({result.best.status})",
                         advice(result.best.status), result.best)
    return result.best

