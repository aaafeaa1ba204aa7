"""Closed-loop metrics computed from a run's arrays (pure numpy).

* `kaiser_cost` — Kaiser et al. (2018)'s closed-loop cost ``J = Σ_t (x_t−x_ref)ᵀQ(x_t−x_ref) + R_Δu
  (u_t−u_{t−1})² + R_u u_t²``;
* `time_to_reach` / `time_to_stay` — first entry into, and final entry into (reach *and stay*), a
  ball around the target (a point or a reference per sample); `time_to_cluster` — first sample in
  the target cluster;
* `input_effort` — ``Σ u²`` (optionally × dt);
* `lobe_switches` — sign changes of one feature with a hysteresis band, and `community_switches` —
  changes of the community of the assigned cluster;
* `residence_times` — fraction of time per cluster and mean visit duration;
  `residence_after_entry` — the fraction in one cluster from its first entry on;
* `dominant_frequency` — the spectral peak of one feature (frequency shift).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crm_cosim.model import analysis


def _as_2d(X: np.ndarray) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    return X[:, None] if X.ndim == 1 else X


def kaiser_cost(X: np.ndarray, U: np.ndarray, x_ref: np.ndarray, Q: np.ndarray | float = 1.0,
                R_u: float | np.ndarray = 1e-3, R_du: float | np.ndarray = 1e-3,
                u_before: np.ndarray | float = 0.0) -> float:
    """Kaiser's J over samples ``X`` (T, n) and inputs ``U`` (T,) or (T, m).

    ``x_ref`` is a point (n,) or a trajectory (T, n); ``u_before`` is the input before the
    first sample (for the first Δu).  Sum over samples (not a time integral), as Kaiser.
    """
    X, U = _as_2d(X), _as_2d(U)
    E = X - np.asarray(x_ref, dtype=float)
    Q = np.asarray(Q, dtype=float)
    Q = Q * np.eye(X.shape[1]) if Q.ndim == 0 else (np.diag(Q) if Q.ndim == 1 else Q)
    R_u = np.asarray(R_u, dtype=float)
    R_u = R_u * np.eye(U.shape[1]) if R_u.ndim == 0 else R_u
    R_du = np.asarray(R_du, dtype=float)
    R_du = R_du * np.eye(U.shape[1]) if R_du.ndim == 0 else R_du
    previous = np.vstack([np.broadcast_to(np.asarray(u_before, float), (1, U.shape[1])), U[:-1]])
    dU = U - previous
    return float(np.einsum("ti,ij,tj->", E, Q, E) + np.einsum("ti,ij,tj->", U, R_u, U)
                 + np.einsum("ti,ij,tj->", dU, R_du, dU))


def distance_to(X: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Euclidean distance of each sample of ``X`` (T, n) to ``target`` (n,) or (T, n)."""
    return np.linalg.norm(_as_2d(X) - np.asarray(target, dtype=float), axis=1)


