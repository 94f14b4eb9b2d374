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


def qp_optimum(system, scheme, h, x0, xN, N):
    """min sum_k h u_k^T (Cy x_k + Dy u_k) s.t. x_{k+1} = A x_k + Bd u_k, x_0, x_N fixed,
    as a QP in U = (u_0, ..., u_{N-1}) solved through its KKT system."""
    A, Bd, Cy, Dy, _ = numeric_maps(system, scheme, h)
    n, m = Bd.shape
    x0, xN = np.asarray(x0, float), np.asarray(xN, float)
    # x_k = S_k x0 + T_k U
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
        P += quad + quad.T                      # cost = 1/2 U^T P U + q^T U
        q += h * E.T @ Cy @ S[k] @ x0
    G, g = T[N], xN - S[N] @ x0
    kkt = np.block([[P, G.T], [G, np.zeros((n, n))]])
    sol, *_ = np.linalg.lstsq(kkt, np.concatenate([-q, g]), rcond=None)
    U = sol[:m * N]
    assert np.allclose(G @ U, g, atol=1e-9), "x_N not reachable in N steps"
    return 0.5 * U @ P @ U + q @ U, U
