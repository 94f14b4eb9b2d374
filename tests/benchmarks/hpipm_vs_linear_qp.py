"""Benchmark: phverify's structured linear-QP solver against HPIPM (the copy bundled with CasADi).

The problem is the linear DT-OCP of cases/paper_example_1.py, DDR scheme, step case.step:

    min sum_{k<N} z_k^T S z_k,  z_k = (x_k, u_k),  x_{k+1} = A x_k + Bd u_k,  x_0, x_N fixed,  |u| <= u_max.

On the dynamics the objective equals H(x_N) - H(x_0) + sum_k z_k^T W z_k with W PSD
(quadratic_stage(model).W), so HPIPM is given the convex form (Hessian 2 W per stage, nothing
at stage N). W has no weight on u (R = 0); HPIPM converges without an input regularisation, so
none is added. For every (solver, N) one line reports:

  build   setting the problem up (phverify: LinearQP(model); HPIPM: the QP data and solver object),
  solve   the solve call and reading the trajectory back,
  ratio   each of them divided by phverify's time at the same N, measured in the same run
          (times: best of --repeat runs for rows that take under 5 s),
  cost    every trajectory evaluated the same way, H(x_N) - H(x_0) + sum ||G z_k||^2 with
          G^T G = W (LinearQP._reduced_cost: no cancellation although |x| grows ~ 0.2 N here),
  rel     (cost - phverify's cost) / |phverify's cost|; the target is |rel| <= 1e-9,
  status  and the trajectory's infeasibility (largest dynamics defect |x_{k+1} - A x_k - Bd u_k|,
          end-point error or input-bound excess).

The HPIPM rows:
  casadi-hpipm  ca.conic("hpipm") on the sparse QP in stage order (x_0, u_0, ..., x_N), constraint
                rows A x_k + Bd u_k - x_{k+1} = 0, x_0, x_N and the inputs as simple bounds, the
                OCP structure given explicitly (N, nx, nu, ng). CasADi bounds every variable in
                HPIPM and turns an infinite bound into +-opts["inf"]: with the default 1e8 HPIPM
                stops at its iteration limit, so a finite inf is set (the row shows that the fake
                state bounds stay inactive) and HPIPM's tolerances are tightened to TOL. Building
                this solver object grows roughly quadratically with N (about 90 s at N = 1e4), so it is
                skipped where the extrapolated build time exceeds what is left of --budget.
  hpipm-c       the same libhpipm.so called directly (ctypes, d_ocp_qp_* API): bounds only where the
                problem has them, same mode and tolerances; "hpipm-c defaults" keeps HPIPM's ROBUST
                defaults (looser tolerances: it reports success where the tight run cannot converge).
The calibration loop sum(i*i for i in range(10**7)) is timed at the start and at the end (the
machine is shared; compare runs through it).

    python tests/benchmarks/hpipm_vs_linear_qp.py [--horizons 10000,100000] [--budget 600] [--repeat 3]
        [--conic-defaults]
"""
from __future__ import annotations

import argparse
import ctypes as C
import os
import time
from pathlib import Path

import casadi as ca
import numpy as np
import scipy.sparse as sps

from phverify import discretize
from phverify.ocp.linear_qp import LinearQP, quadratic_stage
from phverify.run.case import load_case

CASE = Path(__file__).resolve().parents[2] / "cases" / "paper_example_1.py"
TOL = 1e-10          # HPIPM's stationarity, equality, inequality and complementarity tolerances
CONIC_INF = 1e5      # what CasADi puts in for the infinite state bounds (its default: 1e8)
ITER_MAX = 100       # HPIPM's own default in ROBUST mode
PROBE_N = 2000       # horizon at which the casadi-hpipm build time is probed before a larger N
HPIPM_STATUS = {0: "SUCCESS", 1: "MAX_ITER", 2: "MIN_STEP", 3: "NAN_SOL", 4: "INCONS_EQ"}


def timed(f):
    t = time.perf_counter()
    result = f()
    return result, time.perf_counter() - t


def calibration() -> float:
    return timed(lambda: sum(i * i for i in range(10**7)))[1]


# ---- phverify (the baseline) ------------------------------------------------------------------------------
def run_phverify(model, st, problem, N):
    solver, t_build = timed(lambda: LinearQP(model))
    sol, t_solve = timed(lambda: solver.solve(problem, N))
    return sol.x, sol.u, f"{sol.status} ({sol.iterations} it)", t_build, t_solve


