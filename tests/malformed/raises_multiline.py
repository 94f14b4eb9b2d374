"""The case file raises with a multi-line message."""
import sympy as sp

import phverify

x1, x2 = sp.symbols("x1 x2")

raise ValueError("first line\nsecond line")
