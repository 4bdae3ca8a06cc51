"""Optimisers behind one interface, the budget wrapper and the CGA operators."""

import numpy as np
import pytest

from helilab.errors import ConfigurationError, UnknownNameError
from helilab.ident.hover import optim
from helilab.ident.hover.budget import Budget, BudgetExhausted
from helilab.ident.hover.optim import ga


class Quadratic:
    """Separable least-squares test problem with a known minimum (and residual form)."""

    def __init__(self, dim=6):
        self.names = tuple(f"p{i}" for i in range(dim))
        self.lower = -np.linspace(1.0, 2.0, dim)
        self.upper = np.linspace(2.0, 3.0, dim)
        self.opt = 0.3 * self.upper
        self.scale = np.linspace(0.5, 2.0, dim)
        self.calls = 0

    def residuals(self, X):
        self.calls += np.atleast_2d(X).shape[0]
        return (np.atleast_2d(X) - self.opt) / self.scale

    def cost(self, X):
        r = self.residuals(X)
        return np.sum(r * r, axis=1)


class Rosenbrock(Quadratic):
    """Curved valley, minimum at (1, 1): residuals (10 (y - x^2), 1 - x)."""

    def __init__(self):
        self.names = ("x", "y")
        self.lower = np.array([-2.0, -1.0])
        self.upper = np.array([2.0, 3.0])
        self.calls = 0

    def residuals(self, X):
        X = np.atleast_2d(X)
        self.calls += X.shape[0]
        return np.column_stack([10 * (X[:, 1] - X[:, 0] ** 2), 1 - X[:, 0]])


def test_budget_is_a_hard_cap_and_keeps_history():
    prob = Quadratic()
    bud = Budget(prob.cost, 10, prob.residuals)
    bud.cost(np.zeros((4, 6)))
    bud.residuals(np.ones((3, 6)))
    with pytest.raises(BudgetExhausted):
        bud.cost(np.zeros((4, 6)))      # would make 11: refused before evaluating
    assert bud.used == 7 and prob.calls == 7 and bud.left == 3
    assert bud.costs().size == 7 and np.all(np.diff(bud.best_curve()) <= 0)
    with bud.cap(2):
        assert bud.left == 2
        with pytest.raises(BudgetExhausted):
            bud.cost(np.zeros((3, 6)))
    assert bud.left == 3
    with pytest.raises(ConfigurationError):
        Budget(prob.cost, 0)


@pytest.mark.parametrize("method", ["cga", "cga-random", "tga", "pem", "de"])
def test_every_method_fits_the_budget_is_deterministic_and_finds_the_minimum(method):
    budget = 3000
    res = optim.optimise(Quadratic(), method, budget, np.random.default_rng(7))
    again = optim.optimise(Quadratic(), method, budget, np.random.default_rng(7))
    assert res.evaluations <= budget and res.costs.size == res.evaluations
    np.testing.assert_array_equal(res.x, again.x)
    prob = Quadratic()
    assert res.cost == pytest.approx(prob.cost(res.x)[0])
    assert res.cost == pytest.approx(np.min(res.costs))
    tol = 1e-8 if method == "pem" else 0.05
    np.testing.assert_allclose(res.x, prob.opt, atol=tol * 10)
    assert res.wall_time_s > 0 and res.settings


def test_the_wrapper_counts_what_the_problem_really_evaluates():
    for method in ("cga", "tga", "pem", "de"):
        prob = Quadratic()
        res = optim.optimise(prob, method, 2500, np.random.default_rng(1))
        assert prob.calls == res.evaluations <= 2500, method


def test_pem_counts_its_finite_difference_jacobian_and_solves_rosenbrock():
    prob = Rosenbrock()
    res = optim.optimise(prob, "pem", 400, np.random.default_rng(0), max_starts=1)
    np.testing.assert_allclose(res.x, [1.0, 1.0], atol=1e-6)
    # every Jacobian costs N = 2 evaluations on top of each residual call
    assert prob.calls == res.evaluations and res.evaluations >= 3


def test_seeds_change_stochastic_methods():
    a = optim.optimise(Quadratic(), "tga", 600, np.random.default_rng(1))
    b = optim.optimise(Quadratic(), "tga", 600, np.random.default_rng(2))
    assert not np.array_equal(a.x, b.x)


