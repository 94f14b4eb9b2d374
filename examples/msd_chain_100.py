"""A mass-spring-damper chain with n = 100 states and two inputs, declared from NumPy matrices
(``PHSystem.from_matrices``): the size of the single mass-spring-damper chain of the
PortHamiltonianBenchmarkSystems collection, generated here (no download).

50 masses m_i = 4 in a row between two walls, neighbours and walls joined by springs k = 4, each
mass damped to the ground by c = 1/2; forces u_1, u_2 act on masses 1 and 2. State x = (q, p):
displacements q and momenta p, H = 1/2 q^T K q + 1/2 p^T M^{-1} p with K = k tridiag(-1, 2, -1)
(positive definite: both ends are tied to walls), J = [[0, I], [-I, 0]], R = diag(0, c I),
B = [0; e_1 e_2]. All entries are integers or exact rationals, so every proof stays exact.

    phverify check examples/msd_chain_100.py --checks structure,energy,manifold,dissipativity

takes about 7 s here (both schemes, every finding proved or, for the midpoint rule, failed as
Proposition 4 predicts). The turnpike at this size is the open part of the scale work:

- N = 10, 20, 40 are unreachable whatever the input and are proved so by the rank certificate
  modulo a prime in a fraction of a second, before any solve: the two forces act on neighbouring
  masses, so the reachable subspace grows by one dimension per step after the first two (exact
  ranks 2, 4, 5, 6 of the first Krylov blocks) and has dimension at most N + 2 < n; from N = 98
  on it is all of R^100 (rank 100 modulo the prime), so only the input bound can then stand in the way;
- a reachable transfer of this chain is ill-conditioned in double precision (the multipliers of
  x_N = 0 reach 10^6 already at 20 masses): the structured QP then reports Inaccurate_Solution
  (its a posteriori cost-error estimate exceeds the turnpike's 1e-7 tolerance) instead of a cost
  that would be wrong in the third digit, so a turnpike over such horizons is inconclusive, not passed (measured on the 40-state chain);
- Theorem 15's legs are tried at up to 8 n = 800 steps: a 1600-step leg's banded KKT matrix would
  take 1.5 GiB, beyond the structured QP's 1 GiB budget (``phverify.ocp.linear_qp.BAND_BUDGET``).
  Each is a large banded solve; with legs up to 1600 steps the turnpike took more than ten minutes.
"""
from fractions import Fraction

import numpy as np

import phverify

MASSES = 50
n = 2 * MASSES
stiffness = 4 * (2 * np.eye(MASSES, dtype=int) - np.eye(MASSES, k=1, dtype=int) - np.eye(MASSES, k=-1, dtype=int))
J = np.block([[np.zeros((MASSES, MASSES), dtype=int), np.eye(MASSES, dtype=int)],
              [-np.eye(MASSES, dtype=int), np.zeros((MASSES, MASSES), dtype=int)]])
R = np.zeros((n, n), dtype=object)
R[MASSES:, MASSES:] = np.diag([Fraction(1, 2)] * MASSES)
Q = np.zeros((n, n), dtype=object)
Q[:MASSES, :MASSES] = stiffness
Q[MASSES:, MASSES:] = np.diag([Fraction(1, 4)] * MASSES)
B = np.zeros((n, 2), dtype=int)
B[MASSES, 0] = B[MASSES + 1, 1] = 1

system = phverify.PHSystem.from_matrices(J, R, Q, B, name=f"mass-spring-damper chain, {MASSES} masses, 2 inputs")
x0 = [0.0] * n
x0[0] = 0.5                      # mass 1 displaced
problem = phverify.TransitionProblem(x0=x0, xN=[0.0] * n, u_max=10, horizons=(10, 20, 40))
