"""`system` is a dict, not a phverify.PHSystem."""
import sympy as sp

import phverify

x1, x2 = sp.symbols("x1 x2")

system = {"J": [[0, 1], [-1, 0]], "R": [[1, 0], [0, 0]]}