def test_options_are_checked():
    with pytest.raises(UnknownNameError, match="did you mean 'cga'"):
        optim.optimise(Quadratic(), "cgaa", 100, np.random.default_rng(0))
    with pytest.raises(ConfigurationError, match="no option"):
        optim.optimise(Quadratic(), "tga", 100, np.random.default_rng(0), k_max=5)
    with pytest.raises(ConfigurationError, match="no option"):
        optim.optimise(Quadratic(), "pem", 100, np.random.default_rng(0), popsize=5)
    with pytest.raises(ConfigurationError, match="smaller than one generation"):
        optim.optimise(Quadratic(), "cga", 100, np.random.default_rng(0), n_p=500)
    with pytest.raises(ConfigurationError, match="Generator"):
        optim.optimise(Quadratic(), "cga", 100, 0)
    assert set(optim.methods()) == {"cga", "cga-random", "tga", "pem", "de"}


def test_cga_plan_matches_the_paper_at_large_budgets():
    # n_p = k_max = 500: n_p + 2 n_p + (2 % of n_p) * 500 = 6500 evaluations per generation
    assert ga.generation_cost(500, 500, chaotic=True) == 6500
    assert ga.generation_cost(500, 500, chaotic=False) == 500
    assert ga.plan(20 * 6500, True, None, None, None, 20) == (500, 500, 20)
    n_p, k_max, g = ga.plan(20000, True, None, None, None, 20)
    assert g == 20 and g * ga.generation_cost(n_p, k_max, True) <= 20000 and n_p < 500
    assert ga.plan(20000, False, None, None, None, 20) == (500, 500, 40)


def test_logistic_map_and_its_guard():
    assert ga.logistic(np.array([0.2]))[0] == pytest.approx(0.64)
    rng = np.random.default_rng(0)
    c = ga.guard(np.array([0.0, 0.25, 0.5, 0.75, 1.0, 0.3]), rng)
    assert np.all((c > 0.0) & (c < 1.0)) and c[-1] == 0.3
    assert np.all(np.min(np.abs(c[:5, None] - [0, 0.25, 0.5, 0.75, 1]), axis=1) > 1e-3)


def test_choo_searches_inside_its_subspace_and_never_worsens():
    prob = Quadratic(3)
    bud = Budget(prob.cost, 10_000)
    x0 = np.tile(prob.opt + 0.5, (4, 1))
    f0 = prob.cost(x0)
    lo, hi = x0 - 0.2 * np.abs(x0), x0 + 0.2 * np.abs(x0)
    x, f = ga.choo(bud, x0, f0, 50, lo, hi, np.random.default_rng(0), delta=0.1,
                   chaos="logistic")
    assert bud.used == 4 * 50
    assert np.all(f <= f0) and np.all(x >= lo) and np.all(x <= hi)
    np.testing.assert_allclose(prob.cost(x), f)


def test_deterministic_sampling_copies_by_expected_count():
    # expected copies n F / sum F = [2.4, 1.2, 0.4]: floors [2, 1, 0], remainders fill one
    idx = ga.deterministic_sampling(np.array([6.0, 3.0, 1.0]))
    assert sorted(idx.tolist()) == [0, 0, 1]
    idx = ga.deterministic_sampling(np.array([1.0, 1.0, 1.0, 5.0]))
    assert idx.size == 4 and (idx == 3).sum() == 2


def test_crossover_is_arithmetic_and_mutation_stays_in_the_box():
    rng = np.random.default_rng(0)
    pool = rng.random((10, 4))
    children = ga.crossover(pool, 1.0, rng)
    # each pair's children sum to the parents' sum, and lie between them
    np.testing.assert_allclose(np.sort(children.sum(axis=0)), np.sort(pool.sum(axis=0)))
    lo, hi = np.zeros(4), np.ones(4)
    mutated = ga.mutate(pool, 1.0, lo, hi, rng)
    assert np.all(mutated >= lo) and np.all(mutated <= hi)
    assert np.sum(mutated != pool) == 10  # one gene per individual at p_m = 1
    same = ga.crossover(pool, 0.0, rng)
    assert sorted(map(tuple, same)) == sorted(map(tuple, pool))
