"""Two masses joined by a spring, a damper on the first mass only, and a force on each mass:
a linear pH system with m = 2 inputs and rank R = 1 < m, so the energy-optimal input is not
pinned down by the dissipation alone. The closed-loop MPC block drives the state to the origin
with the terminal equality z_N = 0 (a zero-cost steady state of every scheme)."""
import sympy as sp

import phverify

p1, p2, q = sp.symbols("p1 p2 q")

system = phverify.PHSystem(
    states=(p1, p2, q),
    J=[[0, 0, 1], [0, 0, -1], [-1, 1, 0]],
    R=[[sp.Rational(1, 2), 0, 0], [0, 0, 0], [0, 0, 0]],
    Q=sp.diag(1, sp.Rational(1, 2), 2),
    B=[[1, 0], [0, 1], [0, 0]],
    name="two masses, one damper, two forces",
)

problem = phverify.TransitionProblem(x0=(1, -1, 0.5), xN=(0, 0.5, -0.5), u_max=(2, 1), horizons=(10, 20, 40, 80, 160))

step = sp.Rational(1, 2)

mpc = phverify.MPCProblem(x0=(1, -1, 0.5), terminal="equality", horizons=(5, 10, 20, 40), steps=60)
