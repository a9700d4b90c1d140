"""The pressure-correction equation of the projection step, and its direct solve.

The equation (see :mod:`fluidbed.gas.solver`) is div(k grad p') = rhs on the cells, with the face
coefficients k = eps_f a_f [m^3 s/kg], p' = 0 on the outlet face at the top (a ghost cell at
-p') and no flux through the walls and the distributor. Its matrix M = -div(k grad) is a
symmetric positive-definite 5-point stencil; numbered along the shorter grid axis first, it is
banded with half-bandwidth w = min(nx, nz), and its Cholesky factorisation (LAPACK ``pbtrf``
through :func:`scipy.linalg.cholesky_banded`) costs about N w^2 flops for N cells. On the 2-D grids
of pseudo-2-D beds that is the fastest exact solve measured (the paper's 60 x 120 grid: 8.8 ms
against 19.8 ms for SuperLU with minimum-degree ordering; BENCHMARKS.md); for wider bands
(w > ``BANDED_LIMIT``), where N w^2 outgrows a sparse factorisation's fill-in, SuperLU is used.

M changes at every gas step with the void fraction and the drag (and with the step length), so it
is factorised at every step: a factorisation kept as a preconditioner for conjugate gradients
was tried and needed a new factorisation at 35 of 43 steps of a bubbling bed.

On a 3-D grid (:class:`AMGPressureSolver`) the same equation has a 7-point stencil, and a direct
factorisation no longer scales (the fill-in of a nested-dissection factorisation of an n^3 grid grows
like n^4, its work like n^6). It is solved by conjugate gradients preconditioned by classical
(Ruge-Stueben) algebraic multigrid (Ruge & Stueben 1987; pyamg), the variant made for M-matrices such
as this one (on a 40 x 40 x 80 bed it took 12 iterations of 26 ms where smoothed aggregation took 13
of 39 ms, BENCHMARKS.md), started from the last solution, to an
absolute residual that the caller ties to its continuity check: the residual of the pressure equation
*is* the continuity residual of the corrected velocities. The multigrid hierarchy is built from one
matrix and kept as the preconditioner of the next steps while conjugate gradients converge within
``renew_after`` iterations (the matrix changes a little per step); it is rebuilt when they do not.
"""

from __future__ import annotations

import numpy as np
import pyamg
import scipy.sparse as sp
from scipy.linalg import cho_solve_banded, cholesky_banded
from scipy.sparse.linalg import cg, splu

__all__ = ["solve_pressure", "pressure_matrix", "BANDED_LIMIT", "pressure_matrix_3d", "AMGPressureSolver"]

BANDED_LIMIT = 256
"""Largest half-bandwidth min(nx, nz) solved by the banded Cholesky factorisation."""


def _stencil(k_u: np.ndarray, k_w: np.ndarray, dx: float, dz: float, bottom=None):
    """The couplings of M: x-neighbours (nx-1, nz), z-neighbours (nx, nz-1), and the diagonal (nx, nz);
    ``bottom`` (nx,) [1/(Pa s)], when given, is added to the diagonal of the bottom cells."""
    nx, nz = k_w.shape[0], k_u.shape[1]
    cx = k_u[1:-1] / dx**2
    cz = k_w[:, 1:-1] / dz**2
    diag = np.zeros((nx, nz))
    diag[:-1] += cx
    diag[1:] += cx
    diag[:, :-1] += cz
    diag[:, 1:] += cz
    diag[:, -1] += k_w[:, -1] / (dz * 0.5 * dz)
    if bottom is not None:
        diag[:, 0] += bottom
    return cx, cz, diag


def pressure_matrix(k_u: np.ndarray, k_w: np.ndarray, dx: float, dz: float, bottom=None) -> sp.csc_matrix:
    """M = -div(k grad) for cell values (nx, nz), cell index i * nz + k, with face coefficients k_u (nx+1, nz),
    k_w (nx, nz+1): no flux through the side walls (their k is ignored), p' = 0 half a cell above the top
    cell centres; through the bottom no flux, or with ``bottom`` (nx,) [1/(Pa s)] a flux -bottom p' dz out of
    each bottom cell (a distributor whose flow follows the pressure above it: :class:`~fluidbed.gas.solver.GasSolver`)."""
    nx, nz = k_w.shape[0], k_u.shape[1]
    cx, cz, diag = _stencil(k_u, k_w, dx, dz, bottom)
    index = np.arange(nx * nz).reshape(nx, nz)
    rows = np.concatenate([index[:-1].ravel(), index[1:].ravel(), index[:, :-1].ravel(), index[:, 1:].ravel(),
                           index.ravel()])
    cols = np.concatenate([index[1:].ravel(), index[:-1].ravel(), index[:, 1:].ravel(), index[:, :-1].ravel(),
                           index.ravel()])
    data = np.concatenate([-cx.ravel(), -cx.ravel(), -cz.ravel(), -cz.ravel(), diag.ravel()])
    return sp.csc_matrix((data, (rows, cols)), shape=(nx * nz, nx * nz))


