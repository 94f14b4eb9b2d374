"""Discretisation schemes. Each module exposes NAME and ``discretize(system, h)``."""
from __future__ import annotations

from ..errors import DeclarationError
from . import ddr, midpoint
from .base import DiscreteModel, LinearMaps, exact_step

SCHEMES = {ddr.NAME: ddr, midpoint.NAME: midpoint}


def discretize(system, scheme: str = "ddr", step=1) -> DiscreteModel:
    """The discrete-time model of ``system`` under ``scheme`` with step size ``step``."""
    if scheme not in SCHEMES:
        raise DeclarationError(f"unknown scheme {scheme!r}", f"use one of {', '.join(SCHEMES)}")
    return SCHEMES[scheme].discretize(system, exact_step(step))


__all__ = ["SCHEMES", "DiscreteModel", "LinearMaps", "discretize", "exact_step"]
