"""FMI 2.0 Co-Simulation slave of the plate flow (built with pythonfmu).

Input ``u_jet`` (jet velocity ratio u_jet/U, + blowing / - suction); outputs ``C_L``,
``C_L_dot``, ``C_D`` (the total force the fluid exerts on the plate), ``C_mu`` (the paper's
nominal coefficient), ``C_mu_injected`` and ``C_jet`` (the jet's own force), the tip's
motion; time in convective units c/U measured from the (cached)
developed-flow start.  FMU state get/set restores the solver bit-exactly.

With ``snapshot_interval > 0`` and a ``snapshot_dir``, the slave writes the vorticity field
as a PNG file ``vorticity_<time>.png`` into that directory at the first communication point
at or after every multiple of the interval (and at the start): a plain-file side channel
any FMI host can read (crm-cosim records the images into its MCAP log).

Built into the FMU by `build`, which ships this package whole (the entry module of
the FMU imports `plate` from here).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from .checkpoints import developed_flow
from .config import PlateConfig, PlateParameterError
from .images import DEFAULT_VORTICITY_RANGE

_EPS = 1e-9  # convective times: communication points are matched to this tolerance


class plate(Fmi2Slave):  # noqa: N801 - the class name is the FMU model name
    """2D lattice Boltzmann flow over a rigid or flexible flat plate with a leading-edge jet."""

    author = "crm-cosim"
    description = (
        "D2Q9 lattice Boltzmann flow over a rigid or flexible (immersed-boundary) flat "
        "plate at incidence with a leading-edge jet; time in chord/free-stream units"
    )

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        defaults = PlateConfig()
        self.Re = defaults.reynolds
        self.alpha = defaults.alpha_deg
        self.cells_per_chord = 16
        self.domain_length = defaults.domain_length
        self.domain_height = defaults.domain_height
        self.collision = "cumulant"
        self.precision = defaults.precision
        self.threads = defaults.threads
        self.jet_width = defaults.jet_width
        self.structure = defaults.structure
        self.stiffness = defaults.stiffness
        self.mass_ratio = defaults.mass_ratio
        self.segments = defaults.segments
        self.support = defaults.support
        self.hinge_stiffness = defaults.hinge_stiffness
        self.jet = defaults.jet
        self.filter_cutoff = defaults.filter_cutoff
        self.spinup_time = 80.0
        self.use_cache = True
        self.snapshot_interval = 0.0
        self.snapshot_dir = ""
        self.vorticity_range = DEFAULT_VORTICITY_RANGE
        self.u_jet = 0.0
        self.C_L = 0.0
        self.C_L_dot = 0.0
        self.C_D = 0.0
        self.C_mu = 0.0
        self.C_mu_injected = 0.0
        self.C_jet = 0.0
        self.jet_overlap = 0.0
        self.tip_dx = 0.0
        self.tip_dy = 0.0
        self.tip_angle = 0.0
        self._solver = None
        self._t0 = 0.0
        self._next_snapshot = math.inf
        parameter = {"causality": Fmi2Causality.parameter, "variability": Fmi2Variability.fixed}
        for name, kind, text in (
            ("Re", Real, "Reynolds number U c / nu"),
            ("alpha", Real, "angle of attack [deg]"),
            ("cells_per_chord", Integer, "lattice cells per chord"),
            ("domain_length", Real, "domain length [chords]"),
            ("domain_height", Real, "domain height [chords] (periodic)"),
            ("collision", String, "collision model: trt or cumulant"),
            ("precision", String, "floating point precision: double or single"),
            ("threads", Integer, "OpenMP threads of the kernel"),
            ("jet_width", Real, "jet slot width sigma/c used in C_mu"),
            ("structure", String, "plate structure: rigid or flexible"),
            ("stiffness", Real, "flexible plate bending stiffness K_B = EI/(rho U^2 c^3)"),
            ("mass_ratio", Real, "flexible plate mass ratio M_rho = rho_s h/(rho c)"),
            ("segments", Integer, "flexible plate segments"),
            ("support", String, "flexible plate leading edge: clamped or hinged"),
            ("hinge_stiffness", Real, "hinge torsional stiffness k/(rho U^2 c^2)"),
            ("jet", String, "jet actuator: momentum_source, velocity_point (both 0.0616 c above "
             "the leading edge) or transpiration (the leading edge's marker)"),
            ("filter_cutoff", Real, "cut-off of the force coefficients' filter [U/c]"),
            ("spinup_time", Real, "developed-flow spin-up before t=0 [c/U]"),
            ("use_cache", Boolean, "reuse a cached spin-up checkpoint"),
            ("snapshot_interval", Real, "vorticity image interval [c/U]; 0: no images"),
            ("snapshot_dir", String, "directory the vorticity PNG images are written to"),
            ("vorticity_range", Real, "vorticity colour range of the images [U/c]"),
        ):
            self.register_variable(kind(name, description=text, **parameter))
        self.register_variable(
            Real("u_jet", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                 description="jet velocity ratio u_jet/U (+ blowing, - suction)")
        )
        for name, text in (
            ("C_L", "lift coefficient (filtered)"),
            ("C_L_dot", "smoothed time derivative of C_L [per c/U]"),
            ("C_D", "drag coefficient (filtered)"),
            ("C_mu", "momentum coefficient (2 sigma/c)(u_jet/U)^2 of the current input"),
            ("C_mu_injected", "2|F_jet|/(rho U^2 c) of the force the jet injected, mean of "
             "the last step"),
            ("C_jet", "the jet's own force normal to the free stream, F_y/(rho U^2 c/2), mean "
             "of the last step (not in C_L unless the jet is the plate's transpiration)"),
            ("jet_overlap", "fraction of the jet's delta weight on the plate's support cells "
             "(0: apart; 1: transpiration)"),
            ("tip_dx", "trailing-edge displacement along the free stream [c]"),
            ("tip_dy", "trailing-edge displacement normal to the free stream [c]"),
            ("tip_angle", "trailing-edge slope relative to the undeformed plate [deg]"),
        ):
            self.register_variable(
                Real(name, causality=Fmi2Causality.output,
                     variability=Fmi2Variability.continuous, description=text)
            )

    def _config(self) -> PlateConfig:
        return PlateConfig(
            reynolds=float(self.Re), alpha_deg=float(self.alpha),
            cells_per_chord=int(self.cells_per_chord), domain_length=float(self.domain_length),
            domain_height=float(self.domain_height), collision=str(self.collision),
            precision=str(self.precision), threads=int(self.threads),
            jet_width=float(self.jet_width), structure=str(self.structure),
            stiffness=float(self.stiffness), mass_ratio=float(self.mass_ratio),
            segments=int(self.segments), support=str(self.support),
            hinge_stiffness=float(self.hinge_stiffness), jet=str(self.jet),
            filter_cutoff=float(self.filter_cutoff),
        ).validated()

    def _publish(self) -> None:
        s = self._solver
        self.C_L, self.C_L_dot, self.C_D = s.lift, s.lift_rate, s.drag
        self.C_mu = s.momentum_coefficient
        self.C_mu_injected = s.injected_momentum_coefficient
        self.C_jet = s.jet_force[1]
        self.jet_overlap = s.actuator_overlap
        self.tip_dx, self.tip_dy = s.tip_displacement
        self.tip_angle = s.tip_angle

    def _check_snapshots(self) -> None:
        interval, directory = float(self.snapshot_interval), str(self.snapshot_dir)
        if not (math.isfinite(interval) and interval >= 0):
            raise PlateParameterError(f"plate snapshot_interval must be >= 0, got {interval}")
        limit = float(self.vorticity_range)
        if not (math.isfinite(limit) and limit > 0):
            raise PlateParameterError(f"plate vorticity_range must be > 0, got {limit}")
        if interval > 0 and directory:
            try:
                Path(directory).mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise PlateParameterError(
                    f"plate snapshot_dir {directory!r} cannot be created: "
                    f"{exc.strerror or exc}") from None

    def _snapshots_on(self) -> bool:
        return float(self.snapshot_interval) > 0 and bool(str(self.snapshot_dir))

    def _write_snapshot(self, t: float) -> None:
        """Write the vorticity image at FMU time ``t`` (atomically: other processes may
        be watching the directory)."""
        path = Path(str(self.snapshot_dir)) / f"vorticity_{t:013.6f}.png"
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_bytes(self._solver.vorticity_png(float(self.vorticity_range)))
        os.replace(tmp, path)

    def _snapshot_due(self, t: float) -> None:
        if t + _EPS < self._next_snapshot:
            return
        self._write_snapshot(t)
        interval = float(self.snapshot_interval)
        self._next_snapshot = (math.floor((t + _EPS) / interval) + 1) * interval

    def exit_initialization_mode(self) -> None:
        try:
            config = self._config()
            self._check_snapshots()
            self._solver = developed_flow(
                config, spinup_time=float(self.spinup_time), use_cache=bool(self.use_cache)
            )
        except PlateParameterError as exc:
            self.log(f"plate: {exc}", status=Fmi2Status.error)
            raise
        self._t0 = self._solver.time
        self._solver.set_jet(self.u_jet)
        self._publish()
        self._next_snapshot = -math.inf  # the first step writes the starting state

    def do_step(self, current_time: float, step_size: float) -> bool:
        s = self._solver
        try:
            if self._snapshots_on():
                self._snapshot_due(current_time)  # the first image: the state at the start
            s.set_jet(self.u_jet)
            s.advance(self._t0 + current_time + step_size - s.time)
            self._publish()
            if self._snapshots_on():
                self._snapshot_due(current_time + step_size)
        except PlateParameterError as exc:
            self.log(f"plate: {exc}", status=Fmi2Status.error)
            return False
        except OSError as exc:
            self.log(f"plate: cannot write a vorticity image to {self.snapshot_dir!r}: "
                     f"{exc.strerror or exc}", status=Fmi2Status.error)
            return False
        return True

    def _get_fmu_state(self) -> dict[str, Any]:
        state = super()._get_fmu_state()
        if self._solver is not None:
            state["_solver_state"] = self._solver.get_state()
            state["_t0"] = self._t0
            state["_next_snapshot"] = self._next_snapshot
        return state

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        state = dict(state)
        solver_state = state.pop("_solver_state", None)
        t0 = state.pop("_t0", None)
        next_snapshot = state.pop("_next_snapshot", None)
        super()._set_fmu_state(state)
        if solver_state is not None and self._solver is not None:
            # get_state() returned copies; copy again so the saved state stays reusable.
            self._solver.set_state({k: (v.copy() if hasattr(v, "copy") else v)
                                    for k, v in solver_state.items()})
            self._t0 = t0
            self._next_snapshot = next_snapshot
            self._publish()
