"""What the models have in common: scikit-learn estimators with one record format.

[`IdentifiedModel`][crm_cosim.model.base.IdentifiedModel] is the base of the CRM, SINDYc, DMDc and
the CROM.  It derives from scikit-learn's ``BaseEstimator``: the hyper-parameters are the
``__init__`` arguments, so ``get_params``/``set_params`` (nested into the strategy objects too),
``repr`` and ``sklearn.base.clone`` come from it.
[`IdentifiedModel.to_record`][crm_cosim.model.base.IdentifiedModel.to_record] gives a fitted model
as plain data (numbers, strings, lists and numpy arrays: the ``/model`` message of the log), and
[`IdentifiedModel.from_record`][crm_cosim.model.base.IdentifiedModel.from_record] rebuilds the model
from it, as written by this or by an earlier version.  `ClusterModel` marks the models that cluster
the feature space, so callers ask a type instead of probing attributes.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from sklearn.base import BaseEstimator

from crm_cosim.errors import ModelError
from crm_cosim.model.dynamics import PolynomialDynamics

_TEXT_LISTS = frozenset({"library_terms_", "latent_names_", "feature_names_", "input_names_"})
_INTEGER_ARRAYS = frozenset({"kept_columns_", "exponents_", "labels_"})
_INTEGERS = frozenset({"n_library_terms_"})
_FLOATS = frozenset({"dt_", "inertia_"})


class IdentifiedModel(BaseEstimator):
    """Base of the models identified from sampled trajectories (see the module docstring).

    A subclass lists its fitted attributes in ``_RECORD_FIELDS`` (the record's key is the
    name without its trailing ``_``; names without one are hyper-parameters repeated for
    the reader) and may override `_record_params`, `_params_from_record` (how
    its hyper-parameters are written, e.g. older flat keys) and `_restore` (derived
    attributes and checks after the fields are set).
    """

    #: the fitted attributes of the record, in order
    _RECORD_FIELDS: ClassVar[tuple[str, ...]] = ()
    #: fields a model may lack (read from a file or record written before they existed)
    _OPTIONAL_FIELDS: ClassVar[frozenset[str]] = frozenset({"feature_min_", "feature_max_"})
    #: the attribute whose presence means "fitted"
    _FITTED: ClassVar[str] = "n_features_in_"

    def _check_fitted(self) -> None:
        if not hasattr(self, self._FITTED):
            raise ModelError(f"this {type(self).__name__} is not fitted yet: call fit() first")

    # ------------------------------------------------------------------ the record
    def to_record(self) -> dict[str, Any]:
        """The fitted model as plain data: its fitted arrays and names, ``params`` (the
        hyper-parameters) and, for a model the MPC can use, ``dynamics`` (the
        [`PolynomialDynamics`][crm_cosim.model.dynamics.PolynomialDynamics] arrays)."""
        self._check_fitted()
        record: dict[str, Any] = {}
        for name in self._RECORD_FIELDS:
            if name in self._OPTIONAL_FIELDS and not hasattr(self, name):
                continue
            record[name.rstrip("_")] = getattr(self, name)
        record["params"] = self._record_params()
        dynamics = getattr(self, "dynamics", None)
        if dynamics is not None:
            record["dynamics"] = dynamics_record(dynamics())
        return record

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> IdentifiedModel:
        """The fitted model of a [`to_record`][crm_cosim.model.base.IdentifiedModel.to_record]
        record (also as read back from JSON); a missing or malformed field is a ModelError."""
        try:
            model = cls(**cls._params_from_record(dict(record["params"])))
            for name in cls._RECORD_FIELDS:
                key = name.rstrip("_")
                if key == name:  # a hyper-parameter, set above
                    continue
                if key not in record and name in cls._OPTIONAL_FIELDS:
                    continue
                setattr(model, name, _field(name, record[key]))
            model._restore()
        except ModelError as error:
            raise ModelError(f"the logged {cls.__name__}: {error}") from None
        except (KeyError, TypeError, ValueError, IndexError) as error:
            raise ModelError(f"the logged {cls.__name__} is incomplete or invalid "
                             f"({type(error).__name__}: {error})") from None
        return model

    def _record_params(self) -> dict[str, Any]:
        """The hyper-parameters as the record writes them (plain values)."""
        return {name: _plain(value) for name, value in self.get_params(deep=False).items()}

    @classmethod
    def _params_from_record(cls, params: dict[str, Any]) -> dict[str, Any]:
        """The ``__init__`` arguments of a record's ``params``."""
        return params

    def _restore(self) -> None:
        """Derived attributes and consistency checks after
        [`from_record`][crm_cosim.model.base.IdentifiedModel.from_record] set the fields (a subclass
        extends it)."""


class ClusterModel(IdentifiedModel):
    """Base of the models that cluster the feature space (the CRM and the Markov CROM).

    A fitted cluster model has ``centroids_`` (K, n) in original units, ``labels_`` and
    ``assign(X)`` (the nearest centroid of each row); callers test
    ``isinstance(model, ClusterModel)`` (or `is_cluster_model`) instead of probing
    for ``centroids_``.
    """

    centroids_: np.ndarray

    def assign(self, X: np.ndarray) -> np.ndarray:  # pragma: no cover - overridden
        """Cluster label (nearest centroid) of each row of ``X``."""
        raise NotImplementedError

    @property
    def n_clusters_(self) -> int:
        """The number of clusters K of the fitted model."""
        return int(np.asarray(self.centroids_).shape[0])


def is_cluster_model(model: Any) -> bool:
    """Whether ``model`` is a fitted cluster model."""
    return isinstance(model, ClusterModel) and hasattr(model, "centroids_")


def dynamics_record(dynamics: PolynomialDynamics) -> dict[str, Any]:
    """The arrays of a [`PolynomialDynamics`][crm_cosim.model.dynamics.PolynomialDynamics] as a
    table."""
    return {"exponents": dynamics.exponents, "coefficients": dynamics.coefficients,
            "input_scale": dynamics.input_scale, "input_offset": dynamics.input_offset,
            "output_matrix": dynamics.output_matrix, "output_offset": dynamics.output_offset,
            "dt": dynamics.dt, "term_names": list(dynamics.term_names)}


def check_shapes(model: Any, expected: dict[str, tuple[int, ...]]) -> None:
    """Raise a ModelError if a fitted array of ``model`` has another shape (attributes it
    lacks are skipped)."""
    for name, shape in expected.items():
        value = getattr(model, name, None)
        if value is not None and np.shape(value) != shape:
            raise ModelError(f"array {name} has shape {np.shape(value)}, expected {shape}")


def _field(name: str, value: Any) -> Any:
    """A record field as the fitted attribute: names as lists of str, counts as int, steps
    as float, index arrays as int arrays, the rest as finite float arrays."""
    if name in _TEXT_LISTS:
        return [str(v) for v in value]
    if name in _INTEGERS:
        return int(value)
    if name in _FLOATS:
        return float(value)
    if name in _INTEGER_ARRAYS:
        array = np.asarray(value, dtype=float)
        if not np.array_equal(array, np.round(array)):
            raise ModelError(f"{name} holds non-integers")
        return array.astype(int)
    array = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ModelError(f"array {name} contains NaN or Inf")
    return array


def _plain(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value
