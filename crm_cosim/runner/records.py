"""The typed record of a run's summary.

`RunSummary` is what `run_scenario` returns as
``result.summary`` and what ``replay`` recomputes from a log.  Its top-level fields are
typed; the per-phase, per-model and per-controller tables stay JSON tables (their keys
depend on the scenario: a lobe target adds ``lobe_switches``, a cluster model
``residence``), because that is how the log's ``/metrics`` and a sweep's columns
(``controllers.<name>.J``) address them.  `RunSummary.to_dict` is exactly the JSON
written to ``/metrics``; `RunSummary.from_dict` reads it back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: a table of figures: name -> number, text, list or a nested table
Figures = dict[str, Any]


@dataclass
class RunSummary:
    """A run's summary: what ran, how it ended, and the figures of its phases, models and
    controllers.

    Attributes:
        scenario: the scenario's name.
        status: ``completed``, ``failed``, ``interrupted`` or ``truncated`` (a cut log).
        time_unit: the unit of the scenario's time axis (``s`` unless it says otherwise).
        simulated_time: simulated time from the first phase's start to the last end.
        phases: per phase, per plant, the statistics of each output and input
            (``phases[phase][plant]["outputs"][name]["mean"]``).
        models: per model, its fit and test figures (``K``, ``library_terms``, ``test``).
        controllers: per controller, its closed-loop figures (``J``, ``time_to_target``,
            ``solver``, ``signals``, ``unforced`` ...).
        wall_time: seconds the run took (``None`` before it is known).
        error: the run's error line, if it ended with one.
        ended_by: the plant that ended the run by terminating (``plant``, ``t``,
            ``reason``), if one did; the run is then completed at that time.
        phases_not_run: the phases a terminating plant left unrun.
    """

    scenario: str
    status: str
    time_unit: str = "s"
    simulated_time: float = 0.0
    phases: dict[str, Figures] = field(default_factory=dict)
    models: dict[str, Figures] = field(default_factory=dict)
    controllers: dict[str, Figures] = field(default_factory=dict)
    wall_time: float | None = None
    error: str | None = None
    ended_by: Figures | None = None
    phases_not_run: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The summary as the JSON tree of the log's ``/metrics`` (unset fields left out)."""
        tree: dict[str, Any] = {
            "scenario": self.scenario, "status": self.status, "time_unit": self.time_unit,
            "simulated_time": self.simulated_time, "phases": self.phases,
            "models": self.models, "controllers": self.controllers}
        if self.wall_time is not None:
            tree["wall_time"] = self.wall_time
        if self.error is not None:
            tree["error"] = self.error
        if self.ended_by is not None:
            tree["ended_by"] = self.ended_by
            tree["phases_not_run"] = list(self.phases_not_run)
        return tree

    @classmethod
    def from_dict(cls, tree: dict[str, Any]) -> RunSummary:
        """A summary from the JSON of ``/metrics`` (missing entries take their defaults)."""
        def table(key: str) -> dict[str, Figures]:
            value = tree.get(key)
            return dict(value) if isinstance(value, dict) else {}

        wall = tree.get("wall_time")
        error = tree.get("error")
        return cls(scenario=str(tree.get("scenario", "?")), status=str(tree.get("status", "?")),
                   time_unit=str(tree.get("time_unit") or "s"),
                   simulated_time=float(tree.get("simulated_time") or 0.0),
                   phases=table("phases"), models=table("models"),
                   controllers=table("controllers"),
                   wall_time=float(wall) if wall is not None else None,
                   error=str(error) if error else None,
                   ended_by=tree["ended_by"] if isinstance(tree.get("ended_by"), dict)
                   else None, phases_not_run=list(tree.get("phases_not_run") or []))
