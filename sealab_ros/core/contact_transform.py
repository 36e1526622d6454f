"""Gaussian moments of a function that is nonlinear only through a few linear combinations.

The UKF of a craft whose skids leave the water (``state_ukf``) carries its state x ~ N(mu, P)
through the core model, whose nonlinear forces read x only through ``s = T x``: each lift-off
contact's clearance and its rate, each end-stopped suspension's stroke and its rate (14 of 59
dimensions on sealab_three_wing). The unscented transform samples that kink with 2n points at
sqrt(n) sigma along the Cholesky columns of P, so each contact sees only the columns' share of
its immersion: on sealab_cruise at 5 kn its wet fraction read 0.80 and 0.68 for the skids
against the truth's 0.73 and 0.63, and 0.1-0.3 % for keels that never touched.

This transform splits x into its conditional mean given s and an independent remainder
(Morelande and Ristic 2006, reduced sigma points for partially linear models)::

    x = mu + K (s - mu_s) + d,   K = P T' S^-1,   S = T P T',   d ~ N(0, P - K S K')

* s by quadrature: ``n_points`` moment-matched normal draws (scrambled Sobol, antithetic,
  whitened so that their sample mean is 0 and their sample covariance I exactly), turned by
  a fresh random rotation at every call (``rotate``), carried to x by ``mu + K (s - mu_s)``;
* d by central differences (Norgaard, Poulsen and Ravn 2000, step ``h`` in sigmas) along the
  columns c_j of ``(I - K T) L`` (P = L L'), which leave s where it is: ``mu +- h c_j``.

With g's values at the quadrature points G_i, at mu +- h c_j G_j+-, and at mu G_0::

    E[g]      = mean_i G_i + sum_j (G_j+ + G_j- - 2 G_0) / (2 h^2)
    Cov[g]    = cov_i G_i + sum_j D_j D_j',         D_j = (G_j+ - G_j-) / (2 h)
    Cov[x, g] = cov_i (x_i, G_i) + sum_j c_j D_j'

exact for a g linear in x plus any function of s, up to the quadrature (one force
evaluation); the plant's ETD2RK step reads the force once more after the step, where the
remainder enters s to first order.
"""
import numpy as np
from scipy.stats import norm, qmc

from sealab_ros.core.errors import InputError

_SOURCE = 'ContactSubspaceTransform'


def moment_matched_normals(n_points, dim, seed=0):
    """(n_points, dim) standard normal points with sample mean 0 and sample covariance I
    exactly: scrambled Sobol (n_points / 2, a power of two) through the normal quantile, and
    their mirror images, whitened by their own sample covariance."""
    if n_points < 2 * (dim + 1) or n_points & (n_points - 1):
        raise InputError(_SOURCE, 'n_points', n_points,
                         f'must be a power of two of at least {2 * (dim + 1)} '
                         f'(twice the {dim} dimensions, plus two)')
    half = qmc.Sobol(dim, scramble=True, seed=seed).random(n_points // 2)
    z = norm.ppf(np.clip(half, 1e-12, 1.0 - 1e-12))
    z = np.vstack([z, -z])
    L = np.linalg.cholesky(z.T @ z / len(z))
    return np.linalg.solve(L, z.T).T


class ContactSubspaceTransform:
    """Points and moments for x ~ N(mu, P) with the nonlinearity in ``s = T x`` (module doc).

    ``T`` (m, n). ``points(mu, P)`` gives the (n_points + 2 n + 1, n) points in the order
    quadrature, +h c_j, -h c_j, mu; ``moments(X, G)`` the mean and covariance of the values
    G (one row per point) and their cross-covariance with x; ``quadrature_weights`` a
    probability over the points (the share of them in which a contact is wet).
    """

    def __init__(self, T, n_points=256, h=1.0, seed=0, rotate=True):
        self.T = np.asarray(T, float)
        if self.T.ndim != 2 or not len(self.T):
            raise InputError(_SOURCE, 'T', np.shape(T), 'must be (m, n) with m >= 1')
        self.m, self.n = self.T.shape
        self.n_points = int(n_points)
        self.h = float(h)
        self.z = moment_matched_normals(self.n_points, self.m, seed)
        # A fresh random rotation of the set at every call keeps its moments exact and turns
        # the quadrature's error from a bias that repeats every step into noise.
        self._rng = np.random.default_rng(seed) if rotate else None
        #: (n_total,) a probability over the points: the quadrature's alone (the share of them
        #: in which a contact is wet).
        self.quadrature_weights = np.zeros(self.n_total)
        self.quadrature_weights[:self.n_points] = 1.0 / self.n_points

    def _quadrature_set(self):
        if self._rng is None:
            return self.z
        Q, R = np.linalg.qr(self._rng.standard_normal((self.m, self.m)))
        return self.z @ (Q * np.sign(np.diag(R)))      # Haar-distributed (Mezzadri 2007)

    @property
    def n_total(self):
        return self.n_points + 2 * self.n + 1

    def points(self, mu, P):
        mu = np.asarray(mu, float)
        P = 0.5 * (P + P.T)
        PT = P @ self.T.T
        S = self.T @ PT
        Ls = np.linalg.cholesky(S)
        # mu + K (s - mu_s) with s - mu_s = Ls z:  K Ls = P T' Ls^-T.
        quadrature = mu + self._quadrature_set() @ np.linalg.solve(Ls, PT.T)
        L = np.linalg.cholesky(P)
        C = self.h * (L - np.linalg.solve(S, PT.T).T @ (self.T @ L))
        return np.vstack([quadrature, mu + C.T, mu - C.T, mu[None, :]])

    def moments(self, X, G):
        """(mean, covariance, cross-covariance with x) of the values G at points X."""
        N, n, h = self.n_points, self.n, self.h
        Gq, Gp, Gm, G0 = G[:N], G[N:N + n], G[N + n:N + 2 * n], G[-1]
        mean_q = Gq.mean(axis=0)
        mean = mean_q + (Gp + Gm - 2.0 * G0).sum(axis=0) / (2.0 * h * h)
        dq = Gq - mean_q
        D = (Gp - Gm) / (2.0 * h)
        cov = dq.T @ dq / N + D.T @ D
        C = (X[N:N + n] - X[N + n:N + 2 * n]) / (2.0 * h)
        cross = (X[:N] - X[-1]).T @ dq / N + C.T @ D
        return mean, cov, cross
