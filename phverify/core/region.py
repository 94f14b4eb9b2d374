"""Boxes of state space on which sampled checks run, and deterministic samples of them."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Box:
    """The box {x : lower <= x <= upper} (componentwise)."""

    lower: tuple
    upper: tuple

    @classmethod
    def around(cls, points, n: int, margin: float = 1.0, scale: float = 1.5) -> Box:
        """A symmetric box that contains ``points`` scaled by ``scale`` plus ``margin``.

        Without points it is [-margin, margin]^n.
        """
        radius = np.full(n, margin)
        for p in points:
            radius = np.maximum(radius, scale * np.abs(np.asarray(p, dtype=float)) + margin)
        return cls(tuple(-radius), tuple(radius))

    def sample(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """``count`` points drawn uniformly, plus the centre: shape (count + 1, n)."""
        lo, hi = np.asarray(self.lower), np.asarray(self.upper)
        points = rng.uniform(lo, hi, size=(count, lo.size))
        return np.vstack([points, (lo + hi)[None] / 2])

    def contains(self, X: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        X = np.atleast_2d(X)
        return np.all((X >= np.asarray(self.lower) - tol) & (X <= np.asarray(self.upper) + tol), axis=1)

    def describe(self) -> str:
        parts = [f"[{lo:g}, {hi:g}]" for lo, hi in zip(self.lower, self.upper)]
        return " x ".join(parts)

    def to_json(self) -> dict:
        return {"lower": list(self.lower), "upper": list(self.upper)}
