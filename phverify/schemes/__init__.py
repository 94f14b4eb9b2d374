"""Discretisation schemes. Each module exposes NAME, ``supports(system) -> reason | None`` and
``discretize(system, h, gradient)`` returning a :class:`DiscreteModel` that declares what it
is: ``linear`` (exact maps), ``implicit`` (a step residual instead of a closed-form next
state), ``dissipation_depends_on_input`` (Proposition 4 instead of Theorem 9) and
``theorems_apply`` (quadratic H, Proposition 7). Properties decide from these facts, never
from a scheme's name."""
from __future__ import annotations

from typing import Any

from phverify.core.discrete import DiscreteModel, LinearMaps, exact_step
from phverify.core.errors import DeclarationError
from phverify.schemes import ddr, euler, gauss, midpoint, zoh

SCHEMES: dict[str, Any] = {ddr.NAME: ddr, midpoint.NAME: midpoint}     # the paper's two: what a run analyses by default
# analysed when named (--scheme, schemes=, compare)
EXTRA_SCHEMES: dict[str, Any] = {gauss.NAME: gauss, euler.NAME: euler, euler.SYMPLECTIC.NAME: euler.SYMPLECTIC,
                                 zoh.NAME: zoh.SCHEME}
AVAILABLE: dict[str, Any] = {**SCHEMES, **EXTRA_SCHEMES}


def discretize(system, scheme: str = "ddr", step=1, gradient: str = "mean") -> DiscreteModel:
    """The discrete-time model of ``system`` under ``scheme`` with step size ``step``;
    ``gradient`` (mean or coordinate) chooses the DDR's discrete gradient."""
    if scheme not in AVAILABLE:
        raise DeclarationError(f"unknown scheme {scheme!r}", f"use one of {', '.join(AVAILABLE)}")
    from phverify.schemes.gradients import GRADIENTS
    if gradient not in GRADIENTS:
        raise DeclarationError(f"unknown discrete gradient {gradient!r}", f"use one of {', '.join(GRADIENTS)}")
    scheme_object = AVAILABLE[scheme]
    built_in = scheme in SCHEMES or scheme in EXTRA_SCHEMES      # these refuse with their own advice
    reason = None if built_in else scheme_object.supports(system)
    if reason:
        from phverify.core.errors import UnsupportedError
        raise UnsupportedError(str(reason), "analyse this system with another scheme")
    model = scheme_object.discretize(system, exact_step(step), gradient)
    if not isinstance(model, DiscreteModel) or model.scheme != scheme:
        got = type(model).__name__ if not isinstance(model, DiscreteModel) else f"a model of scheme {model.scheme!r}"
        raise DeclarationError(f"scheme {scheme!r}'s discretize returned {got}, not a DiscreteModel of {scheme!r}",
                               "return phverify.schemes.linear.linear_model(system, h, NAME, ...)")
    return model


__all__ = ["AVAILABLE", "EXTRA_SCHEMES", "SCHEMES", "DiscreteModel", "LinearMaps", "discretize", "exact_step"]
