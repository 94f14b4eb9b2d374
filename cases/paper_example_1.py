"""Paper, Example 1: two equal unit masses coupled by a unit spring and a unit damper,
state (p1, p2, q), force on the first mass.

RECONSTRUCTION: the original paper's matrices (from Schaller et al. 2021, Sec. 5.1)
were not available; this system reproduces the paper's stated subspace
M = {x1 - x2 + x3 = 0} at h = 1. The paper's claim: DDR shows the subspace turnpike,
the implicit midpoint rule does not (Fig. 1); by Proposition 4 the midpoint OCP is
not strictly dissipative w.r.t. ker R^{1/2} Q J_-^{-1}.
"""
import sympy as sp

import phverify

p1, p2, q = sp.symbols("p1 p2 q")

system = phverify.PHSystem(
    states=(p1, p2, q),
    J=[[0, 0, 1], [0, 0, -1], [-1, 1, 0]],
    R=[[1, -1, 0], [-1, 1, 0], [0, 0, 0]],
    Q=sp.eye(3),
    B=[[1], [0], [0]],
    name="paper Example 1 (reconstruction): two masses, spring, damper",
)

problem = phverify.TransitionProblem(x0=(1, 1, 1), xN=(-1.2, -0.7, -1), u_max=50, horizons=(10, 20, 40, 80, 160))

step = 1

expect = {"midpoint": {"strict_dissipativity": "failed", "turnpike": "failed"}}

# What the paper states, shown beside phverify's own values in the report.
claims = {"ddr": {"kernel_dim": 1}}

# Closed-loop energy-optimal MPC (`phverify mpc`): economic MPC without terminal conditions
# (Grüne 2013) from x0, K = 60 steps, for each horizon N.
mpc = phverify.MPCProblem(x0=(1, 1, 1), terminal="none", horizons=(5, 10, 20, 40), steps=60)
