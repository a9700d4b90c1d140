"""Neighbour search: cell lists with a Verlet skin, spatial sorting, and a half pair list in CSR form.

At every rebuild the particles are sorted by cell (counting sort), with the longest box axis
as the slowest-varying cell index. Sorting keeps neighbours close in memory and gives the
pair list a property the force loop relies on: a pair (i, j) is stored once, in row i with
j > i, and then j lies in the same or the next cell column along the major axis. Splitting
the columns into *stripes* and processing even and odd stripes in two parallel passes means
no two threads ever write the same particle, and every particle sums its forces in the same
order whatever the number of threads (bit-for-bit reproducible).

The tangential spring history lives beside the pair list and is carried over a rebuild by
matching particle pairs through the sort permutation.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

__all__ = ["CellGrid", "sort_by_cell", "permute_rows", "build_pair_list", "carry_history", "stripe_bounds",
           "worst_pair_overlap", "max_pair_overlap"]


class CellGrid:
    """A uniform grid of cells no smaller than ``cutoff`` over the box [0, L] (axes reordered).

    ``order`` lists the box axes from the longest to the shortest; the cell key is
    ``(c[order[0]] * n1 + c[order[1]]) * n2 + c[order[2]]``.
    """

    def __init__(self, box: np.ndarray, cutoff: float):
        box = np.asarray(box, dtype=np.float64)
        self.order = np.argsort(-box, kind="stable").astype(np.int64)
        counts = np.maximum(1, np.floor(box / cutoff).astype(np.int64))
        self.counts = counts[self.order]  # cells along major, middle, minor axis
        self.inv_size = (self.counts / box[self.order]).astype(np.float64)
        self.n_cells = int(np.prod(self.counts))


@njit(cache=True)
def _cell_index(x, inv_size, count):
    """Index of the cell holding coordinate x along one axis, clamped to [0, count)."""
    c = int(x * inv_size)
    if c < 0:
        return 0
    if c >= count:
        return count - 1
    return c


@njit(cache=True)
def _cell_keys(pos, order, counts, inv_size, keys):
    for i in range(pos.shape[0]):
        key = 0
        for a in range(3):
            key = key * counts[a] + _cell_index(pos[i, order[a]], inv_size[a], counts[a])
        keys[i] = key


@njit(cache=True)
def _counting_sort(keys, n_cells, perm, cell_start):
    """perm[new] = old, stable; cell_start[c]..cell_start[c+1] are the new indices in cell c."""
    cell_start[:] = 0
    for i in range(keys.shape[0]):
        cell_start[keys[i] + 1] += 1
    for c in range(n_cells):
        cell_start[c + 1] += cell_start[c]
    fill = cell_start[:-1].copy()
    for i in range(keys.shape[0]):
        k = keys[i]
        perm[fill[k]] = i
        fill[k] += 1


@njit(parallel=True, cache=True)
def permute_rows(rows, perm, scratch):
    """rows[i] = rows[perm[i]] in place for a 2-D array (N, k), through ``scratch`` (N, w), w columns at a time."""
    n, k = rows.shape
    w = scratch.shape[1]
    for first in range(0, k, w):
        width = min(w, k - first)
        for i in prange(n):
            src = perm[i]
            for a in range(width):
                scratch[i, a] = rows[src, first + a]
        for i in prange(n):
            for a in range(width):
                rows[i, first + a] = scratch[i, a]


def sort_by_cell(pos: np.ndarray, grid: CellGrid) -> tuple[np.ndarray, np.ndarray]:
    """Permutation (new -> old) that sorts particles by cell, and the CSR cell starts after sorting."""
    keys = np.empty(pos.shape[0], dtype=np.int64)
    _cell_keys(pos, grid.order, grid.counts, grid.inv_size, keys)
    perm = np.empty(pos.shape[0], dtype=np.int64)
    cell_start = np.empty(grid.n_cells + 1, dtype=np.int64)
    _counting_sort(keys, grid.n_cells, perm, cell_start)
    return perm, cell_start


@njit(cache=True)
def _scan_forward(first, last, pos, radius, skin, order, counts, inv_size, cell_start, rows, row_count):
    """Neighbours j > i of sorted particles i = first .. last - 1 within r_i + r_j + skin, from their own and
    forward cells.

    The three cells of a row along the minor axis are consecutive in the sort, so the forward cells
    are five runs of particles: the rest of i's own row of cells (from i + 1), the next row along the
    middle axis, and the three rows of the next major-axis column. Writes the first ``rows.shape[1]``
    neighbours of i to ``rows[i]`` (in increasing j) and how many there are to ``row_count[i]``. One call
    per block of particles: a call takes a reference to each array (an atomic count).

    Every candidate is written to the row's next free slot, and the count moves on only when it lies within
    reach: the test, true for about one candidate in five in a bed and not predictable, is not a branch
    (with the branch the scan took 1.6 times as long in the developed K = 16 bed, BENCHMARKS.md)."""
    capacity = rows.shape[1]
    for i in range(first, last):
        c0 = _cell_index(pos[i, order[0]], inv_size[0], counts[0])
        c1 = _cell_index(pos[i, order[1]], inv_size[1], counts[1])
        c2 = _cell_index(pos[i, order[2]], inv_size[2], counts[2])
        lo2 = max(c2 - 1, 0)
        hi2 = min(c2 + 1, counts[2] - 1)
        n_found = 0
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2]
        ri = radius[i] + skin
        for run in range(5):
            if run == 0:  # i's own row of cells, from i on
                a0, a1 = c0, c1
            elif run == 1:
                a0, a1 = c0, c1 + 1
            else:
                a0, a1 = c0 + 1, c1 + run - 3
            if a0 >= counts[0] or a1 < 0 or a1 >= counts[1]:
                continue
            row = (a0 * counts[1] + a1) * counts[2]
            start = i + 1 if run == 0 else cell_start[row + lo2]
            for j in range(start, cell_start[row + hi2 + 1]):
                dx = pos[j, 0] - xi
                dy = pos[j, 1] - yi
                dz = pos[j, 2] - zi
                reach = ri + radius[j]
                if n_found < capacity:
                    rows[i, n_found] = j
                n_found += dx * dx + dy * dy + dz * dz < reach * reach
        row_count[i] = n_found


SCAN_BLOCK = 512
"""Particles per call of the list build's scan (:func:`_scan_forward`)."""