def solve_pressure(k_u: np.ndarray, k_w: np.ndarray, b: np.ndarray, dx: float, dz: float,
                   bottom=None) -> np.ndarray:
    """p' (nx, nz) with M p' = b (:func:`pressure_matrix`, ``bottom`` as there), to round-off; b may hold
    several right-hand sides, (m, nx, nz), solved with one factorisation (p' then (m, nx, nz)). Non-finite
    input gives a non-finite p' (the caller's continuity check reports it); a matrix that is not positive
    definite raises numpy.linalg.LinAlgError."""
    many = b.ndim == 3
    b = b if many else b[None]
    m, nx, nz = b.shape
    if min(nx, nz) > BANDED_LIMIT:
        lu = splu(pressure_matrix(k_u, k_w, dx, dz, bottom), permc_spec="MMD_AT_PLUS_A")
        x = lu.solve(b.reshape(m, nx * nz).T).T.reshape(m, nx, nz)
        return x if many else x[0]
    cx, cz, diag = _stencil(k_u, k_w, dx, dz, bottom)
    if nx > nz:  # number the cells along the shorter axis first: i * nz + k, half-bandwidth nz
        near, far, diag = cz, cx, diag
    else:  # k * nx + i, half-bandwidth nx
        near, far, diag, b = cx.T, cz.T, diag.T, b.transpose(0, 2, 1)
    rows, w = diag.shape  # w cells along the fast axis, rows of them
    # upper banded storage: ab[w + r - c, c] = M[r, c] for c >= r
    ab = np.zeros((w + 1, rows * w))
    ab[w] = diag.ravel()
    coupling = np.zeros((rows, w))
    coupling[:, 1:] = -near  # cell (r, q - 1) with (r, q)
    ab[w - 1] = coupling.ravel()
    ab[0, w:] = -far.ravel()  # cell (r - 1, q) with (r, q)
    x = cho_solve_banded((cholesky_banded(ab, check_finite=False), False), b.reshape(m, rows * w).T,
                         check_finite=False)
    x = x.T.reshape(m, rows, w)
    x = x if nx > nz else x.transpose(0, 2, 1)
    return x if many else x[0]


def pressure_matrix_3d(k_x: np.ndarray, k_y: np.ndarray, k_z: np.ndarray, spacing, bottom=None) -> sp.csr_matrix:
    """M = -div(k grad) for cell values (nx, ny, nz), cell index (i ny + j) nz + k, from the face
    coefficients k_x (nx+1, ny, nz), k_y (nx, ny+1, nz), k_z (nx, ny, nz+1) [m^3 s/kg] and the cell
    sizes (dx, dy, dz) [m]: no flux through the four walls (their k is ignored), p' = 0 half a cell above
    the top cell centres; through the bottom no flux, or with ``bottom`` (nx, ny) [1/(Pa s)] a flux
    -bottom p' dz out of each bottom cell (as :func:`pressure_matrix`). Symmetric positive definite."""
    dx, dy, dz = spacing
    nx, ny, nz = k_z.shape[0], k_z.shape[1], k_x.shape[2]
    cx = k_x[1:-1] / dx**2  # (nx-1, ny, nz): cell (i, j, k) with (i+1, j, k)
    cy = np.zeros((nx, ny, nz))
    cy[:, :-1] = k_y[:, 1:-1] / dy**2  # cell (i, j, k) with (i, j+1, k); none across the back wall
    cz = np.zeros((nx, ny, nz))
    cz[:, :, :-1] = k_z[:, :, 1:-1] / dz**2  # cell (i, j, k) with (i, j, k+1); none across the top
    diag = cy + cz
    diag[1:] += cx
    diag[:-1] += cx
    diag[:, 1:] += cy[:, :-1]
    diag[:, :, 1:] += cz[:, :, :-1]
    diag[:, :, -1] += k_z[:, :, -1] / (dz * 0.5 * dz)
    if bottom is not None:
        diag[:, :, 0] += bottom
    n = nx * ny * nz
    bands, offsets = [diag.ravel()], [0]
    for cells, coupling, offset in ((nz, cz, 1), (ny, cy, nz), (nx, cx, ny * nz)):
        if cells > 1:  # (an axis of one cell couples nothing)
            band = -coupling.ravel()[: n - offset]
            bands += [band, band]
            offsets += [offset, -offset]
    return sp.diags(bands, offsets, shape=(n, n), format="csr")


