"""Paper, Example 2 with the states boxed to |x_i| <= 3 (the set X of Definition 2).

The box excludes the worse local minima of Example 2 that make an excursion to
|x1| ~ 50 (see paper_example_2). The best optimum found without the box stays inside
it (|x_i| <= 2), so the costs and sums here must equal those of paper_example_2: the
box is inactive, and the sum turnpike holds on M = {2 x1 + x2 = 0} with sums ~ 5.
"""
from pathlib import Path

import phverify

system = phverify.load_case(Path(__file__).with_name("paper_example_2.py")).system

problem = phverify.TransitionProblem(x0=(2, 1), xN=(1, 1), u_max=50, x_max=3, horizons=(10, 20, 40, 80, 160, 320, 640))
