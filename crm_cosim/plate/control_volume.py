"""The force on a body from a momentum control volume of lattice cells.

An independent account of the plate's force: over one lattice step, the momentum of the
fluid in a set of cells changes by the momentum that streams across its faces (the
lattice's momentum flux, which carries the convective flux, the pressure and the viscous
stress) plus the body forces acting inside.  With a volume that holds every cell the
plate's markers act on and none of an off-body actuator's, minus that change is the force
the fluid exerts on the plate, measured from the populations alone.

Only the immersed (flexible) plate is covered: the rigid plate's bounce-back rewrites
populations inside the solid after the collision.  Used by the tests and the docs' studies;
the FMU does not need it.
"""

from __future__ import annotations

import numpy as np

from .lattice import CX, CY


class ControlVolume:
    """A set of cells of a plate flow's lattice and its momentum balance per step.

    Args:
        mask: (nx + 2, ny + 2) booleans over the lattice with its ghost layers; the cells
            must stay at least two cells inside the domain (the ghost layers are rewritten
            at every step).
    """

    def __init__(self, mask: np.ndarray) -> None:
        mask = np.asarray(mask, dtype=bool)
        inside = np.argwhere(mask)
        if len(inside) == 0:
            raise ValueError("the control volume holds no cell")
        lo, hi = inside.min(axis=0) - 1, inside.max(axis=0) + 2
        if (lo < 1).any() or (hi > np.array(mask.shape) - 1).any():
            raise ValueError("the control volume must stay two cells inside the domain")
        self.window = (slice(lo[0], hi[0]), slice(lo[1], hi[1]))
        m = mask[self.window].copy()
        self.mask = m
        # per direction: the cells whose population streams into / out of the volume
        self._entering, self._leaving = [], []
        for q in range(9):
            lands_inside = np.roll(m, (-CX[q], -CY[q]), axis=(0, 1))
            self._entering.append(~m & lands_inside)
            self._leaving.append(m & ~lands_inside)

    def momentum(self, pdfs: np.ndarray) -> np.ndarray:
        """The fluid's momentum (x, y) in the volume (lattice units)."""
        f = pdfs[self.window][self.mask].astype(np.float64)  # (cells, 9)
        return np.array([f @ CX, f @ CY]).sum(axis=1)

    def influx(self, pdfs: np.ndarray) -> np.ndarray:
        """The momentum (x, y) that streams into the volume in the coming step, net."""
        f = pdfs[self.window]
        net = np.zeros(2)
        for q in range(1, 9):
            moved = float(f[..., q][self._entering[q]].sum() - f[..., q][self._leaving[q]].sum())
            net += moved * np.array([CX[q], CY[q]])
        return net

    def step(self, flow: object) -> np.ndarray:
        """Advance ``flow`` (a [`PlateFlow`][crm_cosim.plate.flow.PlateFlow]) one
        lattice step; return the momentum (x, y) the body forces inside the volume gave the
        fluid during it (lattice units: the plate's force on the fluid, if the volume holds
        exactly the plate's force cells)."""
        before = flow._src
        start, entering = self.momentum(before), self.influx(before)
        flow.step(1)
        return self.momentum(flow._src) - start - entering


def plate_volume(flow: object, margin: int = 3) -> np.ndarray:
    """A control-volume mask around the immersed plate: every cell within ``margin`` cells
    (Chebyshev distance) of a marker's support, less the off-body jet's cells."""
    shape = (flow.nx + 2, flow.ny + 2)
    base = np.rint(flow._marker_map @ flow.filament.nodes()).astype(np.int64)
    mask = np.zeros(shape, dtype=bool)
    reach = margin + 1  # the support's own cell, then the margin
    for dx in range(-reach, reach + 1):
        for dy in range(-reach, reach + 1):
            mask[base[:, 0] + dx, base[:, 1] + dy] = True
    if flow.config.jet != "transpiration":
        mask[flow._jet_x, flow._jet_y] = False
    return mask
