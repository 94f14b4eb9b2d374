"""Paper, Example 2 (from Karsai et al. 2024, Example 17): a nonlinear pH system with
state-dependent damping R(x) = diag((4||x||^2 + 1)^2 / 4, 0) and Q = diag(2, 1).

The paper's claims: J_-(x) = [[1 + (4||x||^2+1)^2/4, -1/2], [1, 1]] and
F(x) = h1/h2 (2 x1 + x2, 0) with h1 = 8||x||^2 + 2, h2 = 16||x||^4 + 8||x||^2 + 7,
and turnpike behaviour w.r.t. M = {2 x1 + x2 = 0} (Fig. 2). The implicit midpoint rule
of the paper is defined for linear systems only.

What to look for in the turnpike section and figures (the paper's Fig. 2): the best
optimum found jumps from x0 onto M in one step, stays on M for almost the whole horizon,
drifting slowly along it to the point of M from which one last step reaches xN (the input
moves x1 only, so that point has the x2 of xN), and leaves, so sum_k dist^2 hardly changes
with N. Its cost approaches the energy lower bound H(xN) - H(x0) + h||F(x0)||^2, the gap
shrinking roughly like 1/N (the "gap" column). Other starts end at worse local minima,
some of which make an excursion to |x1| ~ u_max (where ||F(x)||^2 ~ 1/||x||^2 is small)
at a *higher* cost and with far larger sums; an earlier version of phverify reported those. The case
paper_example_2_state_bound adds |x_i| <= 3: that box is inactive at the best optimum.
"""
import sympy as sp

import phverify

x1, x2 = sp.symbols("x1 x2")
norm2 = x1**2 + x2**2

system = phverify.PHSystem(
    states=(x1, x2),
    J=[[0, 1], [-1, 0]],
    R=[[(4 * norm2 + 1) ** 2 / 4, 0], [0, 0]],
    Q=[[2, 0], [0, 1]],
    B=[[1], [0]],
    name="paper Example 2: nonlinear damping",
)

problem = phverify.TransitionProblem(x0=(2, 1), xN=(1, 1), u_max=50, horizons=(10, 20, 40, 80, 160, 320, 640))

step = 1

# Closed-loop energy-optimal MPC (`phverify mpc`): no terminal condition, K = 40 steps.
mpc = phverify.MPCProblem(x0=(2, 1), terminal="none", horizons=(5, 10, 20, 40), steps=40)
