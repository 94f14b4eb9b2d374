"""A scheme of one's own for phverify: the theta-method for linear pH systems (README, "Schemes of
your own"). Use it as

    phverify check CASE --scheme examples/theta_scheme.py            (theta = 2/3, the module's SCHEME)
    phverify check CASE --scheme theta_scheme:ThetaMethod             (with examples/ on PYTHONPATH)

or register it from an installed package under the entry-point group ``phverify.schemes``.

With A = (J - R) Q and x_theta = theta x+ + (1 - theta) x, the step is x+ = x + h (A x_theta + B u):
    (I - theta h A) x+ = (I + (1 - theta) h A) x + h B u.
Its output and dissipation follow from H(x+) - H(x) = (x_theta + (1/2 - theta)(x+ - x))^T Q (x+ - x):
    y = B^T Q x_theta,  l = h u^T y,
    d = h ||R^{1/2} Q x_theta||^2 + (theta - 1/2) ||x+ - x||_Q^2,
so H(x+) - H(x) = l - d exactly, and d >= 0 for theta >= 1/2 (theta = 1/2 is the midpoint rule).
"""
from fractions import Fraction

import sympy as sp

from phverify.schemes.linear import linear_model, linear_only


class ThetaMethod:
    """The theta-method with a rational theta in [1/2, 1]."""

    def __init__(self, theta=Fraction(2, 3)):
        self.theta = sp.Rational(theta)
        if not sp.Rational(1, 2) <= self.theta <= 1:
            raise ValueError("theta must lie in [1/2, 1] (d >= 0 needs theta >= 1/2)")
        self.NAME = f"theta_{self.theta.p}_{self.theta.q}"

    def supports(self, system):
        return linear_only(system, "the theta-method example")

    def discretize(self, system, h, gradient="mean"):
        n, m, theta = system.n, system.m, self.theta
        A = (system.J - system.R) * system.Q
        lhs = sp.eye(n) - theta * h * A
        inverse = lhs.inv()
        Ad = inverse * (sp.eye(n) + (1 - theta) * h * A)
        Bd = h * inverse * system.B
        step = sp.Matrix.hstack(Ad, Bd)                                           # x+ = step z, z = (x, u)
        mean = theta * step + (1 - theta) * sp.Matrix.hstack(sp.eye(n), sp.zeros(n, m))   # x_theta = mean z
        change = step - sp.Matrix.hstack(sp.eye(n), sp.zeros(n, m))               # x+ - x = change z
        output = system.B.T * system.Q * mean
        Q, R = system.Q, system.R
        W = h * mean.T * Q * R * Q * mean + (theta - sp.Rational(1, 2)) * change.T * Q * change
        return linear_model(system, h, self.NAME, Ad, Bd, output[:, :n], output[:, n:], W, J_minus=lhs,
                            covered_by_theorem_9=False)


SCHEME = ThetaMethod()          # the module itself is a scheme too (path/to/theta_scheme.py):
NAME, supports, discretize = SCHEME.NAME, SCHEME.supports, SCHEME.discretize
