"""Series RLC circuit driven by a voltage source: states (flux phi of the inductor,
charge q of the capacitor), H = phi^2/(2L) + q^2/(2C), resistance Rs in series.

    phi' = -Rs phi/L - q/C + u,   q' = phi/L,   y = phi/L (the current)
"""
import sympy as sp

import phverify

phi, q = sp.symbols("phi q")
L, C, Rs = sp.symbols("L C R_s", positive=True)

system = phverify.PHSystem(
    states=(phi, q),
    J=[[0, -1], [1, 0]],
    R=[[Rs, 0], [0, 0]],
    Q=[[1 / L, 0], [0, 1 / C]],
    B=[[1], [0]],
    params={L: 0.5, C: 2, Rs: 0.8},
    name="series RLC circuit",
)

problem = phverify.TransitionProblem(x0=(1, 0.5), xN=(-0.5, 1), u_max=10, horizons=(10, 20, 40, 80, 160))

step = 0.5

# Proposition 4: the input acts on a damped port (ran B is not in ker R^(1/2) Q J_-^(-1)),
# so the implicit midpoint OCP is not strictly dissipative; DDR is.
expect = {"midpoint": {"strict_dissipativity": "failed", "turnpike": "failed"}}
