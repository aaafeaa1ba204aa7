"""The CRM's own file format: ``<name>.json`` (hyper-parameters, names, checksum) beside
``<name>.npz`` (the fitted arrays), no pickle; and the same two parts inlined in its log
record (``saved``), so that a log alone rebuilds the model bit for bit.

The JSON's ``params`` keep the flat keys of the first version (``decomposition`` as a
name with ``n_neighbors``, ``idw_power`` and ``lasso_alpha``; ``optimizer`` as a name with
``threshold``) whenever they name the strategies exactly, so files and logs stay readable
by earlier versions; other strategies are written as their tables.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from crm_cosim.errors import ModelError

#: a ClusterRegressionModel (the type is not imported: crm.py imports this module)
CRM = Any

FORMAT = "crm-cosim/cluster-regression-model"
FORMAT_VERSION = 1

#: the fitted arrays of the ``.npz`` part, in order
ARRAYS = ("x_min_", "x_range_", "u_min_", "u_range_", "centroids_normalized_", "centroids_",
          "labels_", "kept_columns_", "exponents_", "coefficients_", "feature_min_",
          "feature_max_")
#: arrays a file written before they existed lacks (the model then has no such attribute)
OPTIONAL_ARRAYS = ("feature_min_", "feature_max_")


def file_parts(model: CRM, stem: str
               ) -> tuple[dict[str, Any], dict[str, np.ndarray], bytes]:
    """The JSON meta, the arrays and the ``.npz`` bytes of a fitted model (arrays file
    ``<stem>.npz``, its SHA-256 in the meta)."""
    arrays = {name: np.asarray(getattr(model, name)) for name in ARRAYS
              if name not in OPTIONAL_ARRAYS or hasattr(model, name)}
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    data = buffer.getvalue()
    meta = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "params": model._record_params(),
        "dt": model.dt_,
        "n_features": model.n_features_in_,
        "n_inputs": model.n_inputs_,
        "n_library_terms": model.n_library_terms_,
        "inertia": model.inertia_,
        "feature_names": model.feature_names_,
        "input_names": model.input_names_,
        "library_terms": model.library_terms_,
        "arrays": f"{stem}.npz",
        "sha256": hashlib.sha256(data).hexdigest(),
    }
    return json.loads(json.dumps(meta)), arrays, data


def save(model: CRM, path: str | Path) -> Path:
    """Write ``<path>.json`` and ``<path>.npz``; returns the JSON path."""
    json_path, npz_path = model_paths(path)
    meta, _, data = file_parts(model, npz_path.stem)
    for target, text in ((npz_path, data), (json_path, json.dumps(meta, indent=2))):
        try:
            if isinstance(text, bytes):
                target.write_bytes(text)
            else:
                target.write_text(text)
        except OSError as exc:
            raise ModelError(f"{target}: cannot write the model ({exc.strerror or exc})") \
                from None
    return json_path


def saved_record(model: CRM) -> dict[str, Any]:
    """The two files of `save` as the record's ``saved`` table."""
    meta, arrays, _ = file_parts(model, "model")
    return {"files": {"model.json": {"json": meta},
                      "model.npz": {"npz": arrays,
                                    "dtypes": {k: str(v.dtype) for k, v in arrays.items()}}},
            "main": "model.json"}


