"""PEM (multi-start trust-region least squares) and differential evolution (scipy).

PEM minimises the same weighted multi-step prediction errors as the cost (18): the
segment simulations started from the measured state are the model's k-step-ahead
predictions (k up to the segment length) with no noise model. ``scipy.optimize.least_squares``
("trf", bounds) takes a Jacobian by forward differences that *we* compute, as one batched
evaluation of ``N`` perturbed candidates counted by the budget (scipy's own ``nfev`` would
leave those calls out). The first start is the box centre, the others uniform in the box;
each start gets an equal share of what is left.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.optimize

from helilab.errors import ConfigurationError
from helilab.ident.hover.budget import Budget, BudgetExhausted
from helilab.ident.hover.optim.base import Problem, box_centre, register


class _FD:
    """Residuals and a batched forward-difference Jacobian through the budget."""

    def __init__(self, budget: Budget, lo: np.ndarray, hi: np.ndarray, rel_step: float):
        self.budget, self.lo, self.hi, self.rel_step = budget, lo, hi, rel_step
        self._x: np.ndarray | None = None
        self._r: np.ndarray | None = None

    def fun(self, x: np.ndarray) -> np.ndarray:
        r = self.budget.residuals(x[None])[0]
        self._x, self._r = x.copy(), r
        return r

    def jac(self, x: np.ndarray) -> np.ndarray:
        if self._x is None or not np.array_equal(x, self._x):
            self.fun(x)
        h = self.rel_step * np.maximum(np.abs(x), 1e-2 * (self.hi - self.lo))
        h = np.where(x + h > self.hi, -h, h)   # stay inside the box
        X = x[None, :] + np.diag(h)
        R = self.budget.residuals(X)
        return ((R - self._r[None, :]) / h[:, None]).T


def run_pem(budget: Budget, problem: Problem, rng: np.random.Generator, *,
            max_starts: int | None = None, evals_per_start: int | None = None,
            ftol: float = 1e-10, xtol: float = 1e-10, rel_step: float = 1e-6
            ) -> dict[str, Any]:
    """Multi-start bounded least squares on the residuals; returns the settings used.

    Starts follow one another until the budget is spent (or ``max_starts`` is reached).

    Parameters
    ----------
    max_starts : int, optional
        Cap on the number of starts (default: as many as the budget holds).
    evals_per_start : int, optional
        Cap per start; default ``100 (N + 1)`` (a hundred Jacobians), or the whole budget
        when that is less than two such starts.
    ftol, xtol : float
        ``least_squares`` tolerances (a converged start leaves its budget to the next).
    rel_step : float
        Relative finite-difference step [-].
    """
    if max_starts is not None and max_starts < 1:
        raise ConfigurationError(f"PEM needs max_starts >= 1, got {max_starts}")
    lo, hi = problem.lower, problem.upper
    n = lo.size
    per = evals_per_start or 100 * (n + 1)
    if budget.left < 2 * per and evals_per_start is None:
        per = budget.left
    fd = _FD(budget, lo, hi, rel_step)
    done = 0
    while budget.left >= n + 2 and (max_starts is None or done < max_starts):
        x0 = box_centre(problem) if done == 0 else lo + rng.random(n) * (hi - lo)
        with budget.cap(per):
            try:
                scipy.optimize.least_squares(fd.fun, x0, jac=fd.jac, bounds=(lo, hi),
                                             method="trf", x_scale=hi - lo, ftol=ftol,
                                             xtol=xtol, gtol=1e-12, max_nfev=10 ** 9)
            except BudgetExhausted:
                pass
        done += 1
    return {"starts": done, "evals_per_start": per, "rel_step": rel_step, "ftol": ftol,
            "xtol": xtol}


def run_de(budget: Budget, problem: Problem, rng: np.random.Generator, *,
           popsize: int | None = None, mutation: tuple[float, float] = (0.5, 1.0),
           recombination: float = 0.7, strategy: str = "best1bin",
           min_generations: int = 20) -> dict[str, Any]:
    """scipy differential evolution, vectorised, without polishing; returns settings used.

    Parameters
    ----------
    popsize : int, optional
        scipy's population multiplier (population ``popsize * N``); default 15, reduced
        until ``min_generations`` generations fit the budget.
    mutation, recombination, strategy
        scipy's settings.
    min_generations : int
        Generations the automatic sizing aims for.
    """
    lo, hi = problem.lower, problem.upper
    n = lo.size
    if popsize is None:
        popsize = int(np.clip(budget.left // (min_generations * n), 1, 15))
    n_pop = popsize * n
    if budget.left < 2 * n_pop:
        raise ConfigurationError(f"budget {budget.left} is smaller than two DE generations of "
                                 f"{n_pop}")
    maxiter = budget.left // n_pop - 1

    def func(x: np.ndarray) -> np.ndarray:   # scipy passes (N, S) when vectorised
        return budget.cost(np.asarray(x).T)

    try:
        scipy.optimize.differential_evolution(
            func, list(zip(lo, hi, strict=True)), strategy=strategy, maxiter=maxiter,
            popsize=popsize, tol=0.0, atol=0.0, mutation=mutation,
            recombination=recombination, rng=rng, polish=False, init="latinhypercube",
            updating="deferred", vectorized=True, x0=box_centre(problem))
    except BudgetExhausted:
        pass
    return {"popsize": popsize, "population": n_pop, "generations": maxiter + 1,
            "mutation": list(mutation), "recombination": recombination, "strategy": strategy}


register("pem", run_pem)
register("de", run_de)
