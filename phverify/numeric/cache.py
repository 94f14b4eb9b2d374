"""One memo per discrete model for results several checks share (a Gram matrix, a structured
solver). Keyed by id(model) with the model kept alive beside its value, so an id cannot be
reused by another model while its entry lives; bounded, cleared when full."""
from __future__ import annotations

from typing import Callable


def per_model(cache: dict, model, build: Callable, limit: int = 16):
    """build(model), computed once per model and kept in ``cache``."""
    entry = cache.get(id(model))
    if entry is None or entry[0] is not model:
        if len(cache) >= limit:
            cache.clear()
        entry = cache[id(model)] = (model, build(model))
    return entry[1]