def _inside(X: np.ndarray, target: np.ndarray, radius: float,
            active: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Samples within ``radius`` of the target, and the samples that count (``active``)."""
    inside = distance_to(X, target) <= radius
    counted = np.ones(inside.shape, dtype=bool) if active is None \
        else np.asarray(active, dtype=bool)
    return inside & counted, counted


def time_to_reach(t: np.ndarray, X: np.ndarray, target: np.ndarray, radius: float,
                  active: np.ndarray | None = None) -> float:
    """Time from ``t[0]`` to the first sample within ``radius`` of ``target`` (``inf`` if
    never).  ``target`` is a point (n,) or a reference per sample (T, n); ``active`` (T,)
    limits the samples that count (e.g. those with a reference)."""
    inside, _ = _inside(X, target, radius, active)
    if not inside.any():
        return float("inf")
    return float(t[int(np.argmax(inside))] - t[0])


def time_to_stay(t: np.ndarray, X: np.ndarray, target: np.ndarray, radius: float,
                 active: np.ndarray | None = None) -> float:
    """Time from ``t[0]`` after which every sample stays within ``radius`` (``inf`` if the
    last sample is outside).  ``target`` and ``active`` as for `time_to_reach`: only
    active samples count, and the last one decides."""
    inside, counted = _inside(X, target, radius, active)
    if not counted.any():
        return float("inf")
    counted_at = np.flatnonzero(counted)
    if not inside[counted_at[-1]]:
        return float("inf")
    outside = np.flatnonzero(counted & ~inside)
    first = int(counted_at[0]) if outside.size == 0 else int(outside[-1]) + 1
    return float(t[first] - t[0])


def time_to_cluster(t: np.ndarray, assigned: np.ndarray, target_cluster: np.ndarray) -> float:
    """Time of the first controller sample at which the plant is in its target cluster
    (``inf`` if never).  ``t`` (S,) are the sample times from the phase's start,
    ``assigned`` (S,) the cluster the plant was in, ``target_cluster`` (S,) the target
    recorded with each sample.  A record names the target after it advanced (a hopping
    target moves on when reached), so a switch of target cluster to another one counts as
    reaching the one before it."""
    target_cluster = np.asarray(target_cluster, dtype=float)
    assigned = np.asarray(assigned, dtype=float)
    previous = np.concatenate([target_cluster[:1], target_cluster[:-1]])
    reached = np.flatnonzero((assigned == target_cluster) | (assigned == previous)
                             & (previous != target_cluster))
    return float(t[reached[0]]) if reached.size else float("inf")


def input_effort(U: np.ndarray, dt: float | None = None) -> float:
    """``Σ u²`` over samples (and inputs); times ``dt`` if given (a time integral)."""
    effort = float(np.sum(np.square(np.asarray(U, dtype=float))))
    return effort * dt if dt is not None else effort


def dominant_frequency(values: np.ndarray, dt: float, oversample: int = 16) -> float:
    """Frequency in Hz of the largest peak of the amplitude spectrum of a scalar signal
    (mean removed, Hann window, zero-padded ``oversample`` times to place the peak finer
    than ``1/T``); 0 for a constant signal.  Used to compare the oscillation of a
    controlled and an unforced run (the paper's "frequency shift" of lobe control)."""
    values = np.asarray(values, dtype=float).ravel()
    if values.size < 2 or not dt > 0:
        raise ValueError("dominant_frequency needs at least two samples and dt > 0")
    centred = (values - values.mean()) * np.hanning(values.size)
    if not np.any(centred):
        return 0.0
    n = int(oversample) * values.size
    spectrum = np.abs(np.fft.rfft(centred, n))
    spectrum[0] = 0.0
    return float(np.fft.rfftfreq(n, dt)[int(np.argmax(spectrum))])


def lobe_sides(values: np.ndarray, hysteresis: float = 0.0) -> np.ndarray:
    """Lobe side (−1/+1) of each sample of a scalar signal with a hysteresis band.

    The side changes only when the value crosses beyond ``±hysteresis``; samples before the
    first decisive one take its side (0 if the signal never leaves the band).
    """
    values = np.asarray(values, dtype=float).ravel()
    sides = np.zeros(values.size, dtype=int)
    side = 0
    for i, v in enumerate(values):
        if v > hysteresis:
            side = 1
        elif v < -hysteresis:
            side = -1
        sides[i] = side
    decisive = np.flatnonzero(sides)
    if decisive.size:
        sides[: decisive[0]] = sides[decisive[0]]
    return sides


def lobe_switches(X: np.ndarray, feature: int = 0, hysteresis: float = 2.0) -> int:
    """Number of lobe switches: sign changes of feature ``feature`` (x for Lorenz) that
    cross the band ``±hysteresis`` (so jitter around 0 is not counted)."""
    sides = lobe_sides(_as_2d(X)[:, feature], hysteresis)
    return int(np.count_nonzero(np.diff(sides) != 0))


def community_switches(labels: np.ndarray, communities: list[list[int]]) -> int:
    """Number of changes of community along a cluster-label sequence."""
    lookup = {int(c): i for i, group in enumerate(communities) for c in group}
    sequence = np.array([lookup.get(int(label), -1) for label in np.asarray(labels).ravel()])
    return int(np.count_nonzero(np.diff(sequence) != 0))


@dataclass(frozen=True)
class ResidenceTimes:
    """Per-cluster occupancy of a label sequence.

    Attributes:
        fraction: (K,) fraction of samples in each cluster (paper's residence time t_R).
        mean_visit: (K,) mean duration of one visit in seconds (0 for unvisited clusters).
        visits: (K,) number of visits.
    """

    fraction: np.ndarray
    mean_visit: np.ndarray
    visits: np.ndarray


def residence_times(labels: np.ndarray, n_clusters: int, dt: float) -> ResidenceTimes:
    """Residence statistics of a label sequence sampled every ``dt`` seconds (the model's
    cluster-analysis functions, gathered for a run).

    Compare a controlled run with an unforced run by calling it on both label sequences.
    """
    labels = np.asarray(labels, dtype=int).ravel()
    if labels.size == 0:
        zeros = np.zeros(n_clusters)
        return ResidenceTimes(zeros, zeros.copy(), np.zeros(n_clusters, dtype=int))
    return ResidenceTimes(analysis.residence_times(labels, n_clusters),
                          analysis.mean_visit_durations(labels, n_clusters, dt),
                          analysis.visit_counts(labels, n_clusters))


def residence_after_entry(labels: np.ndarray, cluster: int) -> float:
    """Fraction of the samples from the first one assigned to ``cluster`` on that are
    assigned to it (0 when it is never entered): the residence in a target cluster once
    reached, the paper's measure of cluster control.

    Args:
        labels: (T,) the cluster of each sample.
        cluster: the target cluster.

    Returns:
        The fraction, in [0, 1].
    """
    inside = np.asarray(labels, dtype=int) == int(cluster)
    if not inside.any():
        return 0.0
    return float(inside[int(np.argmax(inside)):].mean())
