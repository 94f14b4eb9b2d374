"""The run cache: every memo table of the process, in one documented object.

Work that several checks share is computed once: the compiled CasADi twin of a discrete
model, the Gram matrix F^T F, the structured QP solver of a linear model, its Krylov data modulo a
prime and reachability verdicts, the nlpsol of a nonlinear DT-OCP per (stage Functions, horizon,
engine, options), mapped CasADi
Functions and their NumPy twins, the CasADi form of a discrete gradient, and exact
eliminations (row spaces, LDL^T decisions) that the DDR and midpoint models of one system
share. Each table is bounded and is either

* an :class:`IdentityMemo`, keyed by the identity of an object that is kept alive beside its
  value (so an ``id`` cannot be reused by another object while its entry lives), or
* a :class:`ContentMemo`, keyed by a hashable description of the input (a matrix's entries).

``RUN_CACHE.clear()`` empties every table (e.g. between independent runs in one process);
``RUN_CACHE.sizes()`` says what is held."""
from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any


class IdentityMemo:
    """build(obj), once per object identity; the table is emptied when ``limit`` entries are
    held (None: unbounded)."""

    def __init__(self, limit: int | None):
        self.limit = limit
        self.entries: dict[int, tuple[Any, Any]] = {}

    def get(self, obj: Any, build: Callable[[Any], Any]) -> Any:
        entry = self.entries.get(id(obj))
        if entry is None or entry[0] is not obj:
            self._make_room()
            entry = self.entries[id(obj)] = (obj, build(obj))
        return entry[1]

    def peek(self, obj: Any) -> Any | None:
        """The value for ``obj`` when there is one (no build)."""
        entry = self.entries.get(id(obj))
        return entry[1] if entry is not None and entry[0] is obj else None

    def put(self, obj: Any, value: Any) -> None:
        self._make_room()
        self.entries[id(obj)] = (obj, value)

    def pop(self, obj: Any) -> Any | None:
        """Remove and return the value for ``obj`` (None when there is none)."""
        value = self.peek(obj)
        if value is not None:
            del self.entries[id(obj)]
        return value

    def _make_room(self) -> None:
        if self.limit is not None and len(self.entries) >= self.limit:
            self.entries.clear()

    def clear(self) -> None:
        self.entries.clear()

    def __len__(self) -> int:
        return len(self.entries)


class ContentMemo:
    """compute(), once per ``key``; the oldest entry is dropped when ``limit`` entries are held
    (None: unbounded)."""

    def __init__(self, limit: int | None):
        self.limit = limit
        self.entries: dict[Hashable, Any] = {}

    def get(self, key: Hashable, compute: Callable[[], Any]) -> Any:
        if key not in self.entries:
            if self.limit is not None and len(self.entries) >= self.limit:
                self.entries.pop(next(iter(self.entries)))
            self.entries[key] = compute()
        return self.entries[key]

    def clear(self) -> None:
        self.entries.clear()

    def __len__(self) -> int:
        return len(self.entries)


class RunCache:
    """The named memo tables of the process (see the module docstring)."""

    def __init__(self) -> None:
        self.compiled = IdentityMemo(16)        # DiscreteModel -> CompiledModel / ImplicitCompiledModel
        self.float_maps = IdentityMemo(16)      # LinearMaps -> its maps in floats (numeric.compile.float_maps)
        self.grams = IdentityMemo(16)           # DiscreteModel -> exact F^T F (manifold and Assumption 8)
        self.qp_solvers = IdentityMemo(32)      # linear model -> LinearQP (structured QP solver)
        self.krylov = IdentityMemo(16)          # linear model -> its Krylov data modulo a prime (ocp.reachability)
        self.reach_verdicts = IdentityMemo(16)  # linear model -> {(x_0, x_N, bounds, N): why unreachable, or None}
        self.gradients = IdentityMemo(32)       # DiscreteGradient -> CasADi Function grad_bar H|_v^w
        self.numpy_twins = IdentityMemo(None)   # CasADi Function -> its NumPy twin, when it has one
        self.mapped = ContentMemo(None)         # (id(Function), count) -> (Function, Function.map(count))
        self.row_spaces = ContentMemo(8)        # rational matrix entries -> row-space basis
        self.ldl = ContentMemo(8)               # rational matrix entries -> LDL^T PSD decision
        self.lean = IdentityMemo(64)            # SX Function -> the same with common subexpressions eliminated
        self.ocp_solvers = ContentMemo(32)      # (stage Functions, N, engine, options) -> the DT-OCP's nlpsol

    def tables(self) -> dict[str, IdentityMemo | ContentMemo]:
        return {name: t for name, t in vars(self).items() if isinstance(t, (IdentityMemo, ContentMemo))}

    def clear(self) -> None:
        for table in self.tables().values():
            table.clear()

    def sizes(self) -> dict[str, int]:
        return {name: len(t) for name, t in self.tables().items()}


RUN_CACHE = RunCache()
