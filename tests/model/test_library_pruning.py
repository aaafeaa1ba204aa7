"""The factored library pruning keeps exactly the columns of the full pivoted QR."""

from __future__ import annotations

import numpy as np
import pytest

from crm_cosim.model import ClusterRegressionModel
from crm_cosim.model.library import evaluate, factored_prune, monomial_exponents, qr_prune


def _both(Z, source, scale, order, tol=1e-10):
    """Kept columns of the full QR of Θ(S) and of the factored pruning, S = scale·Z[:, source]."""
    S = Z[:, source] * scale
    exponents = monomial_exponents(S.shape[1], order)
    return qr_prune(evaluate(exponents, S), tol), factored_prune(Z, source, scale,
                                                                 exponents, tol)


def _fit_both(X, U, t, K):
    return [ClusterRegressionModel(n_clusters=K, qr_method=method).fit(X, U, t)
            for method in ("full", "auto")]


@pytest.mark.parametrize("K, n_samples", [(10, None), (20, 3001)])
def test_same_columns_and_coefficients_on_lorenz(lorenz, K, n_samples):
    X, U, t = (A[:n_samples] for A in (lorenz.X_train, lorenz.U_train, lorenz.t_train))
    full, factored = _fit_both(X, U, t, K)
    assert full.n_library_terms_ == factored.n_library_terms_ == (3 * K + 3) * (3 * K + 2) // 2
    assert full.kept_columns_.size == 15  # C(n + m + p, p): the rank of the pinv library
    np.testing.assert_array_equal(factored.kept_columns_, full.kept_columns_)
    scale = np.max(np.abs(full.coefficients_))
    assert np.max(np.abs(factored.coefficients_ - full.coefficients_)) <= 1e-10 * scale
    assert factored.library_terms_ == full.library_terms_


def test_the_reference_model_uses_the_factored_pruning(crm):
    assert crm.qr_method == "auto" and crm.kept_columns_.size == 15
    assert crm.library_terms_[:3] == ["1", "w_x[4]", "w_y[3]"]


def test_exactly_rank_deficient_library():
    """Six variables that are multiples of two: 28 quadratic columns of rank 6, with exact
    duplicates (equal scales), a zero variable and negative scales."""
    rng = np.random.default_rng(1)
    Z = rng.uniform(0.2, 1.0, size=(200, 2))
    source = np.array([0, 0, 1, 1, 0, 1])
    scale = np.array([0.7, -1.9, 2.5, 2.5, 0.0, 0.3])
    full, factored = _both(Z, source, scale, order=2)
    np.testing.assert_array_equal(factored, full)
    Theta = evaluate(monomial_exponents(6, 2), Z[:, source] * scale)
    assert np.linalg.matrix_rank(Theta) == 6 and np.linalg.matrix_rank(Theta[:, full]) == 6
    # of each family of multiples the largest is kept, of equal ones (s2 = s3, s2² = s2·s3
    # = s3²) the first: 1, s1, s2, s1², s1·s2, s2²
    np.testing.assert_array_equal(full, [0, 2, 3, 13, 14, 18])


def test_dependent_base_variables():
    """The base variables themselves are dependent (z3 = z1 + z2): rank 6 of 10."""
    rng = np.random.default_rng(2)
    Z = rng.normal(size=(300, 2))
    Z = np.column_stack([Z, Z[:, 0] + Z[:, 1]])
    full, factored = _both(Z, np.array([0, 1, 2, 2]), np.array([1.0, 0.5, 2.0, -3.0]), 2)
    assert full.size == 6
    np.testing.assert_array_equal(factored, full)


def test_tolerance_decides_a_small_pivot_in_both():
    """A variable 1e-6 as large as the others: its pivot ratio is about 1e-6."""
    rng = np.random.default_rng(3)
    Z = rng.normal(size=(100, 3))
    source, scale = np.array([0, 1, 2]), np.array([1.0, 1.0, 1e-6])
    for tol, kept in ((1e-8, 4), (1e-4, 3)):
        full, factored = _both(Z, source, scale, order=1, tol=tol)
        assert full.size == kept
        np.testing.assert_array_equal(factored, full)


def test_zero_library_and_zero_columns():
    Z = np.zeros((20, 2))
    exponents = monomial_exponents(2, 2, include_constant=False)
    assert factored_prune(Z, np.array([0, 1]), np.ones(2), exponents).size == 0
    assert qr_prune(evaluate(exponents, Z)).size == 0
    # zero scales: only the constant and the nonzero variable's two terms remain
    Z = np.random.default_rng(4).normal(size=(20, 2))
    full, factored = _both(Z, np.array([0, 1]), np.array([0.0, 1.5]), order=2)
    np.testing.assert_array_equal(full, [0, 2, 5])
    np.testing.assert_array_equal(factored, full)


def test_fewer_rows_than_columns():
    """8 samples, a 15-column base library: at most 8 pivots exist in both."""
    Z = np.random.default_rng(5).normal(size=(8, 4))
    full, factored = _both(Z, np.array([0, 1, 1, 2, 3]), np.array([1.0, 2.0, -1.0, 1.0, 3.0]),
                           order=2)
    assert full.size == 8
    np.testing.assert_array_equal(factored, full)


def test_forced_factored_pruning_of_a_shared_weight_decomposition(short_lorenz):
    """idw's library is rank-deficient with near ties: the factored pruning keeps as many
    columns, spanning the same space, though not always the same ones (hence 'auto')."""
    X, U, t = short_lorenz
    full, factored = [ClusterRegressionModel(n_clusters=6, decomposition="idw", n_init=2,
                                             qr_method=method).fit(X, U, t)
                      for method in ("full", "factored")]
    assert factored.kept_columns_.size == full.kept_columns_.size
    Theta = evaluate(monomial_exponents(3 * 6 + 1, 2), np.column_stack(
        [full.decompose(X), (U - full.u_min_) / full.u_range_]))
    union = np.union1d(full.kept_columns_, factored.kept_columns_)
    assert np.linalg.matrix_rank(Theta[:, union]) == full.kept_columns_.size
