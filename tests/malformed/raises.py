"""The case file's own code raises."""
import sympy as sp

import phverify

x1, x2 = sp.symbols("x1 x2")

mass = 0
stiffness = 1 / mass
