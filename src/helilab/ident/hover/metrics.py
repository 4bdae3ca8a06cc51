"""Fit metrics: correlation coefficient (26), parameter sensitivity, parameter errors."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from helilab.ident.hover.problem import HoverProblem

#: A parameter counts as high-sensitivity when the cost stays sensitive to it after all
#: other parameters have re-adjusted: relative Cramer-Rao bound <= 10 % (the inverse of
#: the cost's curvature, Tischler's CR criterion). The plain normalised sensitivity (other
#: parameters held) is reported alongside.
HIGH_SENSITIVITY_CR = 0.10


def correlation(y: np.ndarray, y_hat: np.ndarray) -> np.ndarray:
    """Correlation coefficient (26) per column; NaN where a column is constant."""
    y = np.atleast_2d(np.asarray(y, dtype=float).T).T
    y_hat = np.atleast_2d(np.asarray(y_hat, dtype=float).T).T
    dy = y - y.mean(axis=0)
    dh = y_hat - y_hat.mean(axis=0)
    den = np.sqrt((dy ** 2).sum(axis=0) * (dh ** 2).sum(axis=0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, (dy * dh).sum(axis=0) / np.where(den > 0, den, 1.0), np.nan)


@dataclass(frozen=True)
class Sensitivity:
    """Local sensitivity of the cost at one parameter vector.

    Attributes
    ----------
    names : tuple of str
        Parameter names.
    normalised : ndarray
        ``s_i = |theta_i| ||d r / d theta_i|| / ||sqrt(W) y||``: RMS change of the weighted
        simulated outputs per 100 % change of the parameter, relative to the weighted
        output RMS [-].
    cramer_rao : ndarray
        Relative Cramer-Rao standard deviation ``sigma_i / |theta_i|`` from
        ``s^2 (J' J)^-1``, with ``s^2`` the residual variance [-] (white-noise assumption,
        so optimistic for filtered data).
    high : ndarray of bool
        ``cramer_rao <= HIGH_SENSITIVITY_CR``.
    """

    names: tuple[str, ...]
    normalised: np.ndarray
    cramer_rao: np.ndarray
    high: np.ndarray

    def as_dict(self) -> dict[str, dict[str, float | bool]]:
        """``{name: {"sensitivity", "cramer_rao", "high"}}``."""
        return {n: {"sensitivity": float(s), "cramer_rao": float(c), "high": bool(h)}
                for n, s, c, h in zip(self.names, self.normalised, self.cramer_rao, self.high,
                                      strict=True)}


def sensitivity(problem: HoverProblem, theta: np.ndarray, rel_step: float = 1e-4
                ) -> Sensitivity:
    """Finite-difference sensitivity of the weighted residuals at ``theta``."""
    theta = np.asarray(theta, dtype=float)
    h = rel_step * np.where(theta != 0, np.abs(theta), 1.0)
    X = np.vstack([theta, theta + np.diag(h)])
    R = problem.residuals(X)
    J = (R[1:] - R[0]) / h[:, None]                 # (N, R)
    scale = np.sqrt(np.sum(problem.weights * problem.y[:problem.n_samples] ** 2))
    s = np.abs(theta) * np.linalg.norm(J, axis=1) / scale
    dof = max(R.shape[1] - theta.size, 1)
    var = float(R[0] @ R[0]) / dof
    info = J @ J.T
    cov = var * np.linalg.pinv(info)
    with np.errstate(divide="ignore", invalid="ignore"):
        cr = np.sqrt(np.clip(np.diag(cov), 0.0, None)) / np.abs(theta)
    return Sensitivity(problem.names, s, cr, cr <= HIGH_SENSITIVITY_CR)


def relative_errors(estimate: dict[str, float], truth: dict[str, float]) -> dict[str, float]:
    """``(estimate - truth) / |truth|`` for the names both share."""
    return {n: (estimate[n] - truth[n]) / abs(truth[n]) for n in estimate
            if n in truth and truth[n] != 0}
