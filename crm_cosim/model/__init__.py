"""The cluster regression model, its analysis and the baselines (pure numpy/scipy/sklearn)."""

from crm_cosim.model.analysis import ClusterAnalysis, analyze_clusters, transition_matrix
from crm_cosim.model.base import ClusterModel, is_cluster_model
from crm_cosim.model.baselines import CROM, DMDc, SINDYc
from crm_cosim.model.crm import ClusterRegressionModel
from crm_cosim.model.dynamics import (
    CompiledDynamics,
    ControlModel,
    PolynomialDynamics,
    simulate,
)
from crm_cosim.model.selection import ClusterSelection, cluster_selection, pick_n_clusters

__all__ = [
    "CROM",
    "ClusterModel",
    "is_cluster_model",
    "ClusterAnalysis",
    "ClusterRegressionModel",
    "ClusterSelection",
    "CompiledDynamics",
    "ControlModel",
    "DMDc",
    "PolynomialDynamics",
    "SINDYc",
    "analyze_clusters",
    "cluster_selection",
    "pick_n_clusters",
    "simulate",
    "transition_matrix",
]
