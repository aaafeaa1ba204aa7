"""Immersed-boundary coupling of Lagrangian markers to a lattice Boltzmann flow.

The markers carry target velocities (the plate's surface velocity, or a jet's velocity).
Each lattice step the force that makes the flow's interpolated velocity at every marker
equal to its target is solved for all markers together — the implicit velocity correction
of Wu & Shu (2009, J. Comput. Phys. 228:1963): with the interpolation ``D`` (marker ×
cell weights of a regularised delta) and the spreading ``D^T ds``,
``(D D^T ds) dU = V - D u*``.  The force density ``f = 2 rho D^T ds dU`` then enters the
collision through its forcing scheme (Guo's, or the central-moment scheme of the cumulant
collision), whose half-force velocity shift ``u = u* + f / (2 rho)`` makes the
interpolated velocity exactly ``V``.  Lattice units: dx = dt = 1.

The regularised delta is the three-point function of Roma, Peskin & Berger (1999,
J. Comput. Phys. 153:509), as in the paper's own solver (Taira & Colonius 2007).

Only numpy is needed (it runs inside the stand-alone plate FMU).
"""

from __future__ import annotations

import numpy as np

from .lattice import CX, CY


def roma_delta(r: np.ndarray) -> np.ndarray:
    """The 1D three-point regularised delta of Roma et al. (support |r| < 1.5)."""
    r = np.abs(r)
    inner = (1.0 + np.sqrt(np.maximum(1.0 - 3.0 * r * r, 0.0))) / 3.0
    outer = (5.0 - 3.0 * r - np.sqrt(np.maximum(1.0 - 3.0 * (1.0 - r) ** 2, 0.0))) / 6.0
    return np.where(r <= 0.5, inner, np.where(r < 1.5, outer, 0.0))


def flat_view(array: np.ndarray) -> np.ndarray:
    """A read-only 1D view of a (possibly strided) array's memory from its first element,
    for gathers with precomputed element offsets (all strides must be positive)."""
    strides = np.array(array.strides) // array.itemsize
    size = int(((np.array(array.shape) - 1) * strides).sum()) + 1
    return np.lib.stride_tricks.as_strided(array, shape=(size,), strides=(array.itemsize,),
                                           writeable=False)


class ImmersedBoundary:
    """The implicit velocity-correction solve for a set of markers on a lattice.

    Args:
        spacing: Lagrangian arc length ``ds`` (lattice units) of each marker,
            shape (n_markers,).
        pdf_strides: element strides (x, y, population) of the population arrays.
        force_shape: shape (nx, ny, 2) of the Fortran-ordered body-force field.
        constrained: the velocity components (x, y) each marker imposes (default: both);
            a free component gets no force.
    """

    def __init__(self, spacing: np.ndarray, pdf_strides: tuple[int, int, int],
                 force_shape: tuple[int, int, int]) -> None:
        self.spacing = np.asarray(spacing, dtype=float)
        self.n_markers = len(self.spacing)
        self.positions: np.ndarray | None = None
        self._pdf_strides = np.array(pdf_strides, dtype=np.int64)
        self._force_shape = force_shape
        self._base: np.ndarray | None = None

    def _support(self, base: np.ndarray) -> None:
        """The support cells of markers whose nearest cells are ``base`` (cached: a
        moving plate keeps them for many steps)."""
        stencil = base[:, :, None] + np.array([-1, 0, 1])  # (markers, axis, 3)
        ix = np.repeat(stencil[:, 0, :], 3, axis=1)  # x offset a, y offset b at 3 a + b
        iy = np.tile(stencil[:, 1, :], 3)
        nx = self._force_shape[0]
        cells, inverse = np.unique((ix + nx * iy).ravel(), return_inverse=True)
        sx, sy, sq = self._pdf_strides
        pull_x = (cells % nx)[:, None] - CX[None, :]
        pull_y = (cells // nx)[:, None] - CY[None, :]
        self.set_support(base, cells, inverse.ravel(),
                         pull_x * sx + pull_y * sy + np.arange(9)[None, :] * sq)

    def set_support(self, base: np.ndarray, cells: np.ndarray, columns: np.ndarray,
                    pull: np.ndarray) -> None:
        """Take a support: the markers' nearest cells ``base`` (n_markers, 2), the distinct
        cells of their 3 x 3 stencils (``x + nx y``, increasing), each marker's 9 columns in
        that list (``3 a + b`` for the offsets a in x, b in y) and each cell's 9 pull
        offsets into the populations (the compiled coupling builds the same)."""
        nx = self._force_shape[0]
        self._rows = np.repeat(np.arange(self.n_markers), 9)
        self._columns = columns
        self.cell_x, self.cell_y = cells % nx, cells // nx
        self._pull = pull
        plane = self._force_shape[0] * self._force_shape[1]
        self.force_offsets = np.stack([cells, cells + plane], axis=1)  # (cells, 2)
        self.bounds = (int(self.cell_x.min()), int(self.cell_x.max()),
                       int(self.cell_y.min()), int(self.cell_y.max()))
        self._interpolation = np.zeros((self.n_markers, len(cells)))
        self._base = base

    def locate(self, positions: np.ndarray) -> None:
        """Set the marker positions (n_markers, 2): support cells, weights, operator."""
        positions = np.asarray(positions, dtype=float)
        base = np.rint(positions).astype(np.int64)  # the nearest cell
        if self._base is None or not np.array_equal(base, self._base):
            self._support(base)
        phi = roma_delta(base[:, :, None] + np.array([-1, 0, 1]) - positions[:, :, None])
        weights = phi[:, 0, :, None] * phi[:, 1, None, :]  # (markers, 3, 3): [a, b]
        interp = self._interpolation  # its zeros stay where the stencils do not reach
        interp[self._rows, self._columns] = weights.ravel()
        self.interpolation = interp
        self.spreading = interp.T * self.spacing[None, :]
        self._inverse = np.linalg.inv(interp @ self.spreading)
        self.positions = positions

    def predict(self, pdfs_flat: np.ndarray, force_flat: np.ndarray) -> np.ndarray:
        """The flow's velocity at the markers (n_markers, 2) in the coming step without
        their force (but with any force already in the field, e.g. a jet's).

        ``pdfs_flat`` is `flat_view` of the populations before streaming (the pull
        scheme's source); ``force_flat`` the flat view of the body-force field.
        """
        f = pdfs_flat[self._pull].astype(np.float64)  # (cells, 9)
        self._rho = rho = f.sum(axis=1)
        self._present = present = force_flat[self.force_offsets].astype(np.float64)
        velocity = (np.stack([f @ CX, f @ CY], axis=1) + 0.5 * present) / rho[:, None]
        self._marker_rho = self.interpolation @ rho
        self.predicted = self.interpolation @ velocity
        return self.predicted

    def compliance(self) -> np.ndarray:
        """``C`` with marker forces ``F = C (V - predicted)`` (n_markers, n_markers), the
        same for both components, after `predict`: the flow's immediate reaction to
        the marker velocities."""
        return (2.0 * self.spacing * self._marker_rho)[:, None] * self._inverse

    def apply(self, force_flat: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Add the force that brings the flow to the marker ``targets`` (n_markers, 2)
        to the body-force field (after `predict`); return each marker's force on
        the flow."""
        correction = self._inverse @ (targets - self.predicted)
        density = (2.0 * self._rho)[:, None] * (self.spreading @ correction)
        force_flat[self.force_offsets] = self._present + density
        return (2.0 * self.spacing * self._marker_rho)[:, None] * correction