@njit(parallel=True, cache=True)
def _fill_rows(pos, radius, skin, order, counts, inv_size, cell_start, rows, row_count, block):
    """Each particle's neighbours into its row of ``rows`` (N, capacity); row_count[i] = how many it has.
    ``block``: particles per call of :func:`_scan_forward`."""
    n = pos.shape[0]
    for b in prange((n + block - 1) // block):
        _scan_forward(b * block, min(n, (b + 1) * block), pos, radius, skin, order, counts, inv_size,
                      cell_start, rows, row_count)


@njit(parallel=True, cache=True)
def _compact_rows(rows, row_start, neighbor):
    for i in prange(rows.shape[0]):
        start = row_start[i]
        for q in range(row_start[i + 1] - start):
            neighbor[start + q] = rows[i, q]


def build_pair_list(pos, radius, skin, grid: CellGrid, cell_start, capacity: int = 16):
    """Half pair list (CSR) of sorted particles: row_start (N+1,) int64, neighbor (M,) int32 with j > i.

    One pass over the cells fills rows of ``capacity`` entries (a row that would overflow is counted,
    and the pass is repeated with room for the longest row), then the rows are packed.
    """
    n = pos.shape[0]
    row_count = np.empty(n, dtype=np.int64)
    while True:
        rows = np.empty((n, capacity), dtype=np.int32)
        _fill_rows(pos, radius, skin, grid.order, grid.counts, grid.inv_size, cell_start, rows, row_count, SCAN_BLOCK)
        longest = int(row_count.max(initial=0))
        if longest <= capacity:
            break
        capacity = longest
    row_start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(row_count, out=row_start[1:])
    neighbor = np.empty(row_start[-1], dtype=np.int32)
    _compact_rows(rows, row_start, neighbor)
    return row_start, neighbor


@njit(parallel=True, cache=True)
def carry_history(perm, row_start, neighbor, old_row_start, old_neighbor, old_history, history):
    """Copy each pair's tangential history from the old list to the new one.

    ``perm[new] = old``. A pair stored as (a, b) before may be stored as (b, a) now; the history
    is the displacement of the row particle relative to the other, so it changes sign then.
    """
    for i in prange(row_start.shape[0] - 1):
        oi = perm[i]
        for p in range(row_start[i], row_start[i + 1]):
            oj = perm[neighbor[p]]
            sign = 0.0
            src = -1
            for q in range(old_row_start[oi], old_row_start[oi + 1]):
                if old_neighbor[q] == oj:
                    src = q
                    sign = 1.0
                    break
            if src < 0:
                for q in range(old_row_start[oj], old_row_start[oj + 1]):
                    if old_neighbor[q] == oi:
                        src = q
                        sign = -1.0
                        break
            if src < 0:
                history[p, 0] = 0.0
                history[p, 1] = 0.0
                history[p, 2] = 0.0
            else:
                history[p, 0] = sign * old_history[src, 0]
                history[p, 1] = sign * old_history[src, 1]
                history[p, 2] = sign * old_history[src, 2]


def stripe_bounds(cell_start: np.ndarray, grid: CellGrid, n_stripes: int) -> np.ndarray:
    """Particle index bounds of stripes: runs of whole major-axis cell columns with balanced counts.

    Returns an even number of stripes + 1 bounds (or [0, N] when there are too few columns).
    Each stripe holds at least one column, which the two-colour force loop requires.
    """
    n_columns = int(grid.counts[0])
    per_column = int(grid.counts[1] * grid.counts[2])
    column_start = cell_start[::per_column][: n_columns + 1]
    n_total = int(cell_start[-1])
    n_stripes = min(n_stripes, n_columns)
    n_stripes -= n_stripes % 2
    if n_stripes < 2:
        return np.array([0, n_total], dtype=np.int64)
    # choose column cuts at balanced particle counts, keeping every stripe non-empty in columns
    targets = np.linspace(0, n_total, n_stripes + 1)[1:-1]
    cuts = np.searchsorted(column_start, targets)
    cuts = np.clip(cuts, 1, n_columns - 1)
    cols = [0]
    for c in cuts:
        cols.append(max(int(c), cols[-1] + 1))
    cols.append(n_columns)
    cols = np.array(cols)
    cols = np.minimum(cols, n_columns)
    if np.any(np.diff(cols) < 1):  # not enough columns to honour balance: fall back to equal columns
        cols = np.linspace(0, n_columns, n_stripes + 1).astype(np.int64)
    return column_start[cols].astype(np.int64)


@njit(cache=True)
def worst_pair_overlap(pos, radius, row_start, neighbor):
    """(i, j, overlap / (2 r_min)) of the most overlapping pair in the list (rows)."""
    bi, bj, worst = 0, 0, -1.0e300
    for i in range(row_start.shape[0] - 1):
        for p in range(row_start[i], row_start[i + 1]):
            j = neighbor[p]
            d = math.sqrt((pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2 + (pos[i, 2] - pos[j, 2]) ** 2)
            overlap = (radius[i] + radius[j] - d) / (2.0 * min(radius[i], radius[j]))
            if overlap > worst:
                bi, bj, worst = i, j, overlap
    return bi, bj, worst


@njit(parallel=True, cache=True)
def max_pair_overlap(pos, radius, row_start, neighbor):
    """Largest overlap / (2 r_min) over all pairs in the list [-]."""
    worst = 0.0
    for i in prange(row_start.shape[0] - 1):
        for p in range(row_start[i], row_start[i + 1]):
            j = neighbor[p]
            d = math.sqrt((pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2 + (pos[i, 2] - pos[j, 2]) ** 2)
            overlap = (radius[i] + radius[j] - d) / (2.0 * min(radius[i], radius[j]))
            worst = max(worst, overlap)
    return worst
