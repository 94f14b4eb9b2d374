"""Reference computations written independently of phverify (numpy, from the formulas of
docs/design.md), shared by the tests that compare phverify against them."""
import numpy as np


def numeric_maps(system, scheme, h):
    """x+ = A x + Bd u, y = Cy x + Dy u straight from the formulas of docs/design.md (numpy)."""
    n = system.n
    J, R, Q, B = (np.array(getattr(system, k), dtype=float) for k in "JRQB")
    K = (J - R) @ Q
    Jm, Jp = np.eye(n) - h / 2 * K, np.eye(n) + h / 2 * K
    A = np.linalg.solve(Jm, Jp)
    if scheme == "ddr":
        return A, h * B, B.T @ Q @ A, h / 2 * B.T @ Q @ B, Q
    QJi = Q @ np.linalg.inv(Jm)
    return A, h * np.linalg.solve(Jm, B), B.T @ QJi, h / 2 * B.T @ QJi @ B, Q


def qp_matrices(system, scheme, h, x0, xN, N):
    """The DT-OCP as a QP in U = (u_0, ..., u_{N-1}): cost 1/2 U^T P U + q^T U subject to G U = g
    (x_N = A^N x_0 + G U), from x_k = S_k x0 + T_k U."""
    A, Bd, Cy, Dy, _ = numeric_maps(system, scheme, h)
    n, m = Bd.shape
    x0, xN = np.asarray(x0, float), np.asarray(xN, float)
    S = [np.linalg.matrix_power(A, k) for k in range(N + 1)]
    T = [np.zeros((n, m * N)) for _ in range(N + 1)]
    for k in range(1, N + 1):
        T[k] = A @ T[k - 1]
        T[k][:, (k - 1) * m:k * m] += Bd
    P = np.zeros((m * N, m * N))
    q = np.zeros(m * N)
    for k in range(N):
        E = np.zeros((m, m * N))
        E[:, k * m:(k + 1) * m] = np.eye(m)
        # h u_k^T Cy (S_k x0 + T_k U) + h u_k^T Dy u_k
        quad = h * (E.T @ Cy @ T[k] + E.T @ Dy @ E)
        P += quad + quad.T
        q += h * E.T @ Cy @ S[k] @ x0
    return P, q, T[N], xN - S[N] @ x0


def qp_optimum(system, scheme, h, x0, xN, N, with_uniqueness=False):
    """min sum_k h u_k^T (Cy x_k + Dy u_k) s.t. x_{k+1} = A x_k + Bd u_k, x_0, x_N fixed,
    as a QP in U = (u_0, ..., u_{N-1}) solved through its KKT system: (cost, U), and with
    ``with_uniqueness`` whether U is the only optimum (the Hessian P positive definite on ker G)."""
    P, q, G, g = qp_matrices(system, scheme, h, x0, xN, N)
    n = G.shape[0]
    kkt = np.block([[P, G.T], [G, np.zeros((n, n))]])
    sol, *_ = np.linalg.lstsq(kkt, np.concatenate([-q, g]), rcond=None)
    U = sol[:P.shape[0]]
    assert np.allclose(G @ U, g, atol=1e-9), "x_N not reachable in N steps"
    cost = 0.5 * U @ P @ U + q @ U
    if not with_uniqueness:
        return cost, U
    return cost, U, not flat_directions(P, G)


def flat_directions(P, G):
    """A basis of the directions d with G d = 0 along which the cost is flat (d^T P d = 0): the
    optimal set of the QP is U* + span of them."""
    _, s, Vt = np.linalg.svd(G)
    Z = Vt[int(np.sum(s > 1e-10 * max(1.0, s.max(initial=0.0)))):].T       # ker G
    if not Z.shape[1]:
        return []
    values, vectors = np.linalg.eigh(Z.T @ P @ Z)
    return [Z @ w for w, value in zip(vectors.T, values) if value <= 1e-9 * max(1.0, np.abs(P).max())]


def exact_maps(system, scheme, h):
    """The maps of :func:`numeric_maps` in exact rationals (sympy), from the same formulas."""
    import sympy as sp
    n = system.n
    J, R, Q, B = (sp.Matrix(getattr(system, k)) for k in "JRQB")
    h = sp.Rational(h)
    K = (J - R) * Q
    Jm, Jp = sp.eye(n) - h / 2 * K, sp.eye(n) + h / 2 * K
    Jm_inv = Jm.inv()
    A = Jm_inv * Jp
    if scheme == "ddr":
        return A, h * B, B.T * Q * A, h / 2 * B.T * Q * B
    return A, h * Jm_inv * B, B.T * Q * Jm_inv, h / 2 * B.T * Q * Jm_inv * B