# ---- HPIPM through casadi.conic ---------------------------------------------------------------------------
def sparse_qp(st, problem, N):
    n, m = st.Bd.shape
    nz = n + m
    H = sps.block_diag([sps.csc_matrix(2 * st.W)] * N + [sps.csc_matrix((n, n))], format="csc")
    rows = np.arange(N * n)
    next_x = (np.arange(N)[:, None] * nz + nz + np.arange(n)[None]).ravel()
    A = sps.hstack([sps.kron(sps.eye(N), sps.csr_matrix(np.hstack([st.A, st.Bd]))), sps.csr_matrix((N * n, n))])
    A = (A + sps.csr_matrix((-np.ones(N * n), (rows, next_x)), shape=A.shape)).tocsc()
    lbx = np.full(N * nz + n, -np.inf)
    ubx = -lbx
    lbx[:n] = ubx[:n] = problem.x0
    lbx[N * nz:] = ubx[N * nz:] = problem.xN
    inputs = (np.arange(N)[:, None] * nz + n + np.arange(m)[None]).ravel()
    lbx[inputs], ubx[inputs] = -problem.u_max, problem.u_max
    return ca.DM(H), ca.DM(A), lbx, ubx


def conic_options(N, n, m, defaults=False):
    structure = {"N": N, "nx": [n] * (N + 1), "nu": [m] * N + [0], "ng": [0] * (N + 1), "error_on_fail": False}
    if defaults:
        return structure
    return {**structure, "inf": CONIC_INF, "hpipm": {"mode": "robust", "iter_max": ITER_MAX, "res_g_max": TOL,
                                                     "res_b_max": TOL, "res_d_max": TOL, "res_m_max": TOL}}


def run_conic(st, problem, N, defaults=False):
    n, m = st.Bd.shape
    (H, A, lbx, ubx), t_data = timed(lambda: sparse_qp(st, problem, N))
    solver, t_object = timed(lambda: ca.conic("hpipm", "hpipm", {"h": H.sparsity(), "a": A.sparsity()},
                                              conic_options(N, n, m, defaults)))

    def solve():
        r = solver(h=H, a=A, lbx=lbx, ubx=ubx, lba=0, uba=0)
        z = np.asarray(r["x"]).ravel()
        stages = z[:N * (n + m)].reshape(N, n + m)
        return np.vstack([stages[:, :n], z[N * (n + m):]]), stages[:, n:].copy()

    (X, U), t_solve = timed(solve)
    stats = solver.stats()
    inf = 1e8 if defaults else CONIC_INF
    status = (f"{HPIPM_STATUS.get(stats['return_status'], stats['return_status'])} ({stats['iter_count']} it); "
              f"fake state bound {inf:.0e}, max |x| {np.abs(X).max():.0f}; CasADi object {t_object:.1f} s")
    return X, U, status, t_data + t_object, t_solve


# ---- HPIPM called directly (CasADi's libhpipm.so) ---------------------------------------------------------
_lib = C.CDLL(os.path.join(os.path.dirname(ca.__file__), "libhpipm.so"))
for _name in ("d_ocp_qp_dim", "d_ocp_qp", "d_ocp_qp_sol", "d_ocp_qp_ipm_arg", "d_ocp_qp_ipm_ws"):
    getattr(_lib, _name + "_strsize").restype = C.c_size_t
    getattr(_lib, _name + "_memsize").restype = C.c_size_t


def _rows(a, k=None):
    """double**/int** for HPIPM: row pointers of a 2-D array, or k copies of a 1-D array's pointer."""
    if k is not None:
        return np.full(k, a.ctypes.data, dtype=np.uintp)
    return (a.ctypes.data + a.strides[0] * np.arange(a.shape[0])).astype(np.uintp)


def _obj(name, *size_args):
    struct = C.create_string_buffer(getattr(_lib, name + "_strsize")())
    memory = C.create_string_buffer(getattr(_lib, name + "_memsize")(*size_args))
    return struct, memory


