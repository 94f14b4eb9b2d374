"""The inertia of a sparse symmetric rational matrix, exactly (Sylvester's law of inertia).

A symmetric M is congruent to a block diagonal D (M = L D L^T, L invertible) by symmetric
elimination, and congruence keeps the numbers of negative, zero and positive eigenvalues.
Eliminating a non-zero diagonal entry d contributes the sign of d; when every remaining diagonal
entry is zero but some S_ij is not, the 2 x 2 pivot [[0, a], [a, 0]] (eigenvalues +-|a|)
contributes one negative and one positive; a remaining zero block contributes zeros. Pivots are
taken in minimum-degree order (the row with the fewest non-zeros), so banded and other sparse
matrices keep little fill-in, and the arithmetic is over QQ (python-flint's fmpq when installed),
so the counts are exact: what the inertia-based certificates (:mod:`phverify.certify.linear_constant`)
decide is proved, not estimated.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from phverify.core.qq import sparse_axpy as _axpy

Rows = dict[int, dict[int, Any]]   # i -> {j: M[i, j] != 0}, QQ elements, symmetric


@dataclass(frozen=True)
class Inertia:
    """The numbers of negative, zero and positive eigenvalues of a symmetric matrix."""

    negative: int
    zero: int
    positive: int


def inertia(rows: Rows, n: int) -> Inertia:
    """The exact inertia of the symmetric n x n matrix given by its non-zero entries ``rows``
    (consumed: the rows are eliminated in place). Pivots follow :func:`dissection_order`; a pivot
    whose diagonal entry has become zero is deferred, and the deferred rest is eliminated in
    minimum-degree order with 2 x 2 pivots where every diagonal entry is zero. Raises ValueError
    when ``rows`` is not symmetric."""
    for i, row in rows.items():
        for j, v in row.items():
            if rows.get(j, {}).get(i) != v:
                raise ValueError(f"inertia needs a symmetric matrix: M[{i},{j}] != M[{j},{i}]")
    for i in range(n):
        rows.setdefault(i, {})
    active = set(range(n))
    counts = [0, 0]                   # negative, positive
    deferred = []
    for k in dissection_order(rows, n):
        if rows[k].get(k):
            counts[rows[k][k] > 0] += 1
            _eliminate_one(rows, active, k)
        else:
            deferred.append(k)
    while active:
        diagonal = [i for i in active if rows[i].get(i)]
        if diagonal:
            k = min(diagonal, key=lambda i: (len(rows[i]), i))
            counts[rows[k][k] > 0] += 1
            _eliminate_one(rows, active, k)
            continue
        pair = next(((i, j) for i in sorted(active) for j in rows[i] if j != i), None)
        if pair is None:           # the remaining block is zero
            break
        _eliminate_pair(rows, active, *pair)
        counts[0] += 1
        counts[1] += 1
    return Inertia(counts[0], len(active), counts[1])


LEAF = 8     # parts of at most this many vertices are not dissected further


def dissection_order(rows: Rows, n: int) -> list[int]:
    """A nested-dissection elimination order of the sparsity graph of ``rows``: each connected part
    is split by the middle level of a breadth-first search from a pseudo-peripheral vertex, the two
    sides ordered first (recursively) and the separator last. On a band or a chain the exact
    Schur complements then grow on O(log n) separators instead of along the whole chain, which keeps
    the rationals short where most of the work is (minimum degree eliminates a chain from one end:
    every pivot after the first carries the determinant of all that came before)."""
    neighbours = {i: {j for j in rows.get(i, {}) if j != i} for i in range(n)}
    order: list[int] = []
    stack = [set(range(n))]
    pending_separators: list[list[int]] = []
    parts: list[list[int]] = []
    while stack:                  # iterative: a chain of 10^4 vertices is 10^4 levels deep otherwise
        part = stack.pop()
        for component in _components(part, neighbours):
            if len(component) <= LEAF:
                parts.append(sorted(component))
                continue
            levels = _levels(_peripheral(component, neighbours), component, neighbours)
            if len(levels) < 3:
                parts.append(sorted(component))
                continue
            separator = levels[len(levels) // 2]
            pending_separators.append(sorted(separator))
            stack.append(component - separator)
    # every vertex of a part precedes the separators that split it off: leaves, then separators
    # from the last found (the smallest) to the first (the top one)
    for leaf in parts:
        order.extend(leaf)
    for split in reversed(pending_separators):
        order.extend(split)
    return order


def _components(vertices: set, neighbours: dict) -> list[set]:
    seen: set = set()
    out = []
    for start in sorted(vertices):
        if start in seen:
            continue
        component, frontier = {start}, [start]
        while frontier:
            v = frontier.pop()
            for w in neighbours[v]:
                if w in vertices and w not in component:
                    component.add(w)
                    frontier.append(w)
        seen |= component
        out.append(component)
    return out


def _levels(start: int, vertices: set, neighbours: dict) -> list[set]:
    levels, seen, frontier = [], {start}, {start}
    while frontier:
        levels.append(frontier)
        frontier = {w for v in frontier for w in neighbours[v] if w in vertices and w not in seen}
        seen |= frontier
    return levels


def _peripheral(vertices: set, neighbours: dict) -> int:
    """A vertex far from the others: the last level of a search from the smallest vertex, searched
    once more (the usual pseudo-peripheral heuristic)."""
    v = min(vertices)
    for _ in range(2):
        v = min(_levels(v, vertices, neighbours)[-1])
    return v


def _eliminate_one(rows: Rows, active: set, k: int) -> None:
    """S <- S - s s^T / d on the other indices, s = S[:, k], d = S[k, k] (the Schur complement)."""
    active.discard(k)
    pivot_row = rows.pop(k)
    d = pivot_row.pop(k)
    for i in pivot_row:
        rows[i].pop(k, None)
    for i, si in pivot_row.items():
        factor = si / d
        _axpy(rows[i], -factor, pivot_row)


def _eliminate_pair(rows: Rows, active: set, i: int, j: int) -> None:
    """The Schur complement of the 2 x 2 pivot E = [[0, a], [a, 0]] on (i, j):
    S <- S - C E^{-1} C^T with C = S[:, (i, j)] and E^{-1} = [[0, 1/a], [1/a, 0]], i.e.
    S_pq -= (C_pi C_qj + C_pj C_qi) / a."""
    a = rows[i][j]
    active.discard(i)
    active.discard(j)
    ci, cj = rows.pop(i), rows.pop(j)
    for row in (ci, cj):
        row.pop(i, None)
        row.pop(j, None)
    for p in set(ci) | set(cj):
        rows[p].pop(i, None)
        rows[p].pop(j, None)
    for p in set(ci) | set(cj):
        pi, pj = ci.get(p), cj.get(p)
        if pi:
            _axpy(rows[p], -(pi / a), cj)      # - C_pi C_qj / a
        if pj:
            _axpy(rows[p], -(pj / a), ci)      # - C_pj C_qi / a