def _rational(v):
    """A number as the rational it prints as (a float's decimal, as case files are read)."""
    import sympy as sp
    return sp.Rational(repr(v)) if isinstance(v, float) else sp.Rational(v)


def high_precision_qp_optimum(system, scheme, h, x0, xN, N, bits=400):
    """The optimum of :func:`qp_optimum` (the supply cost itself, no dissipation form) as a rigorous
    arb ball: the exact maps enclosed at ``bits`` of precision, the condensed KKT system solved in
    ball arithmetic (python-flint). An independent reference where double precision is not
    accurate (ill-conditioned transfers)."""
    import flint
    import sympy as sp

    def ball(M):
        M = sp.Matrix(M)
        return flint.arb_mat(M.rows, M.cols, [flint.arb(flint.fmpq(int(v.p), int(v.q))) for v in M])

    def selector(k, m, cols):
        E = flint.arb_mat(m, cols)
        for i in range(m):
            E[i, k * m + i] = 1
        return E

    old = flint.ctx.prec
    flint.ctx.prec = bits
    try:
        A, Bd, Cy, Dy = (ball(M) for M in exact_maps(system, scheme, h))
        n, m = Bd.nrows(), Bd.ncols()
        cols = m * N
        S_x0 = ball(sp.Matrix([_rational(v) for v in x0]))     # A^k x0
        T = flint.arb_mat(n, cols)                                # x_k = A^k x0 + T_k U
        P, q = flint.arb_mat(cols, cols), flint.arb_mat(cols, 1)
        hb = flint.arb(flint.fmpq(int(sp.Rational(h).p), int(sp.Rational(h).q)))
        for k in range(N):
            E = selector(k, m, cols)
            quad = hb * (E.transpose() * (Cy * T + Dy * E))
            P += quad + quad.transpose()
            q += hb * (E.transpose() * (Cy * S_x0))
            T = A * T + Bd * E
            S_x0 = A * S_x0
        g = ball(sp.Matrix([_rational(v) for v in xN])) - S_x0
        kkt = flint.arb_mat(cols + n, cols + n)
        rhs = flint.arb_mat(cols + n, 1)
        for i in range(cols):
            rhs[i, 0] = -q[i, 0]
            for j in range(cols):
                kkt[i, j] = P[i, j]
            for j in range(n):
                kkt[i, cols + j] = T[j, i]
                kkt[cols + j, i] = T[j, i]
        for j in range(n):
            rhs[cols + j, 0] = g[j, 0]
        sol = kkt.solve(rhs)
        U = flint.arb_mat(cols, 1, [sol[i, 0] for i in range(cols)])
        return (U.transpose() * P * U)[0, 0] / 2 + (q.transpose() * U)[0, 0]
    finally:
        flint.ctx.prec = old


def ddr_maps_casadi(J, R, Q, B, h):
    """Proposition 7's explicit DDR in CasADi, from the formulas of docs/design.md and nothing of
    phverify: J(x), R(x) callables of a CasADi column x, Q, B constant numpy arrays; returns
    (step(x, u), stage_cost(x, u)) with w = J_-(x)^{-1} x, J_- = I - h/2 (J - R) Q,
    x^aut = 2 w - x, x+ = x^aut + h B u and l = h u^T (B^T Q x^aut + h/2 B^T Q B u)."""
    import casadi as ca
    n, m = B.shape
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
    K = J(x) - R(x)
    Jm = ca.SX.eye(n) - h / 2 * ca.mtimes(K, ca.DM(Q))
    w = ca.solve(Jm, x)
    aut = 2 * w - x
    y = ca.mtimes(ca.DM(B.T @ Q), aut) + h / 2 * ca.mtimes(ca.DM(B.T @ Q @ B), u)
    step = ca.Function("step", [x, u], [aut + h * ca.mtimes(ca.DM(B), u)])
    stage = ca.Function("stage", [x, u], [h * ca.dot(u, y)])
    return step, stage


