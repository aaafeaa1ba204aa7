"""Cluster analysis (paper Appendix B, D3–D4): transitions, residence, centrality, communities.

Definitions used here (the paper leaves some of them open):

* **Transition matrix** ``P[i, j]``: probability that the trajectory, when it *leaves*
  cluster ``j``, enters cluster ``i`` (cluster-to-cluster transitions of the label sequence;
  staying in a cluster is not a transition, so the diagonal is 0).  Columns sum to 1; a
  cluster that is never left (or never visited) gets ``P[j, j] = 1``.  This is the matrix
  the paper plots and reads ("from cluster 2 the trajectory always goes to 3").  With
  ``include_self=True`` the per-sample Markov matrix of the CROM is returned instead.
* **Residence time** ``t_R``: fraction of samples spent in each cluster (sums to 1).
* **Betweenness centrality**: networkx, on the directed transition graph with edge length
  ``1/P[i, j]`` (likely transitions are short).
* **Flippers and communities**: plain modularity maximisation on the Lorenz transition graph
  does *not* single out the two flippers (its optimum attaches a lobe cluster to them; see
  the README).  So the bridges are found first and the lobes after: clusters are taken in
  order of decreasing betweenness, and a cluster is a *flipper* while its successors (other
  than flippers already found) lie in at least two different communities of the remaining
  clusters (Louvain, seeded, on the symmetrised transition-count graph ``N + Nᵀ``); the first
  cluster that does not bridge stops the search.  The communities are then the flippers
  (one community) plus the Louvain communities of the other clusters.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import networkx as nx
import numpy as np

from crm_cosim.errors import ModelError


@dataclass(frozen=True)
class ClusterAnalysis:
    """Result of [`analyze_clusters`][crm_cosim.model.analysis.analyze_clusters]; plain lists, so
    ``to_dict()`` is JSON-ready.

    ``transition_matrix[i][j]`` is the probability of going from cluster j to cluster i.
    """

    n_clusters: int
    transition_matrix: list[list[float]]
    transition_counts: list[list[int]]
    residence_time: list[float]
    mean_visit_duration: list[float]
    betweenness: list[float]
    communities: list[list[int]]
    flippers: list[int]
    modularity: float
    louvain_communities: list[list[int]]

    def to_dict(self) -> dict:
        """A JSON-serialisable dict."""
        return asdict(self)

    def community_of(self, cluster: int) -> int:
        """Index into `communities` of the community holding ``cluster``."""
        for index, members in enumerate(self.communities):
            if cluster in members:
                return index
        raise ModelError(f"cluster {cluster} is not in any community")


def _labels(labels: np.ndarray, n_clusters: int | None) -> tuple[np.ndarray, int]:
    labels = np.asarray(labels)
    if labels.ndim != 1 or labels.size == 0:
        raise ModelError(f"labels must be a non-empty 1-D sequence, got shape {labels.shape}")
    if not np.issubdtype(labels.dtype, np.integer):
        if not np.all(np.isfinite(labels)) or np.any(labels != np.round(labels)):
            raise ModelError("labels must be integer cluster numbers")
        labels = labels.astype(int)
    if labels.min() < 0:
        raise ModelError("labels must be >= 0")
    K = int(labels.max()) + 1 if n_clusters is None else int(n_clusters)
    if labels.max() >= K:
        raise ModelError(f"label {int(labels.max())} is out of range for {K} clusters")
    return labels, K


def transition_counts(labels: np.ndarray, n_clusters: int | None = None,
                      include_self: bool = False) -> np.ndarray:
    """``N[i, j]``: number of steps from cluster j to cluster i in the label sequence."""
    labels, K = _labels(labels, n_clusters)
    counts = np.zeros((K, K), dtype=int)
    source, target = labels[:-1], labels[1:]
    if not include_self:
        moved = source != target
        source, target = source[moved], target[moved]
    np.add.at(counts, (target, source), 1)
    return counts


def transition_matrix(labels: np.ndarray, n_clusters: int | None = None,
                      include_self: bool = False) -> np.ndarray:
    """``P[i, j]`` from cluster j to cluster i; columns sum to 1 (see the module notes)."""
    counts = transition_counts(labels, n_clusters, include_self).astype(float)
    totals = counts.sum(axis=0)
    P = np.divide(counts, totals, out=np.zeros_like(counts), where=totals > 0)
    stuck = totals == 0
    P[stuck, stuck] = 1.0
    return P


def residence_times(labels: np.ndarray, n_clusters: int | None = None) -> np.ndarray:
    """Fraction of the samples spent in each cluster (sums to 1)."""
    labels, K = _labels(labels, n_clusters)
    return np.bincount(labels, minlength=K) / labels.size


def visit_counts(labels: np.ndarray, n_clusters: int | None = None) -> np.ndarray:
    """Number of uninterrupted stays (visits) in each cluster."""
    labels, K = _labels(labels, n_clusters)
    starts = np.concatenate([[True], labels[1:] != labels[:-1]])
    return np.bincount(labels[starts], minlength=K)


def mean_visit_durations(labels: np.ndarray, n_clusters: int | None = None,
                         dt: float = 1.0) -> np.ndarray:
    """Mean length of an uninterrupted stay in each cluster (in units of ``dt``; 0 if never
    visited)."""
    labels, K = _labels(labels, n_clusters)
    visits = visit_counts(labels, K)
    samples = np.bincount(labels, minlength=K)
    return np.divide(samples, visits, out=np.zeros(K), where=visits > 0) * dt


def transition_graph(P: np.ndarray) -> nx.DiGraph:
    """Directed graph j → i for ``P[i, j] > 0`` (no self loops), attributes ``probability``
    and ``length = 1/P``."""
    K = P.shape[0]
    graph = nx.DiGraph()
    graph.add_nodes_from(range(K))
    for j in range(K):
        for i in range(K):
            if i != j and P[i, j] > 0:
                graph.add_edge(j, i, probability=float(P[i, j]), length=1.0 / float(P[i, j]))
    return graph


def flux_graph(counts: np.ndarray) -> nx.Graph:
    """Undirected graph with weight ``N[i, j] + N[j, i]`` (symmetrised transition counts)."""
    K = counts.shape[0]
    flux = counts + counts.T
    graph = nx.Graph()
    graph.add_nodes_from(range(K))
    for i in range(K):
        for j in range(i + 1, K):
            if flux[i, j] > 0:
                graph.add_edge(i, j, weight=float(flux[i, j]))
    return graph


def betweenness(P: np.ndarray) -> np.ndarray:
    """Normalised betweenness centrality of each cluster on the transition graph."""
    values = nx.betweenness_centrality(transition_graph(P), weight="length", normalized=True)
    return np.array([values[k] for k in range(P.shape[0])])


def louvain(graph: nx.Graph, seed: int = 0) -> list[list[int]]:
    """Louvain communities (networkx, seeded) as sorted lists, ordered by smallest member."""
    if graph.number_of_nodes() == 0:
        return []
    parts = nx.community.louvain_communities(graph, weight="weight", seed=seed)
    return sorted((sorted(int(k) for k in part) for part in parts), key=lambda c: c[0])


def find_flippers(P: np.ndarray, counts: np.ndarray, centrality: np.ndarray,
                  seed: int = 0) -> list[int]:
    """Clusters bridging communities, in order of decreasing betweenness (module notes)."""
    graph = flux_graph(counts)
    order = sorted(range(P.shape[0]), key=lambda k: (-centrality[k], k))
    flippers: list[int] = []
    for candidate in order:
        removed = set(flippers) | {candidate}
        rest = graph.subgraph([k for k in graph.nodes if k not in removed])
        community = {k: c for c, members in enumerate(louvain(rest, seed)) for k in members}
        successors = [i for i in np.nonzero(P[:, candidate])[0]
                      if i != candidate and i not in removed]
        if len({community[i] for i in successors}) < 2:
            break
        flippers.append(int(candidate))
    return sorted(flippers)


def analyze_clusters(labels: np.ndarray, n_clusters: int | None = None, seed: int = 0,
                     dt: float = 1.0) -> ClusterAnalysis:
    """Transition matrix, residence times, betweenness, flippers and communities."""
    labels, K = _labels(labels, n_clusters)
    counts = transition_counts(labels, K)
    P = transition_matrix(labels, K)
    centrality = betweenness(P)
    graph = flux_graph(counts)
    flippers = find_flippers(P, counts, centrality, seed)
    others = graph.subgraph([k for k in range(K) if k not in flippers])
    communities = louvain(others, seed)
    if flippers:
        communities = sorted([flippers] + communities, key=lambda c: c[0])
    modularity = float(nx.community.modularity(graph, communities, weight="weight")) \
        if graph.number_of_edges() else 0.0
    return ClusterAnalysis(
        n_clusters=K,
        transition_matrix=P.tolist(),
        transition_counts=counts.tolist(),
        residence_time=residence_times(labels, K).tolist(),
        mean_visit_duration=mean_visit_durations(labels, K, dt).tolist(),
        betweenness=centrality.tolist(),
        communities=communities,
        flippers=flippers,
        modularity=modularity,
        louvain_communities=louvain(graph, seed),
    )
