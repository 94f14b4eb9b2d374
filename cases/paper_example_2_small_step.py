"""Paper, Example 2 with a small step h = 1/10 (docs/design.md, "Mathematics").

The DDR manifold depends on h: M_h = {2 x1 + h x2 = 0}, which tends to the
continuous-time conservative subspace ker R^{1/2} Q = {x1 = 0} as h -> 0. With
N = 100 steps (time T = 10) the optimal trajectory should go from x1 = 2 to near
x1 = 0, stay there, and end at x1 = 1, like the continuous-time solution.
"""
from pathlib import Path

import phverify

# the same system as Example 2, loaded from its case file so the two cannot drift apart
system = phverify.load_case(Path(__file__).with_name("paper_example_2.py")).system

problem = phverify.TransitionProblem(x0=(2, 1), xN=(1, 1), u_max=50, horizons=(25, 50, 100))

step = 0.1