def run_hpipm_c(st, problem, N, defaults=False):
    n, m = st.Bd.shape
    keep = []                                            # every buffer HPIPM reads must stay alive

    def build():
        ints = lambda v: np.array(v, dtype=np.int32)  # noqa: E731
        nx, nu = ints([n] * (N + 1)), ints([m] * N + [0])
        nbx, nbu, zero = ints([n] + [0] * (N - 1) + [n]), ints([m] * N + [0]), ints([0] * (N + 1))
        dim, dmem = _obj("d_ocp_qp_dim", N)
        _lib.d_ocp_qp_dim_create(N, dim, dmem)
        _lib.d_ocp_qp_dim_set_all(*(a.ctypes.data_as(C.c_void_p) for a in (nx, nu, nbx, nbu, zero, zero)), dim)
        qp, qmem = _obj("d_ocp_qp", dim)
        _lib.d_ocp_qp_create(dim, qp, qmem)
        F = lambda M: np.asfortranarray(M, dtype=float)  # noqa: E731  (HPIPM takes column-major blocks)
        A, B, Q, S, R = F(st.A), F(st.Bd), F(2 * st.W[:n, :n]), F(2 * st.W[n:, :n]), F(2 * st.W[n:, n:])
        dummy, idx, no_slack = np.zeros((n + m) ** 2), np.arange(n + m, dtype=np.int32), np.full(n + m, -1, np.int32)
        ends = np.array([problem.x0, problem.xN], dtype=float)
        lbu, ubu = np.full(m, -float(problem.u_max)), np.full(m, float(problem.u_max))
        Qs = np.concatenate([_rows(Q, N), _rows(dummy, 1)])             # no cost at stage N
        xbound = np.concatenate([_rows(ends[:1], 1), _rows(dummy, N - 1), _rows(ends[1:], 1)])
        one = lambda a: _rows(a, N + 1)  # noqa: E731
        arrays = [_rows(A, N), _rows(B, N), _rows(dummy, N), Qs, one(S), one(R), one(dummy), one(dummy),
                  one(idx), xbound, xbound, one(idx), one(lbu), one(ubu), one(dummy), one(dummy), one(dummy),
                  one(dummy), one(dummy), one(dummy), one(dummy), one(dummy), one(no_slack), one(no_slack),
                  one(dummy), one(dummy)]
        _lib.d_ocp_qp_set_all(*(a.ctypes.data_as(C.c_void_p) for a in arrays), qp)
        sol, smem = _obj("d_ocp_qp_sol", dim)
        _lib.d_ocp_qp_sol_create(dim, sol, smem)
        arg, amem = _obj("d_ocp_qp_ipm_arg", dim)
        _lib.d_ocp_qp_ipm_arg_create(dim, arg, amem)
        _lib.d_ocp_qp_ipm_arg_set_default(3, arg)                        # ROBUST
        if not defaults:
            for field in ("stat", "eq", "ineq", "comp"):
                getattr(_lib, f"d_ocp_qp_ipm_arg_set_tol_{field}")(C.byref(C.c_double(TOL)), arg)
            _lib.d_ocp_qp_ipm_arg_set_iter_max(C.byref(C.c_int(ITER_MAX)), arg)
        ws, wmem = _obj("d_ocp_qp_ipm_ws", dim, arg)
        _lib.d_ocp_qp_ipm_ws_create(dim, arg, ws, wmem)
        keep.extend([nx, nu, nbx, nbu, zero, dim, dmem, qmem, smem, amem, wmem])
        return qp, sol, arg, ws

    (qp, sol, arg, ws), t_build = timed(build)

    def solve():
        _lib.d_ocp_qp_ipm_solve(qp, sol, arg, ws)
        X, U = np.zeros((N + 1, n)), np.zeros((N + 1, m))
        pi, lam, dummy = np.zeros((N, n)), np.zeros((2, N + 1, n + m)), np.zeros(1)
        out = [_rows(U), _rows(X), _rows(dummy, N + 1), _rows(dummy, N + 1), _rows(pi), _rows(lam[0]), _rows(lam[1]),
               _rows(dummy, N + 1), _rows(dummy, N + 1), _rows(dummy, N + 1), _rows(dummy, N + 1)]
        _lib.d_ocp_qp_sol_get_all(sol, *(a.ctypes.data_as(C.c_void_p) for a in out))
        return X, U[:N]

    (X, U), t_solve = timed(solve)
    code, iters, res_stat = C.c_int(), C.c_int(), C.c_double()
    _lib.d_ocp_qp_ipm_get_status(ws, C.byref(code))
    _lib.d_ocp_qp_ipm_get_iter(ws, C.byref(iters))
    _lib.d_ocp_qp_ipm_get_max_res_stat(ws, C.byref(res_stat))
    name = HPIPM_STATUS.get(code.value, code.value)
    status = f"{name} ({iters.value} it, max stationarity residual {res_stat.value:.0e})"
    return X, U, status, t_build, t_solve


