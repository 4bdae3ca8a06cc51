"""Optimisers behind one interface: :func:`optimise` (problem, method, budget, rng)."""

from helilab.ident.hover.optim import ga as _ga  # noqa: F401  (registers cga, cga-random, tga)
from helilab.ident.hover.optim import local as _local  # noqa: F401  (registers pem, de)
from helilab.ident.hover.optim.base import OptimResult, methods, optimise, register

__all__ = ["OptimResult", "methods", "optimise", "register"]
