"""Real-coded chaos-genetic algorithm (CGA, seed 001 Section 3) and the plain GA (TGA).

CGA, one generation (steps 2-7 of the paper):

2. evaluate the population (fitness (20));
3. ``choo(., 2)`` on every individual over the whole box;
4. rank by the step-2 fitness, take the top 2 % and run ``choo(., k_max)`` on each in its
   sub-box ``|theta - theta_fc| < 0.2 |theta_fc|`` (22) intersected with the box;
5. deterministic sampling into the mating pool;
6. random pairing, arithmetic crossover (24) with probability ``p_c``;
7. uniform mutation with probability ``p_m``.

TGA is the same loop without steps 3-4. The chaotic map can be replaced by plain uniform
draws from the generator (``chaos="random"``, the PRNG ablation).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from helilab.errors import ConfigurationError
from helilab.ident.hover.budget import Budget
from helilab.ident.hover.optim.base import Problem, box_centre, register

#: Logistic-map points that are fixed or absorbing for mu = 4 (seed notes 001).
_TRAPS = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
_TRAP_TOL = 1e-6


def logistic(c: np.ndarray) -> np.ndarray:
    """Logistic map (12)/(14) with mu = 4."""
    return 4.0 * c * (1.0 - c)


def guard(c: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Move chaotic variables off the fixed/absorbing points 0, 1/4, 1/2, 3/4, 1.

    A variable within ``1e-6`` of one of them (a parameter at a box edge maps to 0 or 1,
    and 0 is absorbing) is redrawn uniformly in (0.01, 0.99).
    """
    c = np.clip(c, 0.0, 1.0)
    bad = np.min(np.abs(c[..., None] - _TRAPS), axis=-1) < _TRAP_TOL
    if bad.any():
        c = c.copy()
        c[bad] = rng.uniform(0.01, 0.99, int(bad.sum()))
    return c


def choo(budget: Budget, x0: np.ndarray, f0: np.ndarray, k_max: int, lo: np.ndarray,
         hi: np.ndarray, rng: np.random.Generator, *, delta: float, chaos: str
         ) -> tuple[np.ndarray, np.ndarray]:
    """Chaotic optimisation operator (17), vectorised over a batch of start points.

    Parameters
    ----------
    budget : Budget
        Counts the ``k_max`` evaluations per start point.
    x0 : ndarray, shape (n, N)
        Start points (already evaluated: ``f0``).
    f0 : ndarray, shape (n,)
        Their costs (18).
    k_max : int
        Chaotic iterations; ``x^1`` is the perturbed start, ``x^2..x^k_max`` chaotic.
    lo, hi : ndarray, shape (n, N) or (N,)
        The (sub-)space ``S_r`` of each start point.
    delta : float
        Perturbation size of step 1: ``x^1 = (1 + delta (0.5 - rand)) x^0``.
    chaos : {"logistic", "random"}
        Logistic map, or uniform draws from ``rng`` (ablation).

    Returns
    -------
    x_opt, f_opt : best point of each sequence ``x^0..x^k_max`` and its cost.
    """
    lo, hi = np.broadcast_to(lo, x0.shape), np.broadcast_to(hi, x0.shape)
    width = hi - lo
    best_x, best_f = x0.copy(), f0.copy()
    x = x0 * (1.0 + delta * (0.5 - rng.random(x0.shape)))
    x = np.clip(x, lo + 1e-9 * width, hi - 1e-9 * width)  # stay inside S_r
    c = guard((x - lo) / width, rng)
    for k in range(1, k_max + 1):
        if k > 1:
            c = guard(logistic(c) if chaos == "logistic" else rng.random(c.shape), rng)
            x = lo + c * width
        f = budget.cost(x)
        better = f < best_f
        best_x[better], best_f[better] = x[better], f[better]
    return best_x, best_f


def deterministic_sampling(fitness: np.ndarray) -> np.ndarray:
    """Indices of the mating pool: ``floor(n F_i / sum F)`` copies, rest by largest remainders."""
    n = fitness.size
    F = np.where(np.isfinite(fitness) & (fitness > 0), fitness, 0.0)
    if F.sum() <= 0:
        return np.arange(n)
    expected = n * F / F.sum()
    counts = np.floor(expected).astype(int)
    rest = n - counts.sum()
    if rest > 0:
        counts[np.argsort(-(expected - counts), kind="stable")[:rest]] += 1
    return np.repeat(np.arange(n), counts)


def crossover(pool: np.ndarray, p_c: float, rng: np.random.Generator) -> np.ndarray:
    """Random pairing and arithmetic crossover (24) with one alpha per pair."""
    pop = pool[rng.permutation(pool.shape[0])].copy()
    half = pop.shape[0] // 2
    a, b = pop[:half].copy(), pop[half:2 * half].copy()
    do = rng.random(half) < p_c
    alpha = rng.random(half)[:, None]
    pop[:half] = np.where(do[:, None], alpha * a + (1 - alpha) * b, a)
    pop[half:2 * half] = np.where(do[:, None], alpha * b + (1 - alpha) * a, b)
    return pop


