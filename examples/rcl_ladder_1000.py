"""An RCL ladder network (a lossy transmission line, lumped) with n = 1000 states, declared from
scipy.sparse matrices: the size of the RCL ladder of the PortHamiltonianBenchmarkSystems collection,
generated here (no download). The float parameters are read exactly as they print (0.1 -> 1/10).

500 sections; section i has an inductor L = 1/2 in series with a resistor r = 1/10 (flux phi_i,
current I_i = phi_i / L from node i - 1 to node i) and a capacitor C = 1/4 from node i to ground
(charge q_i, voltage V_i = q_i / C); the last node is loaded by a conductance g = 1/2, the first is
driven by a voltage source u (node 0). With x = (q_1, phi_1, ..., q_500, phi_500), H = sum q_i^2 / (2C)
+ phi_i^2 / (2L) and e = Q x = (V_i, I_i):

    phi_i' = V_(i-1) - V_i - r I_i   (V_0 = u),     q_i' = I_i - I_(i+1) - [i = 500] g V_500,

i.e. x' = (J - R) Q x + B u with J skew (the interconnection), R = diag(r on the fluxes, g on the
last charge) and B = e_(phi_1); the output y = B^T Q x = I_1 is the current drawn from the source.
The resistors leave the charges of nodes 1..499 undamped, so M is a proper subspace.

    phverify check examples/rcl_ladder_1000.py --checks structure,energy,manifold,dissipativity

Beyond 120 states the DDR and the midpoint rule work in their sparse step coordinates, so every
finding stays exact (the midpoint rule's strict dissipativity fails as Proposition 4 predicts).
The turnpike (all checks: about 4.5 minutes here) is inconclusive for both schemes. One input
reaches at most N dimensions in N steps, and the rank certificate modulo a prime proves the
DDR's x_N unreachable at every horizon (N = 10 ... 160 after the sweep extends them). For the
midpoint rule it does so up to N = 40 but does not decide N = 80 and 160, where the sparse
step-coordinate QP (|u| <= 10) ends at its iteration limit after about 100 s each (a transfer of
1000 states through one input is that ill-conditioned), so those horizons stay unsolved.
"""
import scipy.sparse as sps

import phverify

SECTIONS = 500
n = 2 * SECTIONS
L, C, r, g = 0.5, 0.25, 0.1, 0.5      # floats become the rationals they print as: 1/2, 1/4, 1/10, 1/2


def q(i: int) -> int:          # state index of the charge of section i (1-based)
    return 2 * (i - 1)


def phi(i: int) -> int:        # state index of the flux of section i
    return 2 * (i - 1) + 1


J = sps.lil_matrix((n, n), dtype=int)
for i in range(1, SECTIONS + 1):
    J[q(i), phi(i)], J[phi(i), q(i)] = 1, -1                 # q_i' = I_i ...,  phi_i' = ... - V_i
    if i > 1:
        J[phi(i), q(i - 1)], J[q(i - 1), phi(i)] = 1, -1     # phi_i' = V_(i-1) ...,  q_(i-1)' = ... - I_i
R = sps.lil_matrix((n, n))
for i in range(1, SECTIONS + 1):
    R[phi(i), phi(i)] = r
R[q(SECTIONS), q(SECTIONS)] = g
Q = sps.lil_matrix((n, n))
for i in range(1, SECTIONS + 1):
    Q[q(i), q(i)], Q[phi(i), phi(i)] = 1 / C, 1 / L
B = sps.lil_matrix((n, 1), dtype=int)
B[phi(1), 0] = 1

system = phverify.PHSystem.from_matrices(J.tocsr(), R.tocsr(), Q.tocsr(), B.tocsr(),
                                         name=f"RCL ladder, {SECTIONS} sections")
x0 = [0.0] * n
x0[q(1)] = 0.25                       # the first capacitor charged
problem = phverify.TransitionProblem(x0=x0, xN=[0.0] * n, u_max=10, horizons=(10, 20, 40))