def opti_multistart(step, stage, x0, xN, u_max, N, starts=24, seed=0, margin=1.0):
    """The best cost of ``starts`` IPOPT solves of min sum_k stage(x_k, u_k) s.t. x_{k+1} = step(x_k, u_k),
    x_0 = x0, x_N = xN, |u_k| <= u_max, posed with plain CasADi Opti: the straight line with zero input,
    then seeded random states in the box spanned by x0 and xN (widened by ``margin``) and random inputs
    in the bound. Returns (best cost, number of successful solves)."""
    import casadi as ca
    x0, xN = np.asarray(x0, float), np.asarray(xN, float)
    n, m = x0.size, step.size1_in(1)
    opti = ca.Opti()
    X, U = opti.variable(n, N + 1), opti.variable(m, N)
    opti.minimize(sum(stage(X[:, k], U[:, k]) for k in range(N)))
    for k in range(N):
        opti.subject_to(X[:, k + 1] == step(X[:, k], U[:, k]))
    opti.subject_to(X[:, 0] == x0)
    opti.subject_to(X[:, N] == xN)
    opti.subject_to(opti.bounded(-u_max, ca.vec(U), u_max))
    opti.solver("ipopt", {"print_time": 0},
                {"print_level": 0, "sb": "yes", "tol": 1e-10, "max_iter": 3000})
    rng = np.random.default_rng(seed)
    lo, hi = np.minimum(x0, xN) - margin, np.maximum(x0, xN) + margin
    best, solved = np.inf, 0
    for k in range(starts):
        if k == 0:
            Xg, Ug = np.linspace(x0, xN, N + 1).T, np.zeros((m, N))
        else:
            Xg, Ug = rng.uniform(lo, hi, (N + 1, n)).T, rng.uniform(-u_max, u_max, (m, N))
        opti.set_initial(X, Xg)
        opti.set_initial(U, Ug)
        try:
            sol = opti.solve()
        except RuntimeError:         # IPOPT failed from this start: it does not count
            continue
        solved += 1
        best = min(best, float(sol.value(opti.f)))
    return best, solved


def sparse_qp_cost(system, scheme, h, x0, xN, N, tikhonov=1e-13):
    """The equality-constrained DT-OCP's optimal supply, built with scipy.sparse from J, R, Q, B
    alone (docs/design.md): variables (x_0..x_N, w_0..w_{N-1}, u_0..u_{N-1}), the energy balance's
    cost H(x_N) - H(x_0) + sum_k h w_k^T Q R Q w_k, and the scheme's step
    midpoint: J_- x_{k+1} = J_+ x_k + h B u_k with w_k = (x_k + x_{k+1}) / 2;
    DDR (Proposition 7): J_- w_k = x_k and x_{k+1} = J_+ w_k + h B u_k.
    The KKT matrix with a Tikhonov term (`tikhonov` times the Hessian's scale on the variables, none
    on the multipliers) is factored by scipy's splu with its own pivoting, and the proximal-point
    iteration z <- z + K_t^{-1} (b - K z) on the unregularised K removes the term's bias (on an
    ill-conditioned transfer it moved the cost by 0.4 %)."""
    import scipy.sparse as sps
    from scipy.sparse.linalg import splu
    J, R, Q, B = (sps.csr_matrix(np.array(getattr(system, k), dtype=float)) for k in "JRQB")
    n, m = B.shape
    I = sps.eye(n, format="csr")
    Jm, Jp = I - h / 2 * (J - R) @ Q, I + h / 2 * (J - R) @ Q
    nx, nw = (N + 1) * n, N * n
    size = nx + nw + N * m
    def x(k): return slice(k * n, (k + 1) * n)
    def w(k): return slice(nx + k * n, nx + (k + 1) * n)
    def u(k): return slice(nx + nw + k * m, nx + nw + (k + 1) * m)
    rows, rhs = [], []
    def row(pairs, value):
        C = sps.lil_matrix((n, size))
        for where, M in pairs:
            C[:, where] = M
        rows.append(C.tocsr())
        rhs.append(value)
    for k in range(N):
        if scheme == "midpoint":
            row([(x(k + 1), Jm), (x(k), -Jp), (u(k), -h * B)], np.zeros(n))
            row([(w(k), 2 * I), (x(k), -I), (x(k + 1), -I)], np.zeros(n))
        else:
            row([(w(k), Jm), (x(k), -I)], np.zeros(n))
            row([(x(k + 1), I), (w(k), -Jp), (u(k), -h * B)], np.zeros(n))
    row([(x(0), I)], np.asarray(x0, float))
    row([(x(N), I)], np.asarray(xN, float))
    C = sps.vstack(rows).tocsr()
    P = sps.block_diag([sps.csr_matrix((nx, nx))] + [2 * h * Q @ R @ Q] * N + [sps.csr_matrix((N * m, N * m))])
    eps = tikhonov * abs(P).max()
    K = sps.bmat([[P, C.T], [C, None]], format="csc")
    lu = splu(sps.bmat([[P + eps * sps.eye(size), C.T], [C, None]], format="csc"))
    b = np.concatenate([np.zeros(size), *rhs])
    z = np.zeros(len(b))
    for _ in range(100):
        dz = lu.solve(b - K @ z)
        z += dz
        if np.abs(dz).max() <= 1e-14 * (1 + np.abs(z).max()):
            break
    z = z[:size]
    X, W = z[:nx].reshape(N + 1, n), z[nx:nx + nw].reshape(N, n)
    dH = 0.5 * X[-1] @ (Q @ X[-1]) - 0.5 * X[0] @ (Q @ X[0])
    return float(dH + h * np.einsum("ki,ki->", W, (Q @ R @ Q @ W.T).T))