def load(cls: type[CRM], path: str | Path) -> CRM:
    """Read a model written by `save`; a corrupt or tampered file is a ModelError."""
    json_path, npz_path = model_paths(path)
    try:
        meta = json.loads(json_path.read_text())
    except FileNotFoundError:
        raise ModelError(f"{json_path}: model file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"{json_path}: not a readable model file ({exc})") from None
    try:
        _check_meta(meta)
        npz_path = json_path.with_name(meta["arrays"])
        if not npz_path.is_file():
            raise ModelError(f"array file {npz_path.name} is missing")
        if hashlib.sha256(npz_path.read_bytes()).hexdigest() != meta["sha256"]:
            raise ModelError(f"array file {npz_path.name} does not match its checksum "
                             f"(modified or corrupt)")
        with np.load(npz_path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in ARRAYS
                      if name in data.files or name not in OPTIONAL_ARRAYS}
        return from_parts(cls, meta, arrays)
    except ModelError as exc:
        raise ModelError(f"{json_path}: {exc}") from None
    except (KeyError, TypeError, ValueError, OSError) as exc:
        raise ModelError(f"{json_path}: invalid model file ({type(exc).__name__}: "
                         f"{exc})") from None


def from_saved_record(cls: type[CRM], saved: dict[str, Any]
                      ) -> CRM:
    """The model of a record's ``saved`` table (its arrays as logged, numbers only)."""
    meta = saved["files"][saved["main"]]["json"]
    _check_meta(meta)
    content = saved["files"][meta["arrays"]]
    dtypes = {k: np.dtype(content["dtypes"][k]) for k in content["npz"]}
    if any(d.kind not in "biuf" for d in dtypes.values()):  # numbers only
        raise ModelError("the logged model has non-numeric arrays")
    arrays = {k: np.asarray(v, dtype=dtypes[k]) for k, v in content["npz"].items()}
    return from_parts(cls, meta, {name: arrays[name] for name in ARRAYS
                                  if name in arrays or name not in OPTIONAL_ARRAYS})


def from_parts(cls: type[CRM], meta: dict[str, Any],
               arrays: dict[str, np.ndarray]) -> CRM:
    """A fitted model from the JSON meta and the arrays, checked."""
    params = dict(meta["params"])
    if "sparsity" in params:  # model files written before the rename
        params["threshold"] = params.pop("sparsity")
    model = cls(**cls._params_from_record(params))
    model._check_params()
    for name, value in arrays.items():
        setattr(model, name, value)
    model.dt_ = float(meta["dt"])
    model.n_features_in_ = int(meta["n_features"])
    model.n_inputs_ = int(meta["n_inputs"])
    model.n_library_terms_ = int(meta["n_library_terms"])
    model.inertia_ = float(meta["inertia"])
    model.feature_names_ = [str(v) for v in meta["feature_names"]]
    model.input_names_ = [str(v) for v in meta["input_names"]]
    model.library_terms_ = [str(v) for v in meta["library_terms"]]
    validate(model)
    model._restore()
    return model


def validate(model: CRM) -> None:
    """Shapes, dtypes, finiteness and ranges of a loaded model's arrays."""
    n, m, K = model.n_features_in_, model.n_inputs_, model.n_clusters
    kept = model.kept_columns_.size
    expected = {"x_min_": (n,), "x_range_": (n,), "u_min_": (m,), "u_range_": (m,),
                "centroids_normalized_": (K, n), "centroids_": (K, n),
                "coefficients_": (kept, n * K), "exponents_": (kept, n * K + m),
                "feature_min_": (n,), "feature_max_": (n,)}
    for name, shape in expected.items():
        if name in OPTIONAL_ARRAYS and not hasattr(model, name):
            continue
        value = getattr(model, name)
        if value.shape != shape:
            raise ModelError(f"array {name} has shape {value.shape}, expected {shape}")
        kind = "iu" if name == "exponents_" else "f"
        if value.dtype.kind not in kind:
            raise ModelError(f"array {name} has dtype {value.dtype}")
        if kind == "f" and not np.all(np.isfinite(value)):
            raise ModelError(f"array {name} contains NaN or Inf")
    if np.any(model.exponents_ < 0) or np.any(model.x_range_ <= 0) \
            or np.any(model.u_range_ <= 0):
        raise ModelError("negative exponents or non-positive normalisation ranges")
    if hasattr(model, "feature_min_") != hasattr(model, "feature_max_") or (
            hasattr(model, "feature_min_") and np.any(model.feature_min_ > model.feature_max_)):
        raise ModelError("feature_min_ and feature_max_ are not a pair of ranges")
    labels = model.labels_
    if labels.ndim != 1 or labels.dtype.kind not in "iu" \
            or labels.size and (labels.min() < 0 or labels.max() >= K):
        raise ModelError("array labels_ is not a sequence of cluster numbers")
    if len(model.library_terms_) != kept:
        raise ModelError("library_terms does not match the number of kept columns")


def model_paths(path: str | Path) -> tuple[Path, Path]:
    """The JSON and the npz path of a model path (with or without either suffix)."""
    path = Path(path)
    if path.suffix in (".json", ".npz"):
        path = path.with_suffix("")
    return path.with_name(path.name + ".json"), path.with_name(path.name + ".npz")


def _check_meta(meta: Any) -> None:
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelError("not a cluster regression model file")
    if meta.get("version") != FORMAT_VERSION:
        raise ModelError(f"unsupported model file version {meta.get('version')!r}")
