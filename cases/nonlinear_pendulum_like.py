"""A nonlinear oscillator with quadratic energy H = (x1^2 + x2^2)/2 whose interconnection
and damping depend on the state: J(x) couples the states with strength 1 + x1^2 (a
gyroscopic-type nonlinearity) and the damping R(x) = diag(x2^2 + 1/2, 0) grows with
the velocity (quadratic drag plus viscous friction)."""
import sympy as sp

import phverify

x1, x2 = sp.symbols("x1 x2")

system = phverify.PHSystem(
    states=(x1, x2),
    J=[[0, 1 + x1**2], [-(1 + x1**2), 0]],
    R=[[x2**2 + sp.Rational(1, 2), 0], [0, 0]],
    H=(x1**2 + x2**2) / 2,
    B=[[1], [0]],
    name="nonlinear oscillator with state-dependent coupling and drag",
)

problem = phverify.TransitionProblem(x0=(1, 1), xN=(-0.5, 0.5), u_max=20, horizons=(10, 20, 40, 80, 160, 320))
