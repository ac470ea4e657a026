"""Curvature certificates of ρ by cvxpy's DCP analysis.

DCP is *sufficient, not necessary*: a certified-concave ρ is concave, but an uncertified one may
still be concave (``sqrt(x1*x2)`` is concave and not DCP; write ``geo_mean(x1, x2)``). The
report says so.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ExprError
from ..expr import RhoExpr

CAVEAT = (
    "DCP analysis is sufficient, not necessary: 'unknown' means cvxpy could not certify "
    "the curvature, not that ρ is non-concave"
)


@dataclass(frozen=True)
class Certificate:
    """``curvature`` is one of 'affine', 'concave', 'convex', 'constant', 'unknown'."""

    curvature: str
    dcp: bool
    reason: str = ""

    @property
    def concave(self) -> bool:
        return self.curvature in ("affine", "concave", "constant")

    def describe(self) -> str:
        extra = f" ({self.reason})" if self.reason else ""
        return f"{self.curvature}{extra}; {CAVEAT}"


def certify(rho: RhoExpr) -> Certificate:
    """Certify the curvature of ρ over its D inputs.

    Example:
        >>> certify(RhoExpr("log(a) + sqrt(b)", ["a", "b"])).curvature
        'concave'
        >>> certify(RhoExpr("log(a) - log(b)", ["a", "b"])).curvature
        'unknown'
    """
    import cvxpy as cp

    x = cp.Variable(rho.dim)
    try:
        expr = rho.cvxpy(x)
    except ExprError as err:
        return Certificate("unknown", False, err.message)
    except (ValueError, TypeError, ArithmeticError) as err:  # cvxpy's own limits
        return Certificate("unknown", False, f"cvxpy cannot represent ρ: {err}")
    if not isinstance(expr, cp.Expression):
        return Certificate("constant", True)
    if expr.is_constant():
        return Certificate("constant", True)
    if expr.is_affine():
        return Certificate("affine", True)
    if expr.is_concave():
        return Certificate("concave", True)
    if expr.is_convex():
        return Certificate("convex", True)
    return Certificate("unknown", False, "not DCP")
