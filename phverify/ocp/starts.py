"""Initial guesses for the DT-OCP: the start portfolio of a nonlinear solve.

IPOPT finds local minima; which one depends on the start. Each function here returns
a guess (X of shape (N + 1, n), U of shape (N, m)) built from what is known about the
problem's geometry: the manifold M, a zero-cost steady state, the previous horizon's
optimum, the next longer horizon's optimum cut short (the sweep's downward pass), the
control construction of Theorem 15 (sum turnpike), or seeded random data (random states and
inputs on short horizons, a rest at a random point of M on long ones).
A linear model's QP is convex, so one start suffices there (see :func:`portfolio`).
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from phverify.numeric.compile import NumericModel

Guess = tuple[np.ndarray, np.ndarray]
RANDOM_STARTS = 6          # seeded random starts per horizon N <= RANDOM_STARTS_UP_TO (nonlinear models)
RANDOM_STARTS_UP_TO = 40   # beyond it one random rest start (random_rest_point): continuation carries the rest
EXTRA_RANDOM_STARTS = 6    # more seeded random starts (a stream of their own) on the sweep's shortest horizon
NEAR_RANDOM_STARTS = 6     # seeded random starts in the box of the ends (endpoint_box), N <= RANDOM_STARTS_UP_TO
ENDPOINT_MARGIN = 1.0      # the margin of that box around x_0 and x_N


def affine_input(compiled: NumericModel, x: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The input u minimising ||f(x, u) - target|| (both schemes' steps are affine in u)."""
    m = compiled.model.m
    f0 = np.array(compiled.step(x, np.zeros(m))).ravel()
    cols = [np.array(compiled.step(x, e)).ravel() - f0 for e in np.eye(m)]
    u, *_ = np.linalg.lstsq(np.column_stack(cols), target - f0, rcond=None)
    return u


def steady_input(compiled: NumericModel, x: np.ndarray) -> np.ndarray:
    """The input that holds x best: argmin_u ||f(x, u) - x||."""
    return affine_input(compiled, x, x)


def straight_line(N: int, x0: np.ndarray, xN: np.ndarray, m: int) -> Guess:
    """States on the straight line from x0 to xN, zero input."""
    s = np.linspace(0, 1, N + 1)[:, None]
    return (1 - s) * x0 + s * xN, np.zeros((N, m))


def zero(N: int, x0: np.ndarray, xN: np.ndarray, m: int) -> Guess:
    """All interior states and inputs zero (the origin is a zero-cost steady state)."""
    X = np.zeros((N + 1, x0.size))
    X[0], X[-1] = x0, xN
    return X, np.zeros((N, m))


def rest_point(x0, project: Callable) -> np.ndarray:
    """The point of M nearest x0 (the origin when the nearest-point solve failed): where the
    manifold starts rest. Computed once per sweep, since x0 is the same for every horizon."""
    p = project(np.asarray(x0, dtype=float)[None])[0]
    return p if np.all(np.isfinite(p)) else np.zeros(len(x0))


def rest_on_manifold(compiled: NumericModel, N: int, x0, xN, p: np.ndarray) -> Guess:
    """Jump from x0 to the rest point p of M in one step, hold p by the steady input u_bar,
    leave for xN in the last step (the turnpike shape of Definition 12)."""
    X = np.repeat(p[None], N + 1, axis=0)
    X[0], X[-1] = x0, xN
    U = np.repeat(steady_input(compiled, p)[None], N, axis=0)
    U[0] = affine_input(compiled, x0, p)
    U[-1] = affine_input(compiled, p, xN)
    return X, U


def manifold_bridge(N: int, x0, xN, m: int, rest: np.ndarray) -> Guess:
    """Go straight to the rest point of M in a quarter of the horizon, rest, then go to xN."""
    knots = [0, N / 4, 3 * N / 4, N]
    points = np.array([x0, rest, rest, xN])
    k = np.arange(N + 1)
    X = np.column_stack([np.interp(k, knots, points[:, i]) for i in range(len(x0))])
    return X, np.zeros((N, m))


