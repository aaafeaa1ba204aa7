"""The plate flow: a 2D lattice Boltzmann flow over a flat plate and its built-in FMU.

* :mod:`.solver` — the solver (:class:`~crm_cosim.builtin.plate.solver.PlateFlow`,
  :func:`~crm_cosim.builtin.plate.solver.developed_flow`);
* :mod:`.plate_fmu` / :mod:`.build` — the built-in FMU ``plate`` (PythonFMU);
* :mod:`.analysis` — shedding statistics.

The shipped force log and the baseline-vs-control comparison of a run's log read runs, so
they live in the runner (:mod:`crm_cosim.runner.force_log`,
:mod:`crm_cosim.runner.plate_compare`).
"""
