"""The properties, one module each, and their registry: every property is declared once, as the
``SPEC`` of its module (:class:`phverify.properties.spec.PropertySpec`), and everything that
lists, selects, orders or names properties reads :data:`REGISTRY` (the runner, the report, the
CLI, the plugin). ``REGISTRY``, ``BY_NAME``, ``ALIASES``, ``GROUP_OF``, ``spec_of`` and
``groups_needed`` come from :mod:`phverify.properties.registry`, imported on first use, so that
the ``--checks`` words (``GROUPS``) cost nothing to read (the command line's parser needs them)."""
from __future__ import annotations

from typing import Any

from phverify.properties.groups import DEFAULT_GROUPS, GROUPS

__all__ = ["DEFAULT_GROUPS", "GROUPS"]

_FROM_REGISTRY = ("REGISTRY", "BY_NAME", "ALIASES", "GROUP_OF", "spec_of", "groups_needed")


def __getattr__(name: str) -> Any:
    if name in _FROM_REGISTRY:
        from phverify.properties import registry
        value = getattr(registry, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
