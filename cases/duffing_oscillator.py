"""A Duffing oscillator (hardening spring) H = q^2/2 + q^4/4 + p^2/2 with damping on p and
a force input: a polynomial, non-quadratic Hamiltonian, so the DDR of Definition 5 with
the mean-value discrete gradient (exact polynomial division: no singularity at
x^aut = x). Theorems 9 and 15 are proved for quadratic H only: the dissipativity and
turnpike findings are numerical evidence."""
import sympy as sp

import phverify

q, p = sp.symbols("q p")

system = phverify.PHSystem(
    states=(q, p),
    J=[[0, 1], [-1, 0]],
    R=[[0, 0], [0, sp.Rational(1, 4)]],
    H=q**2 / 2 + q**4 / 4 + p**2 / 2,
    B=[[0], [1]],
    name="Duffing oscillator",
)

problem = phverify.TransitionProblem(x0=(1, 0), xN=(-0.5, 0.5), u_max=3, horizons=(10, 20, 40, 80, 160))

step = sp.Rational(1, 2)