# ---- the table --------------------------------------------------------------------------------------------
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizons", default="10000", help="comma-separated horizons N (default 10000)")
    parser.add_argument("--budget", type=float, default=600.0, help="seconds; skip casadi-hpipm beyond it")
    parser.add_argument("--repeat", type=int, default=3, help="best of this many runs for rows under 5 s")
    parser.add_argument("--conic-defaults", action="store_true",
                        help="also run casadi-hpipm with CasADi's default inf and HPIPM tolerances")
    args = parser.parse_args()
    horizons = [int(h) for h in args.horizons.split(",")]
    start = time.perf_counter()
    print(f"calibration loop sum(i*i for i in range(10**7)): {calibration():.2f} s; casadi {ca.__version__}")
    case = load_case(CASE)
    model = discretize(case.system, "ddr", case.step)
    st, problem = quadratic_stage(model), case.problem
    evaluator = LinearQP(model)
    n, m = st.Bd.shape
    print(f"{CASE.name}, DDR h = {case.step}: n = {n}, m = {m}, |u| <= {problem.u_max}; HPIPM gets Hessian 2 W "
          f"(u-block {np.abs(st.W[n:, n:]).max():.0f}: no regularisation added), ROBUST mode, tolerances {TOL:.0e}")
    conic_builds = []                                    # (N, seconds) of casadi-hpipm builds so far
    for N in horizons:
        rows = [("phverify", lambda: run_phverify(model, st, problem, N)),
                ("hpipm-c", lambda: run_hpipm_c(st, problem, N)),
                ("hpipm-c defaults", lambda: run_hpipm_c(st, problem, N, defaults=True))]
        probe_N, probe_t = conic_builds[-1] if conic_builds else (PROBE_N, None)
        if probe_t is None and N > PROBE_N:              # time the CasADi object once at a small N
            H, A = sparse_qp(st, problem, PROBE_N)[:2]
            probe_t = timed(lambda: ca.conic("probe", "hpipm", {"h": H.sparsity(), "a": A.sparsity()},
                                             conic_options(PROBE_N, n, m)))[1]
        projected = probe_t * (N / probe_N) ** 2 if probe_t else 0.0
        variants = [False, True] if args.conic_defaults else [False]
        if projected * len(variants) <= args.budget - (time.perf_counter() - start):
            rows += [("casadi-hpipm" + (" defaults" if d else ""), lambda d=d: run_conic(st, problem, N, d))
                     for d in variants]
        else:
            print(f"N = {N}: casadi-hpipm skipped: its build extrapolates to ~{projected:.0f} s "
                  f"(quadratic from {probe_t:.1f} s at N = {probe_N}), beyond the budget left")
        base = None
        for name, run in rows:
            runs = [run()]
            while len(runs) < args.repeat and runs[0][3] + runs[0][4] < 5.0:   # cheap rows: best of --repeat
                runs.append(run())
            X, U, status = runs[-1][:3]
            t_build, t_solve = min(r[3] for r in runs), min(r[4] for r in runs)
            if name.startswith("casadi-hpipm"):
                conic_builds.append((N, t_build))
            cost = evaluator._reduced_cost(X, U)
            base = base or (cost, t_build, t_solve)
            defect = max(np.abs(X[1:] - X[:-1] @ st.A.T - U @ st.Bd.T).max(), np.abs(X[0] - problem.x0).max(),
                         np.abs(X[-1] - problem.xN).max(), np.abs(U).max() - problem.u_max)
            print(f"N = {N:6d} {name:22s} build {t_build:7.3f} s ({t_build / base[1]:7.1f}x)  solve {t_solve:7.3f} s "
                  f"({t_solve / base[2]:5.1f}x)  total {(t_build + t_solve) / (base[1] + base[2]):6.1f}x  "
                  f"cost {cost:.15f}  rel {(cost - base[0]) / abs(base[0]):+.1e}  infeas {defect:.0e}  {status}")
    print(f"calibration loop at the end: {calibration():.2f} s; wall time {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
