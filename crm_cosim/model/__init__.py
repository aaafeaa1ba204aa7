"""The cluster regression model, its analysis and the baselines (pure numpy/scipy/sklearn).

The models ([`ClusterRegressionModel`][crm_cosim.model.ClusterRegressionModel], `SINDYc`, `DMDc`,
`CROM`) are scikit-learn estimators built from strategy objects: a
[`Decomposition`][crm_cosim.model.decomposition.Decomposition], an
[`Optimizer`][crm_cosim.model.regression.Optimizer] and a
[`Differentiation`][crm_cosim.model.differentiation.Differentiation], each with its own parameters.
"""

from crm_cosim.model.analysis import ClusterAnalysis, analyze_clusters, transition_matrix
from crm_cosim.model.base import ClusterModel, IdentifiedModel, is_cluster_model
from crm_cosim.model.baselines import CROM, DMDc, SINDYc
from crm_cosim.model.crm import ClusterRegressionModel
from crm_cosim.model.decomposition import (
    Decomposition,
    InverseDistance,
    NearestCentroids,
    PseudoInverse,
    SharedWeights,
    SparseCoding,
)
from crm_cosim.model.differentiation import Differentiation, FiniteDifference
from crm_cosim.model.dynamics import (
    CompiledDynamics,
    ControlModel,
    PolynomialDynamics,
    simulate,
)
from crm_cosim.model.regression import (
    STLSQ,
    Lasso,
    LeastSquares,
    Optimizer,
    TruncatedLeastSquares,
)
from crm_cosim.model.selection import ClusterSelection, cluster_selection, pick_n_clusters
from crm_cosim.model.strategy import Strategy

__all__ = [
    "CROM",
    "STLSQ",
    "ClusterAnalysis",
    "ClusterModel",
    "ClusterRegressionModel",
    "ClusterSelection",
    "CompiledDynamics",
    "ControlModel",
    "DMDc",
    "Decomposition",
    "Differentiation",
    "FiniteDifference",
    "IdentifiedModel",
    "InverseDistance",
    "Lasso",
    "LeastSquares",
    "NearestCentroids",
    "Optimizer",
    "PolynomialDynamics",
    "PseudoInverse",
    "SINDYc",
    "SharedWeights",
    "SparseCoding",
    "Strategy",
    "TruncatedLeastSquares",
    "analyze_clusters",
    "cluster_selection",
    "is_cluster_model",
    "pick_n_clusters",
    "simulate",
    "transition_matrix",
]
