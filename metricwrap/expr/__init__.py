"""The metric expression language: one safe language for ν components and the aggregator ρ.

Parsed with a whitelist over Python's ``ast`` (never ``eval``), compiled to numpy, torch and
cvxpy. See ``docs/authoring-specs.md`` for the reference of every function and reducer.
"""

from .compile import MissingFieldError, NuExpr, RhoExpr, StepExpr
from .functions import FIELDS, FUNCTIONS, REDUCERS
from .parser import Scope, parse

__all__ = [
    "FIELDS",
    "FUNCTIONS",
    "REDUCERS",
    "MissingFieldError",
    "NuExpr",
    "RhoExpr",
    "Scope",
    "StepExpr",
    "parse",
]