def mutate(pop: np.ndarray, p_m: float, lo: np.ndarray, hi: np.ndarray,
           rng: np.random.Generator) -> np.ndarray:
    """Uniform mutation: with probability ``p_m`` an individual gets one gene redrawn in [a, b]."""
    pop = pop.copy()
    hit = np.flatnonzero(rng.random(pop.shape[0]) < p_m)
    genes = rng.integers(0, pop.shape[1], hit.size)
    pop[hit, genes] = lo[genes] + rng.random(hit.size) * (hi[genes] - lo[genes])
    return pop


def generation_cost(n_p: int, k_max: int, chaotic: bool) -> int:
    """Evaluations per generation: ``n_p`` (+ ``2 n_p + n_sel k_max`` for the CGA)."""
    return n_p + (2 * n_p + n_selected(n_p) * k_max if chaotic else 0)


def n_selected(n_p: int) -> int:
    """Top 2 % of the population (at least one individual)."""
    return max(1, int(round(0.02 * n_p)))


def plan(budget: int, chaotic: bool, n_p: int | None, k_max: int | None,
         generations: int | None, min_generations: int) -> tuple[int, int, int]:
    """Fit ``(n_p, k_max, G_t)`` into the budget.

    Unset sizes start at the paper's ``n_p = k_max = 500`` and shrink together (same
    factor, at least 10) until ``min_generations`` generations fit; ``G_t`` is then as
    many generations as the budget holds.
    """
    fixed_np, fixed_k = n_p, k_max
    for s in np.geomspace(1.0, 0.02, 60):
        n = fixed_np or max(10, int(round(500 * s)))
        k = fixed_k or max(10, int(round(500 * s)))
        if budget // generation_cost(n, k, chaotic) >= min_generations or s == 0.02:
            break
    g = budget // generation_cost(n, k, chaotic)
    if generations is not None:
        g = min(g, generations)
    if g < 1:
        raise ConfigurationError(f"budget {budget} is smaller than one generation "
                                 f"({generation_cost(n, k, chaotic)} evaluations with n_p={n}"
                                 f"{f', k_max={k}' if chaotic else ''})")
    return n, k, int(g)


def run_ga(budget: Budget, problem: Problem, rng: np.random.Generator, *,
           chaotic: bool = True, chaos: str = "logistic", n_p: int | None = None,
           k_max: int | None = None, generations: int | None = None,
           min_generations: int = 20, p_c: float = 0.9, p_m: float = 0.1,
           delta: float = 0.1, k_max_full: int = 2) -> dict[str, Any]:
    """CGA (``chaotic=True``) or TGA; returns the settings used.

    Parameters
    ----------
    n_p, k_max, generations : int, optional
        Population size, chaotic local-search iterations, generations G_t (default: sized to
        the budget by :func:`plan`).
    min_generations : int
        Generations the automatic sizing aims for.
    p_c, p_m : float
        Crossover and mutation probabilities (0.9, 0.1 in the paper).
    delta : float
        Perturbation size of choo step 1 (the paper leaves it open).
    k_max_full : int
        Chaotic iterations of step 3 (2 in the paper).
    chaos : {"logistic", "random"}
        Chaotic map or plain generator (ablation).
    """
    if chaos not in ("logistic", "random"):
        raise ConfigurationError(f"chaos must be 'logistic' or 'random', got {chaos!r}")
    n_p, k_max, g_t = plan(budget.left, chaotic, n_p, k_max, generations, min_generations)
    lo, hi = problem.lower, problem.upper
    pop = lo + rng.random((n_p, lo.size)) * (hi - lo)          # step 1
    pop[0] = box_centre(problem)
    for gen in range(g_t):
        f = budget.cost(pop)                                     # step 2
        if chaotic:
            pop, f = _chaotic_steps(budget, pop, f, lo, hi, rng, k_max, k_max_full, delta,
                                    chaos)
        if gen == g_t - 1:
            break
        pool = pop[deterministic_sampling(1.0 / (f + 1e-5))]    # step 5, fitness (20)
        pop = mutate(crossover(pool, p_c, rng), p_m, lo, hi, rng)  # steps 6, 7
    return {"n_p": n_p, "k_max": k_max if chaotic else None, "generations": g_t, "p_c": p_c,
            "p_m": p_m, "delta": delta if chaotic else None, "chaos": chaos if chaotic else None}


def _chaotic_steps(budget: Budget, pop: np.ndarray, f: np.ndarray, lo: np.ndarray,
                   hi: np.ndarray, rng: np.random.Generator, k_max: int, k_full: int,
                   delta: float, chaos: str) -> tuple[np.ndarray, np.ndarray]:
    fc, f_fc = choo(budget, pop, f, k_full, lo, hi, rng, delta=delta, chaos=chaos)  # step 3
    sel = np.argsort(f, kind="stable")[:n_selected(pop.shape[0])]                  # step 4
    centre = fc[sel]
    half = np.maximum(0.2 * np.abs(centre), 1e-6 * (hi - lo))
    sub_lo, sub_hi = np.maximum(lo, centre - half), np.minimum(hi, centre + half)
    opt, f_opt = choo(budget, centre, f_fc[sel], k_max, sub_lo, sub_hi, rng, delta=delta,
                      chaos=chaos)
    fc[sel], f_fc[sel] = opt, f_opt
    return fc, f_fc


register("cga", run_ga, chaotic=True, chaos="logistic")
register("cga-random", run_ga, chaotic=True, chaos="random")
register("tga", run_ga, chaotic=False, exclude=("chaos", "k_max", "delta", "k_max_full"))
