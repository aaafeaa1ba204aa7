"""A fitted model in the log: the ``/model`` record, and the model rebuilt from it."""

from __future__ import annotations

from typing import Any

from crm_cosim.runner.build import model_class
from crm_cosim.scenario import (
    ModelSpec,
)


def model_record(name: str, spec: ModelSpec, model: Any, analysis: dict[str, Any] | None,
                 k_curve: dict[str, list[float]] | None, test: dict[str, Any]) -> dict[str, Any]:
    """The ``/model`` message: the model's name, type, scenario table and test results,
    then the model's own record ([`to_record`][crm_cosim.model.base.IdentifiedModel.to_record]:
    everything needed to rebuild it), its cluster analysis and K-selection curve."""
    record: dict[str, Any] = {"name": name, "type": spec.type,
                              "spec": spec.model_dump(mode="json"), "test": test,
                              **model.to_record()}
    if analysis:
        record["analysis"] = analysis
    if k_curve:
        record["k_selection"] = k_curve
    return record


def logged_model(record: dict[str, Any]) -> Any:
    """The fitted model of a ``/model`` record (as read back from the log); a record this
    version cannot rebuild it from is a [`ModelError`][crm_cosim.errors.ModelError]."""
    return model_class(record.get("type", "crm")).from_record(record)
