"""A damped pendulum with a non-quadratic Hamiltonian H = p^2/(2 m) + m g l (1 - cos q)
(angle q, angular momentum p), viscous friction d on p and a torque input on p.

H is not quadratic, so the DDR is the implicit one of Definition 5 with the mean-value
(AVF) discrete gradient; the paper's Theorems 9 and 15 are proved for quadratic H only,
so the dissipativity and turnpike findings are numerical evidence. On M the friction
does no work, grad_bar_p H = 0: there p^aut = -p and q^aut = q, which gives
M = {2 p = h m g l sin q} (here h = 1/2, m = g = l = 1) — the report's figure shows the
numerically traced M on that curve.
"""
import sympy as sp

import phverify

q, p = sp.symbols("q p")
m, g, l, d = sp.symbols("m g l d", positive=True)

system = phverify.PHSystem(
    states=(q, p),
    J=[[0, 1], [-1, 0]],
    R=[[0, 0], [0, d]],
    H=p**2 / (2 * m) + m * g * l * (1 - sp.cos(q)),
    B=[[0], [1]],
    params={m: 1, g: 1, l: 1, d: sp.Rational(1, 2)},
    name="damped pendulum",
)

problem = phverify.TransitionProblem(x0=(1, 0), xN=(-0.5, 0.2), u_max=2, horizons=(10, 20, 40, 80, 160))

step = sp.Rational(1, 2)
