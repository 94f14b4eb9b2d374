"""A series RLC circuit whose inductor saturates: flux phi, charge q,
H = (phi_s^2 / L0) log cosh(phi / phi_s) + q^2 / (2 C), so the inductor current
i = dH/dphi = (phi_s / L0) tanh(phi / phi_s) levels off for large flux. The resistor r
damps the current; the source voltage u drives the inductor loop:
phi' = -q/C - r i + u, q' = i. The log cosh term makes H non-quadratic: the DDR of
Definition 5 with the mean-value discrete gradient (a divided difference of log cosh,
evaluated without a singularity at x^aut = x). Theorems 9 and 15 are proved for quadratic
H only: the dissipativity and turnpike findings are numerical evidence."""
import sympy as sp

import phverify

phi, q = sp.symbols("phi q")
r, C, L0, phi_s = sp.symbols("r C L0 phi_s", positive=True)

system = phverify.PHSystem(
    states=(phi, q),
    J=[[0, -1], [1, 0]],
    R=[[r, 0], [0, 0]],
    H=phi_s**2 / L0 * sp.log(sp.cosh(phi / phi_s)) + q**2 / (2 * C),
    B=[[1], [0]],
    params={r: sp.Rational(1, 2), C: 1, L0: 1, phi_s: 1},
    name="RLC circuit with a saturating inductor",
)

problem = phverify.TransitionProblem(x0=(1, 0.5), xN=(-0.5, 1), u_max=5, horizons=(10, 20, 40, 80, 160))

step = sp.Rational(1, 2)
