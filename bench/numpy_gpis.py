"""A careful plain numpy/scipy GPIS with the squared-exponential kernel: the same math as the C++
core (values and gradient observations, mean, gradient, variance), as the benchmarks' baseline."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla


class NumpyGPIS:
    def __init__(self, length_scale: float, variance: float = 1.0, bias: float = 1.0) -> None:
        self.l2 = length_scale**2
        self.s2 = variance
        self.bias = bias

    def _radial(self, r2: np.ndarray):
        k = self.s2 * np.exp(-0.5 * r2 / self.l2)
        return k, -k / self.l2, k / self.l2**2

    def fit(self, X, N, value_noise, gradient_noise):
        n, d = X.shape
        D = X[:, None, :] - X[None, :, :]
        k, g1, g2 = self._radial(np.einsum("ijd,ijd->ij", D, D))
        K = np.empty((n, 1 + d, n, 1 + d))
        K[:, 0, :, 0] = k
        K[:, 0, :, 1:] = -g1[..., None] * D
        K[:, 1:, :, 0] = np.transpose(g1[..., None] * D, (0, 2, 1))
        Dt = np.transpose(D, (0, 2, 1))  # [i, a, j]
        K[:, 1:, :, 1:] = -(
            g1[:, None, :, None] * np.eye(d)[None, :, None, :]
            + g2[:, None, :, None] * Dt[:, :, :, None] * D[:, None, :, :]
        )
        K = K.reshape(n * (1 + d), n * (1 + d))
        K[np.diag_indices_from(K)] += np.tile(np.r_[value_noise, np.full(d, gradient_noise)], n)
        y = np.concatenate([np.full((n, 1), -self.bias), N], axis=1).ravel()
        self.L = sla.cholesky(K, lower=True, overwrite_a=True, check_finite=False)
        alpha = sla.cho_solve((self.L, True), y, check_finite=False).reshape(n, 1 + d)
        self.X, self.av, self.ag = X, alpha[:, 0], alpha[:, 1:]
        return self

    def mean_gradient(self, Q, block: int = 2048):
        m = np.empty(len(Q))
        g = np.empty_like(Q)
        for s in range(0, len(Q), block):
            q = Q[s : s + block]
            D = q[:, None, :] - self.X[None, :, :]
            k, g1, g2 = self._radial(np.einsum("ijd,ijd->ij", D, D))
            sdot = np.einsum("ijd,jd->ij", D, self.ag)
            m[s : s + block] = self.bias + k @ self.av - np.einsum("ij,ij->i", g1, sdot)
            u = g1 * self.av - g2 * sdot
            g[s : s + block] = np.einsum("ij,ijd->id", u, D) - g1 @ self.ag
        return m, g

    def variance(self, Q, block: int = 1024):
        n, d = self.X.shape
        v = np.empty(len(Q))
        for s in range(0, len(Q), block):
            q = Q[s : s + block]
            D = q[:, None, :] - self.X[None, :, :]
            k, g1, _ = self._radial(np.einsum("ijd,ijd->ij", D, D))
            Ks = np.concatenate([k[..., None], -g1[..., None] * D], axis=2).reshape(len(q), -1)
            W = sla.solve_triangular(self.L, Ks.T, lower=True, check_finite=False)
            v[s : s + block] = self.s2 - np.einsum("ij,ij->j", W, W)
        return np.clip(v, 0.0, self.s2)
