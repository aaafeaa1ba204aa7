"""The parameters of a plate-flow case: [`PlateConfig`][crm_cosim.plate.config.PlateConfig], its
checks and its key.

[`PlateConfig.validated`][crm_cosim.plate.config.PlateConfig.validated] checks every parameter
before anything is allocated or compiled (one `PlateParameterError` naming the parameter and its
valid range); [`PlateConfig.key`][crm_cosim.plate.config.PlateConfig.key] is the text that keys the
spin-up checkpoints (it names the parameters and `SOLVER_VERSION`, never a file or module, so a
checkpoint stays valid wherever the package is imported from: the tree, an installed copy or a plate
FMU).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import PlantError
from .structure import SUPPORTS


class PlateParameterError(PlantError, ValueError):
    """A plate-flow parameter outside its valid (or numerically stable) range."""


COLLISIONS = ("trt", "cumulant")
PRECISIONS = ("double", "single")
STRUCTURES = ("rigid", "flexible")
JETS = ("momentum_source", "velocity_point", "transpiration")
RENAMED_JETS = {
    "velocity": "the leading-edge marker's blowing is now jet = 'transpiration'; the paper's "
                "off-body velocity point (Appendix E5) is jet = 'velocity_point'"}
SOLVER_VERSION = 6
"""Bumped whenever the numerics change, so cached spin-up checkpoints are not reused."""
MIN_TAU = {"trt": 0.51, "cumulant": 0.5005}
"""Smallest relaxation time accepted per collision model (stability limit at U=0.1)."""


@dataclass(frozen=True)
class PlateConfig:
    """Parameters of a plate-flow case (all lengths in chords, velocities over U).

    Args:
        reynolds: Reynolds number U c / ν.
        alpha_deg: angle of attack in degrees, in [0, 90].
        cells_per_chord: lattice cells per chord, an integer in [8, 256].
        domain_length: domain length in chords.
        domain_height: domain height in chords (periodic top and bottom).
        leading_edge_x: the leading edge's distance from the inlet, in chords.
        collision: the lattice Boltzmann collision model, ``"trt"`` or ``"cumulant"``.
        precision: floating-point precision of the kernel, ``"double"`` or ``"single"``.
        threads: OpenMP threads of the kernel, in [1, 64].
        lattice_velocity: the free stream U in lattice units, in (0, 0.2] (low Mach number).
        jet_width: the jet slot's width σ/c (used in C_mu and by the momentum source).
        jet_height: the actuator's height above the leading edge, in chords.
        filter_cutoff: the cut-off of the force coefficients' critically damped filter, in U/c.
        max_jet_ratio: the largest accepted |u_jet/U|.
        structure: ``"flexible"`` (an immersed elastic filament) or ``"rigid"``.
        stiffness: bending stiffness K_B = EI/(ρU²c³) of the flexible plate.
        mass_ratio: mass ratio M_ρ = ρ_s h/(ρc) of the flexible plate.
        segments: segments of the flexible plate's filament.
        support: the flexible plate's leading edge, ``"clamped"`` or ``"hinged"``.
        hinge_stiffness: torsional stiffness k/(ρU²c²) of a hinged leading edge (0: free).
        jet: the actuator, ``"momentum_source"``, ``"velocity_point"`` or ``"transpiration"``.
        froude: gravity along the free stream as the Froude number g c / U² (0: none).
    """

    reynolds: float = 100.0
    alpha_deg: float = 35.0
    cells_per_chord: int = 32
    domain_length: float = 20.0
    domain_height: float = 10.0
    leading_edge_x: float = 5.0
    collision: str = "trt"
    precision: str = "double"
    threads: int = 2
    lattice_velocity: float = 0.1
    jet_width: float = 0.0077
    jet_height: float = 0.0616
    filter_cutoff: float = 4.0
    max_jet_ratio: float = 4.0
    structure: str = "flexible"
    stiffness: float = 0.3125
    mass_ratio: float = 3.0
    segments: int = 65
    support: str = "clamped"
    hinge_stiffness: float = 0.0
    jet: str = "momentum_source"
    froude: float = 0.0

    @property
    def immersed(self) -> bool:
        """Whether the flow carries immersed-boundary markers (a forced kernel)."""
        return self.structure == "flexible"

    @property
    def viscosity(self) -> float:
        """Lattice kinematic viscosity from Re = U c / nu."""
        return self.lattice_velocity * self.cells_per_chord / self.reynolds

    @property
    def tau(self) -> float:
        """BGK-equivalent relaxation time of the shear moments."""
        return 3.0 * self.viscosity + 0.5

    @property
    def steps_per_convective_time(self) -> float:
        """Lattice steps per convective time unit c/U."""
        return self.cells_per_chord / self.lattice_velocity

    @property
    def shape(self) -> tuple[int, int]:
        """Interior lattice size (nx, ny)."""
        n = self.cells_per_chord
        return int(round(self.domain_length * n)), int(round(self.domain_height * n))

    def validated(self) -> PlateConfig:
        """Return self after checking every parameter; raise PlateParameterError otherwise."""
        _finite = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if isinstance(getattr(self, f.name), float)
        }
        for name, value in _finite.items():
            if not math.isfinite(value):
                raise PlateParameterError(f"plate parameter {name} must be finite, got {value}")
        if self.reynolds <= 0:
            raise PlateParameterError(f"plate parameter Re must be positive, got {self.reynolds}")
        if not 0.0 <= self.alpha_deg <= 90.0:
            raise PlateParameterError(
                f"plate parameter alpha must be in [0, 90] degrees, got {self.alpha_deg}"
            )
        if int(self.cells_per_chord) != self.cells_per_chord or not (
            8 <= self.cells_per_chord <= 256
        ):
            raise PlateParameterError(
                "plate parameter cells_per_chord must be an integer in [8, 256], "
                f"got {self.cells_per_chord}"
            )
        if self.collision not in COLLISIONS:
            raise PlateParameterError(
                f"plate parameter collision must be one of {COLLISIONS}, got {self.collision!r}"
            )
        if self.precision not in PRECISIONS:
            raise PlateParameterError(
                f"plate parameter precision must be one of {PRECISIONS}, got {self.precision!r}"
            )
        if int(self.threads) != self.threads or not 1 <= self.threads <= 64:
            raise PlateParameterError(
                f"plate parameter threads must be an integer in [1, 64], got {self.threads}"
            )
        if not 0.0 < self.lattice_velocity <= 0.2:
            raise PlateParameterError(
                "plate parameter lattice_velocity must be in (0, 0.2] (low Mach number), "
                f"got {self.lattice_velocity}"
            )
        if self.tau < MIN_TAU[self.collision]:
            max_re = self.lattice_velocity * self.cells_per_chord / ((MIN_TAU[self.collision]
                                                                      - 0.5) / 3.0)
            raise PlateParameterError(
                f"plate relaxation time tau={self.tau:.5f} is below the stable limit "
                f"{MIN_TAU[self.collision]} of the {self.collision} collision (Re={self.reynolds}"
                f" at {self.cells_per_chord} cells per chord); use Re <= {max_re:.0f} or more "
                "cells per chord"
            )
        if not (math.isfinite(self.froude) and self.froude >= 0):
            raise PlateParameterError(f"plate parameter froude must be >= 0, got {self.froude}")
        if self.tau > 2.0:
            raise PlateParameterError(
                f"plate relaxation time tau={self.tau:.3f} is above 2 (Re={self.reynolds} too "
                "low for this resolution); raise Re or lower cells_per_chord"
            )
        le = self.leading_edge_x
        te_x = le + math.cos(math.radians(self.alpha_deg))
        if le < 1.0 or te_x > self.domain_length - 2.0:
            raise PlateParameterError(
                "plate must sit at least 1 chord behind the inlet and 2 chords before the outlet"
                f" (leading_edge_x={le}, domain_length={self.domain_length})"
            )
        if self.domain_height < 2.0:
            raise PlateParameterError(
                f"plate parameter domain_height must be at least 2 chords, got "
                f"{self.domain_height}"
            )
        if self.jet in RENAMED_JETS:
            raise PlateParameterError(
                f"plate parameter jet = {self.jet!r} was renamed: {RENAMED_JETS[self.jet]}")
        choices = {"structure": STRUCTURES, "support": SUPPORTS, "jet": JETS}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise PlateParameterError(
                    f"plate parameter {name} must be one of {allowed}, got "
                    f"{getattr(self, name)!r}")
        if self.jet != "momentum_source" and self.structure != "flexible":
            raise PlateParameterError(
                f"plate parameter jet = {self.jet!r} is an immersed-boundary actuator: it needs "
                "structure = 'flexible'")
        if int(self.segments) != self.segments or not 2 <= self.segments <= 1000:
            raise PlateParameterError(
                f"plate parameter segments must be an integer in [2, 1000], got {self.segments}")
        if self.hinge_stiffness < 0:
            raise PlateParameterError(
                f"plate parameter hinge_stiffness must be >= 0, got {self.hinge_stiffness}")
        for name in ("jet_width", "jet_height", "filter_cutoff", "max_jet_ratio",
                     "stiffness", "mass_ratio"):
            if getattr(self, name) <= 0:
                raise PlateParameterError(
                    f"plate parameter {name} must be positive, got {getattr(self, name)}"
                )
        return self

    def key(self) -> str:
        """A stable text key of every parameter that changes the flow (checkpoint caches).

        ``threads`` is left out: the kernel has no reductions, so the flow is bitwise the
        same on any number of threads.
        """
        fields = ",".join(f"{f.name}={getattr(self, f.name)!r}" for f in dataclasses.fields(self)
                          if f.name != "threads")
        return f"solver={SOLVER_VERSION},{fields}"


def momentum_coefficient(jet_ratio: np.ndarray | float, jet_width: float) -> np.ndarray | float:
    """``C_mu = (2 sigma/c) (u_jet/U)^2`` (instantaneous; average it for the paper's mean)."""
    return 2.0 * jet_width * np.square(jet_ratio)
