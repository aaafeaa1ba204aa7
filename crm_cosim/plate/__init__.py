"""The plate case study: a 2D flow over a flat plate at incidence with a leading-edge jet,
its built-in FMU ``plate`` and the scripts around it.  The tool's core imports none of it:
the FMU registry finds it through the ``crm_cosim.fmus`` entry point ``plate``
(`build.FMU`).

The flow solver (all of it runs inside the stand-alone FMU too):

* `config` — [`PlateConfig`][crm_cosim.plate.config.PlateConfig], its checks, the checkpoint key;
* `flow` — [`PlateFlow`][crm_cosim.plate.flow.PlateFlow], the lattice Boltzmann flow and its
  outputs; `kernels` (the generated stream-collide kernels), `geometry` (where the plate, its links
  and markers and the jet sit), `lattice` (D2Q9), `images` (vorticity PNGs);
* `structure` — the elastic filament (the flexible plate);
* `immersed`, `forcing`, `native` — the immersed-boundary coupling of filament, jets and flow (the
  compiled path's C code: ``coupling.c``);
* `checkpoints` — [`developed_flow`][crm_cosim.plate.checkpoints.developed_flow], cached spin-ups.

The FMU: `plate_fmu` (the pythonfmu slave) and `build` (builds it, ships this
package whole, registers it).  Analysis: `analysis` (shedding statistics),
`control_volume` (an independent account of the plate's force).  Scripts that read
or make runs with the tool: `force_log` (the shipped training log,
``data/plate_force_log.csv``) and `compare` (baseline against control from a run's
log).

Imports: the package imports itself relatively (``from .flow import PlateFlow``) and the
two core modules its FMU carries along relatively too (``from .. import toolchain``,
``from ..errors import PlantError``); only the modules that need the installed tool
(`build`'s registry entry, `force_log`, `compare`) import other parts of
``crm_cosim`` by name.
"""