def continuation(compiled: NumericModel, previous_x, previous_u, N: int, previous_dist) -> Guess:
    """Hold the previous horizon's optimum at its point nearest M (``previous_dist`` holds
    dist(x_k, M) along it) for the N - N_prev extra steps."""
    extra = N - len(previous_u)
    k = int(np.argmin(previous_dist[1:-1])) + 1 if len(previous_u) > 1 else 0
    x_rest = previous_x[k]
    u_rest = steady_input(compiled, x_rest)
    X = np.vstack([previous_x[:k + 1], np.repeat(x_rest[None], extra, axis=0), previous_x[k + 1:]])
    U = np.vstack([previous_u[:k], np.repeat(u_rest[None], extra, axis=0), previous_u[k:]])
    return X, U


def compressed(longer_x, longer_u, N: int) -> Guess:
    """The longer horizon's optimum cut to N steps (the inverse of :func:`continuation`): the
    N' - N consecutive steps x_{j+1} .. x_{j+N'-N} are removed where they create the smallest
    defect, ||x_j - x_{j+N'-N}|| (on the turnpike, in the resting stretch near M), so the
    approach and the departure stay as they were; the input that left x_{j+N'-N} now leaves x_j."""
    cut = len(longer_u) - N
    if cut <= 0:
        raise ValueError(f"a guess for N = {N} cannot be cut from a horizon of {len(longer_u)} steps")
    j = int(np.argmin(np.linalg.norm(longer_x[:N] - longer_x[cut:cut + N], axis=1)))
    X = np.vstack([longer_x[:j + 1], longer_x[j + 1 + cut:]])
    U = np.vstack([longer_u[:j], longer_u[j + cut:]])
    return X, U


def construction(legs, N: int, x_bar: np.ndarray, u_bar: np.ndarray) -> Guess | None:
    """The control of eq. control_construction (Theorem 15): the first leg x0 -> x_bar,
    rest at x_bar, the second leg x_bar -> xN. Feasible whenever both legs are, so the
    best optimum of a horizon N >= k1 + k2 costs at most C_1."""
    first, second = legs
    rest = N - len(first.u) - len(second.u)
    if rest < 0:
        return None
    X = np.vstack([first.x, np.repeat(x_bar[None], rest, axis=0), second.x[1:]])
    U = np.vstack([first.u, np.repeat(u_bar[None], rest, axis=0), second.u])
    return X, U


def random_rest_point(lower, upper, project: Callable, rng: np.random.Generator) -> np.ndarray:
    """A seeded random point of the box [lower, upper] moved to its nearest point of M (the origin when
    that solve failed): where a random rest start (:func:`rest_on_manifold`) rests. On a long horizon a
    random start explores where on M the optimum rests, which is what tells the local optima of a long
    transfer apart; white-noise states over hundreds of steps cost IPOPT thousands of iterations there
    and, on the cases of cases/, never gave the best optimum beyond RANDOM_STARTS_UP_TO."""
    return rest_point(rng.uniform(lower, upper), project)


def endpoint_box(x0, xN) -> tuple[np.ndarray, np.ndarray]:
    """The box spanned by x_0 and x_N with ENDPOINT_MARGIN around it: random states at the scale of the
    transfer itself (the region V of the sampled checks is larger: its corners scale the ends by 1.5)."""
    x0, xN = np.asarray(x0, dtype=float), np.asarray(xN, dtype=float)
    return np.minimum(x0, xN) - ENDPOINT_MARGIN, np.maximum(x0, xN) + ENDPOINT_MARGIN


def random_start(N: int, x0, xN, m: int, lower, upper, u_bound: float | np.ndarray, rng: np.random.Generator) -> Guess:
    """Seeded random interior states in the box [lower, upper] and inputs in [-u_bound, u_bound]."""
    X = rng.uniform(lower, upper, size=(N + 1, len(x0)))
    X[0], X[-1] = x0, xN
    return X, rng.uniform(-u_bound, u_bound, size=(N, m))
