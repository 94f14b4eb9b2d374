"""expect names a scheme that does not exist."""
import sympy as sp

import phverify

x1, x2 = sp.symbols("x1 x2")

system = phverify.PHSystem(
    states=(x1, x2),
    J=[[0, 1], [-1, 0]],
    R=[[1, 0], [0, 0]],
    Q=[[1, 0], [0, 1]],
    B=[[1], [0]],
)

problem = phverify.TransitionProblem(x0=(1, 0), xN=(0, 1), u_max=10, horizons=(5, 10))

expect = {"leapfrog": {"turnpike": "failed"}}
