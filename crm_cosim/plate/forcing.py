"""The body-force field of the plate flow: the immersed plate and the jets, every step.

`ImmersedForcing` is the part of [`PlateFlow`][crm_cosim.plate.flow.PlateFlow] (its base class) that
fills the field the forced collision reads: an off-body jet's force (the momentum source,
or the velocity point's holding force) and the flexible plate's, the reaction of the
filament's markers (`immersed`) with the filament (`structure`) advanced in
the same, strongly coupled step.  The compiled coupling (`native`, ``coupling.c``)
does the plate's part in one C call; the numpy path here is its reference.  It works on
the lattice, the filament and the jet cells that ``PlateFlow.__init__`` sets up.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import native
from .config import PlateConfig, PlateParameterError
from .geometry import marker_map
from .immersed import ImmersedBoundary, flat_view
from .lattice import CX, CY
from .structure import Filament


class ImmersedForcing:
    """The immersed boundary, the filament's coupled step and the jets' body force of a
    [`PlateFlow`][crm_cosim.plate.flow.PlateFlow] (see the module docstring)."""

    # what PlateFlow.__init__ sets before it calls _setup_immersed_boundary
    config: PlateConfig
    filament: Filament | None
    nx: int
    ny: int
    dtype: type
    jet_ratio: float
    time: float
    _src: np.ndarray
    _dst: np.ndarray
    _jet_x: np.ndarray
    _jet_y: np.ndarray
    _jet_weight: np.ndarray

    def _setup_immersed_boundary(self) -> None:
        """Markers of the immersed boundary: the filament's, evenly spaced in arc length,
        about one per cell, each given a trapezoidal share of the arc (the first is the
        leading edge, where the ``velocity`` jet blows)."""
        cfg = self.config
        self._force: np.ndarray | None = None
        self._ib: ImmersedBoundary | None = None
        self._native: native.NativeCoupling | None = None
        self._ib_cells: np.ndarray | None = None
        self._n_plate_markers = 0
        self._box_bounds: tuple[int, int, int, int] | None = None
        self._jet_impulse = np.zeros(2)  # force injected by the jet, summed over advance()
        self._jet_impulse_steps = 0
        if not cfg.immersed:
            return
        self._force = np.zeros((self.nx + 2, self.ny + 2, 2), dtype=self.dtype, order="F")
        spacing = []
        if self.filament is not None:
            f = self.filament
            n = cfg.cells_per_chord
            # markers from filament nodes (linear in arc length), their shares of the arc
            self._marker_map, share = marker_map(f.length, f.ds, f.n_segments, n)
            spacing.append(share)
            self._n_plate_markers = len(share)
            # gravity along the free stream (Froude number g c / U^2), on the nodal masses
            g = cfg.froude * cfg.lattice_velocity ** 2 / n
            self._weight = np.zeros((f.n_segments + 1, 2))
            self._weight[1:, 0] = f.node_masses * g
        strides = tuple(int(x) // self._src.itemsize for x in self._src.strides)
        self._ib = ImmersedBoundary(np.concatenate(spacing), strides, self._force.shape)
        self._force_flat = self._force.ravel(order="F")  # a view: the field is F-contiguous
        # the off-body jet's cells in the flat field (its y component), and the offsets of
        # the populations they pull (the velocity point reads the flow there)
        self._jet_offsets = np.ravel_multi_index(
            (self._jet_x, self._jet_y, np.ones_like(self._jet_x)), self._force.shape, order="F")
        sx, sy, sq = strides
        self._jet_pull = ((self._jet_x[:, None] - CX[None, :]) * sx
                          + (self._jet_y[:, None] - CY[None, :]) * sy
                          + np.arange(9)[None, :] * sq)
        self._pdfs_flat = {id(a): flat_view(a) for a in (self._src, self._dst)}
        self.native_coupling = True

    @property
    def native_coupling(self) -> bool:
        """Whether the immersed boundary and the filament step in one compiled C call
        (``native.py``; the same arithmetic as the numpy path up to the order of sums).
        Setting it ``True`` is a request: it stays ``False`` without a working C compiler,
        in single precision, or without a filament."""
        return self._native is not None

    @native_coupling.setter
    def native_coupling(self, enabled: bool) -> None:
        self._native = None
        if not (enabled and self.filament is not None and self._ib is not None
                and self.dtype == np.float64):
            return
        lib = native.library()
        if lib is None:
            return
        self._native = self._new_native_coupling(lib)
        self._addresses = {id(a): a.ctypes.data for a in (self._src, self._dst)}
        self._force_address = self._force.ctypes.data

    def _new_native_coupling(self, lib: Any, lapack: bool = False) -> native.NativeCoupling:
        ib = self._ib
        # the support cells stay where _update_box keeps the box: [2, nx - 1] x [2, ny - 1]
        return native.NativeCoupling(lib, self.filament, self._marker_map, self._weight,
                                     ib.spacing, tuple(ib._pdf_strides), ib._force_shape,
                                     self.nx - 1, self.ny - 1, lapack=lapack)

    def _locate_markers(self) -> None:
        """Place the markers where the filament is now, and the box of cells the body force
        can reach (the forced kernel's region)."""
        ib = self._ib
        ib.locate(self._marker_map @ self.filament.nodes())
        self._update_box()

    def _update_box(self) -> None:
        ib = self._ib
        if ib.bounds == self._box_bounds:
            return  # the same support cells: the same box
        x0, x1, y0, y1 = ib.bounds
        if self.config.jet != "transpiration":
            x0, x1 = min(x0, int(self._jet_x.min())), max(x1, int(self._jet_x.max()))
            y0, y1 = min(y0, int(self._jet_y.min())), max(y1, int(self._jet_y.max()))
        if x0 < 2 or y0 < 2 or x1 > self.nx - 1 or y1 > self.ny - 1:
            raise self._left_domain()
        # kernel views: the box plus one ghost layer on each side
        self._box = (slice(x0 - 1, x1 + 2), slice(y0 - 1, y1 + 2))
        self._box_bounds = ib.bounds

    def _left_domain(self) -> PlateParameterError:
        return PlateParameterError(f"plate left the flow domain at t={self.time:.3f} c/U; "
                                   "enlarge the domain or stiffen the plate")

    def _immersed_forcing(self, src: np.ndarray, jet_force: float
                          ) -> tuple[np.ndarray, np.ndarray]:
        """Fill the body-force field of the coming step (the jet's and the immersed
        boundary's) and advance the filament with it; return the plate markers' total
        force on the flow and the jet's own force on it.

        The filament and the flow are coupled strongly at the interface: the flow's
        reaction to the marker velocities (``F = C (V - U*)``, linear) enters the
        filament's step implicitly, so its new velocity and the force agree exactly.
        An explicit (staggered) coupling diverges within a convective time for a soft
        filament (Huang et al.'s, K_B = 0.0015) even at ten times its mass.  An off-body
        jet's force is written first and seen by the plate's markers as a force already in
        the field (exact when their supports are apart; where they overlap, the velocity
        point holds its velocity before the plate's force is added).
        """
        if self._ib_cells is not None:
            self._force_flat[self._ib_cells] = 0.0
        jet = np.zeros(2)
        if self.config.jet == "momentum_source":
            self._force_flat[self._jet_offsets] = self._jet_weight * jet_force
            jet[1] = jet_force
        elif self.config.jet == "velocity_point":
            jet[1] = self._hold_jet_velocity(src)
        if self._native is not None:
            marker_force, share = self._native_forcing(src)
            return marker_force, share if self.config.jet == "transpiration" else jet
        ib = self._ib
        self._locate_markers()
        predicted = ib.predict(self._pdfs_flat[id(src)], self._force_flat)
        compliance = ib.compliance()
        # transpiration: the leading-edge marker blows normal to the free stream
        blowing = np.zeros_like(predicted)
        if self.config.jet == "transpiration":
            blowing[0, 1] = self.jet_ratio * self.config.lattice_velocity
        # the force on the plate is -C (V + blowing - U*), V = mapping @ node velocities
        mapping = self._marker_map
        filament = self.filament
        try:
            filament.step(1.0, mapping.T @ (compliance @ (predicted - blowing)) + self._weight,
                          damping=compliance, damping_map=mapping)
        except ValueError as exc:  # a singular step: the plate's state is no longer sound
            raise PlateParameterError(
                f"plate structure failed at t={self.time:.3f} c/U ({exc}); lower the jet "
                "velocity ratio or stiffen the plate") from None
        targets = mapping @ filament.node_velocities() + blowing
        marker_force = ib.apply(self._force_flat, targets)
        self._ib_cells = ib.force_offsets
        if self.config.jet == "transpiration":
            jet = (compliance @ blowing).sum(axis=0)
        return marker_force.sum(axis=0), jet

    def _hold_jet_velocity(self, src: np.ndarray) -> float:
        """Write the velocity point's force (its y component) into the field and return
        its total: the force that makes the flow's interpolated normal velocity at the
        point ``u_jet`` in the coming step (none while the jet is off)."""
        if self.jet_ratio == 0.0:
            self._force_flat[self._jet_offsets] = 0.0
            return 0.0
        f = self._pdfs_flat[id(src)][self._jet_pull].astype(np.float64)  # (cells, 9)
        rho = f.sum(axis=1)
        w = self._jet_weight
        predicted = float(w @ ((f @ CY) / rho))
        target = self.jet_ratio * self.config.lattice_velocity
        density = 2.0 * rho * w * (target - predicted) / float(w @ w)
        self._force_flat[self._jet_offsets] = density
        return float(density.sum())

    def _native_forcing(self, src: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`_immersed_forcing`'s markers, filament step and force in one C call."""
        coupling, ib = self._native, self._ib
        blow = self.jet_ratio * self.config.lattice_velocity \
            if self.config.jet == "transpiration" else 0.0
        code = coupling.step(self._addresses[id(src)], self._force_address, blow)
        if code != 0:
            if code == -2:
                raise RuntimeError("plate coupling: too little scratch space")
            if code == -3:
                raise self._left_domain()
            raise PlateParameterError(
                f"plate structure failed at t={self.time:.3f} c/U (the coupled system is "
                f"singular, code {code}); lower the jet velocity ratio or stiffen the plate")
        filament, state = self.filament, coupling.state
        filament._previous = (filament.theta, filament.omega)
        filament.theta = state[4].copy()
        filament.omega = state[5].copy()
        if coupling.support_changed:  # the markers moved to other nearest cells
            ib.set_support(*coupling.support())
            self._update_box()
        self._ib_cells = ib.force_offsets
        out = coupling.out
        return out[:2].copy(), out[2:].copy()
