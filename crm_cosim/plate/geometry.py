"""Where the plate, its bounce-back links, its markers and the jet sit on the lattice.

Lattice coordinates: cell centres at integers, the interior from 1 (index 0 is the ghost
layer).  `plate_ends` places the chord, `staircase_cells` and
`bounce_back_links` make the rigid plate's solid cells and links,
`jet_stencil` the jet's regularised-delta cells, `marker_map` the flexible
plate's markers on its filament, and `curve_cells` and `stencil_cells` the
cells a deformed plate passes through and its markers' support.  Pure numpy, no state.
"""

from __future__ import annotations

import math

import numpy as np

from .immersed import roma_delta
from .lattice import CX, CY


def plate_ends(leading_edge_x: float, alpha_deg: float, cells_per_chord: int, ny: int
               ) -> tuple[tuple[float, float], tuple[float, float]]:
    """The leading and trailing edge of the undeformed plate (lattice coordinates): the
    leading edge ``leading_edge_x`` chords behind the inlet and a quarter chord above
    mid-height, the plate sloping down towards the trailing edge (positive ``alpha_deg``
    = nose up, lift along +y)."""
    n = cells_per_chord
    alpha = math.radians(alpha_deg)
    le_x = 1 + leading_edge_x * n
    le_y = 1 + ny / 2 + 0.25 * n
    return (le_x, le_y), (le_x + n * math.cos(alpha), le_y - n * math.sin(alpha))


def staircase_cells(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Lattice cells of a 4-connected staircase line from (x0, y0) to (x1, y1).

    Consecutive cells share an edge, so no diagonal lattice link crosses the line.
    """
    cells = []
    ix, iy = int(math.floor(x0)), int(math.floor(y0))
    end = (int(math.floor(x1)), int(math.floor(y1)))
    dx, dy = x1 - x0, y1 - y0
    step_x = 1 if dx > 0 else -1
    step_y = 1 if dy > 0 else -1
    # Amanatides-Woo traversal: visits every cell the segment passes through.
    t_max_x = ((ix + (step_x > 0)) - x0) / dx if dx != 0 else math.inf
    t_max_y = ((iy + (step_y > 0)) - y0) / dy if dy != 0 else math.inf
    t_dx = abs(1.0 / dx) if dx != 0 else math.inf
    t_dy = abs(1.0 / dy) if dy != 0 else math.inf
    cells.append((ix, iy))
    while (ix, iy) != end and len(cells) < 100000:
        if t_max_x < t_max_y:
            ix += step_x
            t_max_x += t_dx
        else:
            iy += step_y
            t_max_y += t_dy
        cells.append((ix, iy))
    return np.array(cells, dtype=np.int64)


def bounce_back_links(cells: np.ndarray, solid: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The half-way bounce-back links of the solid ``cells`` (k, 2): each fluid cell
    ``(x, y)`` and direction ``q`` whose neighbour ``(x, y) + c_q`` is solid, as three
    arrays ordered by direction (``solid``: the (nx + 2, ny + 2) mask)."""
    link_x, link_y, link_q = [], [], []
    for q in range(1, 9):
        wx = cells[:, 0]
        wy = cells[:, 1]
        fx, fy = wx - CX[q], wy - CY[q]
        fluid = ~solid[fx, fy]
        link_x.append(fx[fluid])
        link_y.append(fy[fluid])
        link_q.append(np.full(int(fluid.sum()), q))
    return np.concatenate(link_x), np.concatenate(link_y), np.concatenate(link_q)


def jet_stencil(point: np.ndarray, solid: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cells (x, y) of the three-point regularised delta around ``point`` that are not
    solid, and their weights (normalised to a sum of one)."""
    stencil = np.rint(point).astype(np.int64)[:, None] + np.array([-1, 0, 1])
    gx, gy = np.meshgrid(stencil[0], stencil[1], indexing="ij")
    weight = roma_delta(gx - point[0]) * roma_delta(gy - point[1])
    keep = (weight > 0) & ~solid[gx, gy]
    return gx[keep], gy[keep], weight[keep] / weight[keep].sum()


def marker_map(length: float, ds: float, n_segments: int, cells_per_chord: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """The flexible plate's markers on a filament of ``n_segments`` segments of ``ds``:
    ``cells_per_chord + 1`` (at least 3) markers evenly spaced in arc length, about one
    per cell (the first at the leading edge).  Returns the markers x nodes linear
    interpolation and each marker's trapezoidal share of the arc."""
    count = max(3, cells_per_chord + 1)
    arc = np.linspace(0.0, length, count) / ds
    node = np.minimum(arc.astype(np.int64), n_segments - 1)
    frac = arc - node
    interp = np.zeros((count, n_segments + 1))
    interp[np.arange(count), node] = 1.0 - frac
    interp[np.arange(count), node + 1] += frac
    share = np.full(count, length / (count - 1))
    share[[0, -1]] *= 0.5
    return interp, share


def stencil_cells(points: np.ndarray, nx2: int) -> np.ndarray:
    """The cells ``x + nx2 y`` of the 3 x 3 stencils around the points' nearest cells
    (an immersed plate's force support; ``nx2`` = nx + 2)."""
    base = np.rint(points).astype(np.int64)
    offsets = np.array([-1, 0, 1])
    cx, cy = np.broadcast_arrays(base[:, 0, None, None] + offsets[:, None],
                                 base[:, 1, None, None] + offsets[None, :])
    return (cx + nx2 * cy).ravel()


def curve_cells(nodes: np.ndarray, nx: int, ny: int) -> np.ndarray:
    """An (nx, ny) interior mask of the cells a polyline through ``nodes`` (lattice
    coordinates) passes through, sampled at four points per node."""
    fine = np.linspace(0.0, 1.0, 4 * len(nodes))
    arc = np.linspace(0.0, 1.0, len(nodes))
    points = np.stack([np.interp(fine, arc, nodes[:, 0]), np.interp(fine, arc, nodes[:, 1])],
                      axis=1)
    cells = np.rint(points).astype(np.int64) - 1
    mask = np.zeros((nx, ny), dtype=bool)
    keep = (cells[:, 0] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] >= 0) & (cells[:, 1] < ny)
    mask[cells[keep, 0], cells[keep, 1]] = True
    return mask