class AMGPressureSolver:
    """The 3-D pressure equation M p' = b (:func:`pressure_matrix_3d`) by conjugate gradients with an
    algebraic-multigrid preconditioner that is kept between calls (module docstring).

    ``renew_after``: the most iterations accepted with a kept hierarchy before it is rebuilt from the
    current matrix; ``max_iterations``: the most with a fresh one. After each :meth:`solve`,
    ``iterations`` and ``renewed`` say what it took.

    What the next solve depends on -- the last solution of each right-hand side (the start of the next) and
    the matrix the hierarchy was built from -- is its state (:meth:`state_dict`): a solver restored from it
    rebuilds the same hierarchy, so a run continued from a checkpoint solves exactly as the run that never
    stopped.
    """

    def __init__(self, renew_after: int = 20, max_iterations: int = 500):
        self.renew_after = int(renew_after)
        self.max_iterations = int(max_iterations)
        self._preconditioner = None
        self._setup = None  # (k_x, k_y, k_z, bottom) of the matrix the hierarchy was built from
        self._last = None  # (m, cells): the last solution of each right-hand side
        self.iterations = 0
        self.renewed = False

    def _build(self, matrix, coefficients) -> None:
        """A fresh hierarchy of ``matrix``, the matrix of the ``coefficients`` (k_x, k_y, k_z, bottom)."""
        self._setup = tuple(np.array(k) for k in coefficients)
        self._preconditioner = pyamg.ruge_stuben_solver(matrix).aspreconditioner()

    def state_dict(self) -> dict:
        """The last solutions ``last`` (m, cells) and the hierarchy's coefficients ``setup_k_x``, ``setup_k_y``,
        ``setup_k_z``, ``setup_bottom`` (empty arrays before the first solve; bottom zero without one)."""
        empty = np.zeros(0)
        setup = self._setup or (empty,) * 4
        return {"last": empty if self._last is None else self._last.copy(),
                **{f"setup_{name}": k.copy() for name, k in zip(("k_x", "k_y", "k_z", "bottom"), setup)}}

    def load_state_dict(self, state: dict, spacing) -> None:
        """Restore a :meth:`state_dict` of a grid of cell sizes ``spacing`` [m], rebuilding its hierarchy; an
        empty state (a gas moved onto another grid) starts afresh."""
        if not state:
            self._preconditioner = self._setup = self._last = None
            return
        last = np.array(state["last"], dtype=np.float64)
        self._last = last.reshape(-1, last.shape[-1]) if last.size else None
        setup = [np.array(state[f"setup_{name}"], dtype=np.float64) for name in ("k_x", "k_y", "k_z")]
        self._preconditioner = self._setup = None
        if setup[0].size:
            # a state saved before the solver took a plate has no bottom term: its matrix had none
            setup.append(np.array(state.get("setup_bottom", np.zeros(setup[2].shape[:2])), dtype=np.float64))
            self._build(pressure_matrix_3d(*setup[:3], spacing, setup[3]), setup)

    def _cg(self, matrix, b, x0, atol, maxiter):
        count = [0]

        def counted(_):
            count[0] += 1

        x, info = cg(matrix, b, x0=x0, rtol=0.0, atol=atol, M=self._preconditioner, maxiter=maxiter,
                     callback=counted)
        return x, info == 0, count[0]

    def solve(self, k_x, k_y, k_z, b: np.ndarray, spacing, atol, bottom=None) -> np.ndarray:
        """p' (nx, ny, nz) with |b - M p'|_2 <= ``atol`` [1/s] (so every cell's residual is within it), M of
        :func:`pressure_matrix_3d` (``bottom`` as there), started from the last solution. ``b`` may hold several
        right-hand sides (m, nx, ny, nz), with ``atol`` one for each: the first decides whether the hierarchy is
        kept, the others are solved with the hierarchy it leaves. Raises numpy.linalg.LinAlgError when no
        hierarchy gets there."""
        bottom = np.zeros(k_z.shape[:2]) if bottom is None else np.asarray(bottom, dtype=np.float64)
        matrix = pressure_matrix_3d(k_x, k_y, k_z, spacing, bottom)
        many = b.ndim == 4
        rhs = b.reshape(b.shape[0] if many else 1, -1)
        tolerances = np.broadcast_to(np.asarray(atol, dtype=np.float64), (rhs.shape[0],))
        starts = self._last if self._last is not None and self._last.shape == rhs.shape else np.zeros_like(rhs)
        self.renewed = False
        x, converged, iterations = None, False, 0
        if self._preconditioner is not None:
            x, converged, iterations = self._cg(matrix, rhs[0], starts[0], tolerances[0], self.renew_after)
        if not converged:
            self._build(matrix, (k_x, k_y, k_z, bottom))
            self.renewed = True
            x, converged, more = self._cg(matrix, rhs[0], starts[0], tolerances[0], self.max_iterations)
            iterations += more
        solutions = [x]
        for j in range(1, rhs.shape[0]):
            if converged:
                x, converged, more = self._cg(matrix, rhs[j], starts[j], tolerances[j], self.max_iterations)
                iterations += more
                solutions.append(x)
        self.iterations = iterations
        if not converged:
            raise np.linalg.LinAlgError(f"pressure equation: conjugate gradients did not reach the tolerance in "
                                        f"{self.max_iterations} iterations with a fresh multigrid hierarchy")
        self._last = np.array(solutions)
        return self._last.reshape(b.shape).copy()
