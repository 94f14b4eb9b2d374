"""The case file calls sys.exit (must not end phverify)."""
import sys

import sympy as sp

import phverify

x1, x2 = sp.symbols("x1 x2")

sys.exit(3)
