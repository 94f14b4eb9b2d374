"""The property registry: every property is declared once, as the ``SPEC`` of its module
(:class:`phverify.properties.spec.PropertySpec`); :data:`REGISTRY` orders them from their
``requires`` and ``after``. :mod:`phverify.properties` exposes these names lazily."""
from __future__ import annotations

from phverify.properties import (
    assumption_8,
    closed_loop,
    energy_balance,
    invertibility,
    manifold,
    steady_state,
    strict_dissipativity,
    turnpike,
)
from phverify.properties.groups import GROUPS
from phverify.properties.spec import PropertySpec


def _ordered(specs: list[PropertySpec]) -> tuple[PropertySpec, ...]:
    """The specs in declaration order, each after the properties it requires (a stable
    topological order); a requirement that is not declared, or a circle, is a programming error."""
    by_name = {s.name: s for s in specs}
    done: list[PropertySpec] = []

    def place(spec: PropertySpec, trail: tuple[str, ...]) -> None:
        if spec in done:
            return
        if spec.name in trail:
            raise RuntimeError(f"properties require each other in a circle: {' -> '.join(trail + (spec.name,))}")
        for name in spec.requires + spec.after:
            if name not in by_name:
                raise RuntimeError(f"property {spec.name!r} requires the undeclared property {name!r}")
            place(by_name[name], trail + (spec.name,))
        done.append(spec)

    for spec in specs:
        place(spec, ())
    return tuple(done)


REGISTRY: tuple[PropertySpec, ...] = _ordered([
    invertibility.SPEC, energy_balance.SPEC, manifold.SPEC, assumption_8.SPEC, strict_dissipativity.SPEC,
    steady_state.SPEC, turnpike.SPEC, closed_loop.SPEC])
BY_NAME = {spec.name: spec for spec in REGISTRY}
ALIASES = {alias: spec.name for spec in REGISTRY for alias in spec.aliases}   # former name -> name
GROUP_OF = {spec.name: spec.group for spec in REGISTRY}
assert set(GROUP_OF.values()) <= set(GROUPS)


def groups_needed(names) -> set[str]:
    """The ``--checks`` groups that checking the properties ``names`` takes: their own groups
    and those of everything they require, transitively."""
    groups: set[str] = set()
    todo = [spec_of(n) for n in names]
    while todo:
        s = todo.pop()
        groups.add(s.group)
        todo += [BY_NAME[r] for r in s.requires]
    return groups


def spec_of(name: str) -> PropertySpec:
    """The spec of property ``name`` (a former name is accepted)."""
    return BY_NAME[ALIASES.get(name, name)]
