"""Optional Dask distribution of population evaluations (large populations, clusters).

:class:`DaskProblem` wraps a :class:`~helilab.ident.hover.problem.HoverProblem`: the problem
(data included) is scattered to the workers once, and every ``cost``/``residuals`` call of
at least ``min_batch`` candidates is split into chunks evaluated on the workers; smaller
batches stay local (the per-task overhead would dominate). Results are identical to the
local evaluation (same kernel, same numbers).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from helilab.errors import ConfigurationError
from helilab.ident.hover.problem import HoverProblem


def _cost(problem: HoverProblem, thetas: np.ndarray) -> np.ndarray:
    return problem.cost(thetas)


def _residuals(problem: HoverProblem, thetas: np.ndarray) -> np.ndarray:
    return problem.residuals(thetas)


class DaskProblem:
    """A problem whose batched evaluations run on a Dask cluster.

    Parameters
    ----------
    problem : HoverProblem
        The local problem.
    client : dask.distributed.Client
        Connected client.
    chunks : int, optional
        Pieces per batch (default: the number of worker threads).
    min_batch : int
        Batches smaller than this are evaluated locally.
    """

    def __init__(self, problem: HoverProblem, client: Any, chunks: int | None = None,
                 min_batch: int = 64) -> None:
        if min_batch < 1:
            raise ConfigurationError(f"min_batch must be >= 1, got {min_batch}")
        self.problem = problem
        self.client = client
        threads = sum(client.nthreads().values())
        self.chunks = int(chunks or max(1, threads))
        self.min_batch = min_batch
        self._remote = client.scatter(problem, broadcast=True)
        self.names, self.lower, self.upper = problem.names, problem.lower, problem.upper
        self.sub = problem.sub

    def _map(self, fn, thetas: np.ndarray) -> np.ndarray:
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        if thetas.shape[0] < self.min_batch:
            return fn(self.problem, thetas)
        parts = np.array_split(thetas, min(self.chunks, thetas.shape[0]))
        futures = self.client.map(fn, [self._remote] * len(parts), parts, pure=False)
        return np.concatenate(self.client.gather(futures))

    def cost(self, thetas: np.ndarray) -> np.ndarray:
        """Cost (18) of each candidate, evaluated on the cluster."""
        return self._map(_cost, thetas)

    def residuals(self, thetas: np.ndarray) -> np.ndarray:
        """Weighted residuals of each candidate, evaluated on the cluster."""
        return self._map(_residuals, thetas)
