"""The contact-subspace transform against closed-form Gaussian moments of a kinked function."""
import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints, unscented_transform
from scipy.stats import norm

from sealab_ros.core.contact_transform import ContactSubspaceTransform, moment_matched_normals
from sealab_ros.core.errors import InputError


def test_moment_matched_normals_have_zero_mean_and_identity_covariance():
    z = moment_matched_normals(256, 14, seed=3)
    assert z.shape == (256, 14)
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(z.T @ z / len(z), np.eye(14), atol=1e-12)
    for bad in (100, 16):           # not a power of two; too few for 14 dimensions
        with pytest.raises(InputError, match='n_points'):
            moment_matched_normals(bad, 14)


def random_gaussian(n, seed):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    return rng.standard_normal(n), A @ A.T / n + 0.1 * np.eye(n)


def test_moments_of_a_linear_map_plus_a_kink_in_the_subspace():
    """g(x) = (A x, max(0, t'x)): the linear part's moments are exact, the kink's within the
    quadrature's error of its closed form: E max(0, s) = mu Phi(mu/sig) + sig phi(mu/sig),
    Cov(s, max(0, s)) = sig^2 Phi(mu/sig) (Stein), Cov(x, f) = P t Cov(s, f) / sig^2. The
    unscented transform of the same g, in 30 dimensions, has the variance 28 % off."""
    n = 30
    mu, P = random_gaussian(n, seed=1)
    rng = np.random.default_rng(2)
    t = rng.standard_normal(n)
    t *= 1.0 / np.sqrt(t @ P @ t)            # s ~ N(t'mu, 1)
    A = rng.standard_normal((3, n))
    mu = mu - t * (t @ mu - 0.3) / (t @ t)   # the kink at 0.3 sigma from the mean

    def g(X):
        return np.column_stack([X @ A.T, np.maximum(0.0, X @ t)])

    m_s, sig = t @ mu, 1.0
    kink_mean = m_s * norm.cdf(m_s / sig) + sig * norm.pdf(m_s / sig)
    kink_var = ((m_s ** 2 + sig ** 2) * norm.cdf(m_s / sig) + m_s * sig * norm.pdf(m_s / sig)
                - kink_mean ** 2)
    cov_s_f = sig ** 2 * norm.cdf(m_s / sig)

    tr = ContactSubspaceTransform(t[None, :], n_points=512)
    X = tr.points(mu, P)
    assert X.shape == (512 + 2 * n + 1, n)
    mean, cov, cross = tr.moments(X, g(X))
    np.testing.assert_allclose(mean[:3], A @ mu, atol=1e-10)
    np.testing.assert_allclose(cov[:3, :3], A @ P @ A.T, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(cross[:, :3], P @ A.T, rtol=1e-9, atol=1e-10)
    assert mean[3] == pytest.approx(kink_mean, rel=5e-3)
    assert cov[3, 3] == pytest.approx(kink_var, rel=2e-2)
    np.testing.assert_allclose(cross[:, 3], P @ t * cov_s_f, rtol=1e-2, atol=1e-3)
    np.testing.assert_allclose(cov[:3, 3], A @ P @ t * cov_s_f, rtol=1e-2, atol=1e-3)
    wet = tr.quadrature_weights @ (X @ t > 0.0)
    assert wet == pytest.approx(norm.cdf(m_s / sig), abs=2e-3)

    points = MerweScaledSigmaPoints(n, alpha=1.0, beta=2.0, kappa=0.0)
    ut_mean, ut_cov = unscented_transform(g(points.sigma_points(mu, P)), points.Wm, points.Wc)
    print(f'\nE max(0, s): closed form {kink_mean:.4f}, contact transform {mean[3]:.4f}, '
          f'unscented {ut_mean[3]:.4f}; var {kink_var:.4f} / {cov[3, 3]:.4f} / '
          f'{ut_cov[3, 3]:.4f}')
    assert abs(ut_cov[3, 3] - kink_var) > 20.0 * abs(cov[3, 3] - kink_var)


def test_a_transform_needs_a_subspace():
    with pytest.raises(InputError, match='T'):
        ContactSubspaceTransform(np.zeros((0, 4)))


def test_a_rotated_quadrature_keeps_the_linear_moments_and_changes_every_call():
    mu, P = random_gaussian(12, seed=4)
    T = np.random.default_rng(5).standard_normal((3, 12))
    tr = ContactSubspaceTransform(T, n_points=64, rotate=True, seed=7)
    X1, X2 = tr.points(mu, P), tr.points(mu, P)
    assert not np.allclose(X1[:64], X2[:64])
    np.testing.assert_allclose(X1[64:], X2[64:])          # the remainder's points do not turn
    for X in (X1, X2):
        mean, cov, cross = tr.moments(X, X @ T.T)
        np.testing.assert_allclose(mean, T @ mu, atol=1e-10)
        np.testing.assert_allclose(cov, T @ P @ T.T, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(cross, P @ T.T, rtol=1e-9, atol=1e-10)
    again = ContactSubspaceTransform(T, n_points=64, rotate=True, seed=7)
    np.testing.assert_allclose(again.points(mu, P), X1)   # the same sequence from the seed
