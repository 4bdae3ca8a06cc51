"""Parameter dispersion of a robustness campaign: nominal, lower, upper and random sets.

The plant parameters are dispersed; the controller keeps its nominal model, as on the real
rig. Given a relative spread ``S`` in [0, 1):

* ``nominal``: the nominal values (one run);
* ``lower`` / ``upper``: every dispersed parameter times ``(1 - S)`` / ``(1 + S)`` (one run
  each; for a negative parameter such as ``k_gamma_f`` "lower" means a smaller magnitude);
* ``random``: ``n`` runs, each parameter independently uniform in ``p (1 +- S)``.

Random draws are reproducible run by run: the campaign seed seeds a
:class:`numpy.random.Generator` that draws one 63-bit seed per random run (stored in the
``seed`` column), and the run's values come from ``default_rng(seed)``. So the values do not
depend on how the runs are later chunked or where they execute.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from helilab.errors import ParameterError, UnknownNameError
from helilab.params import ParamSet

SETS = ("nominal", "lower", "upper", "random")


@dataclass(frozen=True)
class Draw:
    """One run of a campaign: its index, set, seed (random runs) and dispersed values."""

    run: int
    set: str
    seed: int
    values: dict[str, float]


def check_spread(spread: float) -> float:
    """Validate a relative spread: finite, 0 <= S < 1."""
    try:
        s = float(spread)
    except (TypeError, ValueError):
        raise ParameterError(f"spread must be a number, got {spread!r}") from None
    if not (np.isfinite(s) and 0.0 <= s < 1.0):
        raise ParameterError(f"spread must lie in [0, 1), got {spread!r}")
    return s


def parse_sets(text: str | tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """Set names from ``"nominal,lower,upper,random"`` (order kept, duplicates removed)."""
    names = [s.strip() for s in text.split(",")] if isinstance(text, str) else list(text)
    names = [n for n in names if n]
    if not names:
        raise ParameterError("at least one parameter set is needed "
                             f"(choose from {', '.join(SETS)})")
    for n in names:
        if n not in SETS:
            raise UnknownNameError("parameter set", n, SETS)
    return tuple(dict.fromkeys(names))


def check_names(nominal: ParamSet, names: tuple[str, ...]) -> tuple[str, ...]:
    """Validate the dispersed parameter names against a parameter set."""
    known = nominal.names()
    for n in names:
        if n not in known:
            raise UnknownNameError(f"{type(nominal).__name__} parameter", n, known)
    if not names:
        raise ParameterError("at least one parameter must be dispersed")
    return tuple(names)


def make_draws(nominal: ParamSet, names: tuple[str, ...], *, spread: float, n: int,
               sets: tuple[str, ...], rng: np.random.Generator) -> list[Draw]:
    """The runs of a campaign, in order: the fixed sets first, then ``n`` random runs.

    Parameters
    ----------
    nominal : ParamSet
        Nominal plant parameters.
    names : tuple of str
        Parameters to disperse.
    spread : float
        Relative spread S, 0 <= S < 1.
    n : int
        Number of random runs (used when ``"random"`` is in ``sets``), >= 1.
    sets : tuple of str
        Sets to include (see :data:`SETS`).
    rng : numpy.random.Generator
        Source of the per-run seeds.
    """
    spread = check_spread(spread)
    names = check_names(nominal, names)
    if int(n) != n or n < 1:
        raise ParameterError(f"n must be a whole number >= 1, got {n!r}")
    base = np.array([getattr(nominal, k) for k in names])
    draws: list[Draw] = []
    factors = {"nominal": 1.0, "lower": 1.0 - spread, "upper": 1.0 + spread}
    for s in sets:
        if s != "random":
            draws.append(Draw(len(draws), s, -1, dict(zip(names, base * factors[s], strict=True))))
    if "random" in sets:
        seeds = rng.integers(0, 2**63 - 1, size=int(n), dtype=np.int64)
        for seed in seeds:
            u = np.random.default_rng(int(seed)).uniform(-1.0, 1.0, size=base.size)
            draws.append(Draw(len(draws), "random", int(seed),
                              dict(zip(names, base * (1.0 + spread * u), strict=True))))
    return draws
