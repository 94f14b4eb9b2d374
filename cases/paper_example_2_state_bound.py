"""Paper, Example 2 with the states boxed to |x_i| <= 3 (the set X of Definition 2).

Without a state bound the optimum of Example 2 makes a one-step excursion to x1 ~ 50
just before the end (see paper_example_2). Inside the box that excursion is excluded:
the optimal trajectories rest on M = {2 x1 + x2 = 0} and the sum turnpike holds with a
smaller sum, at a higher optimal cost.
"""
from pathlib import Path

import phverify

system = phverify.load_case(Path(__file__).with_name("paper_example_2.py")).system

problem = phverify.TransitionProblem(x0=(2, 1), xN=(1, 1), u_max=50, x_max=3, horizons=(10, 20, 40, 80, 160, 320, 640))
