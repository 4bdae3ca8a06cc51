"""Evaluation-counting wrapper: a hard cap on objective evaluations, with history.

Every optimiser sees the problem only through :class:`Budget`, so every evaluation
(population members, chaotic local searches, finite-difference Jacobian columns) is
counted the same way. A request that would exceed the cap is refused with
:class:`BudgetExhausted` before anything is evaluated.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

from helilab.errors import ConfigurationError


class BudgetExhausted(Exception):  # noqa: N818 (control flow, not an error for users)
    """Raised inside an optimiser when its evaluation budget is spent."""


class Budget:
    """Counts objective evaluations of a batched cost; keeps best-so-far and history.

    Parameters
    ----------
    cost : callable
        ``cost(thetas (n, N)) -> (n,)``.
    limit : int
        Hard cap on evaluations.
    residuals : callable, optional
        ``residuals(thetas (n, N)) -> (n, R)`` with ``sum r^2 = cost``; counted the same.
    """

    def __init__(self, cost: Callable[[np.ndarray], np.ndarray], limit: int,
                 residuals: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        if int(limit) < 1:
            raise ConfigurationError(f"budget must be >= 1 evaluation, got {limit}")
        self._cost = cost
        self._residuals = residuals
        self.limit = int(limit)
        self.used = 0
        self.history: list[np.ndarray] = []   # cost of every evaluation, in order
        self.best_x: np.ndarray | None = None
        self.best_cost = np.inf
        self.t_start = time.perf_counter()

        self._cap: int | None = None

    @property
    def left(self) -> int:
        """Evaluations still allowed (within the current :meth:`cap`, if any)."""
        left = self.limit - self.used
        return left if self._cap is None else min(left, self._cap - self.used)

    @contextmanager
    def cap(self, n: int) -> Iterator[None]:
        """Allow at most ``n`` further evaluations inside the block (one local search)."""
        old = self._cap
        self._cap = self.used + max(0, int(n))
        try:
            yield
        finally:
            self._cap = old

    def _take(self, n: int) -> None:
        if n > self.left:
            raise BudgetExhausted(f"{n} evaluations requested, {self.left} left")
        self.used += n

    def _record(self, thetas: np.ndarray, costs: np.ndarray) -> None:
        self.history.append(np.asarray(costs, dtype=float).copy())
        i = int(np.argmin(costs))
        if costs[i] < self.best_cost:
            self.best_cost = float(costs[i])
            self.best_x = np.array(thetas[i], dtype=float)

    def cost(self, thetas: np.ndarray) -> np.ndarray:
        """Evaluate the cost of ``(n, N)`` candidates (counts ``n``)."""
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        self._take(thetas.shape[0])
        costs = self._cost(thetas)
        self._record(thetas, costs)
        return costs

    def residuals(self, thetas: np.ndarray) -> np.ndarray:
        """Residual vectors of ``(n, N)`` candidates (counts ``n``)."""
        if self._residuals is None:
            raise ConfigurationError("this problem has no residual form")
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        self._take(thetas.shape[0])
        res = self._residuals(thetas)
        self._record(thetas, np.einsum("ij,ij->i", res, res))
        return res

    def costs(self) -> np.ndarray:
        """Cost of every evaluation so far, in order; shape (used,)."""
        return np.concatenate(self.history) if self.history else np.zeros(0)

    def best_curve(self) -> np.ndarray:
        """Best cost after each evaluation; shape (used,)."""
        c = self.costs()
        return np.minimum.accumulate(c) if c.size else c

    def elapsed(self) -> float:
        """Wall time since the wrapper was made [s]."""
        return time.perf_counter() - self.t_start
