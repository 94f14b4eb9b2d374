"""The case file forgets to define `system`."""
import sympy as sp

import phverify

x1, x2 = sp.symbols("x1 x2")

sys_tem = None
