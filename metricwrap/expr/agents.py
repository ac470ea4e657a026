"""Per-agent rewards of a decomposed ν component that is a sum over agents.

``agents(total, parts)`` states that a per-step total is a sum over agents: ``total`` (a
per-step scalar, what ν reads and episodes record) is Σ_i parts_i, ``parts`` an info field of
one entry per agent. A component whose per-step reward is built of such totals,

    ν = Σ_t x_t = Σ_t Σ_i x_t,i      written   sum(agents(info.x, info.x_per_agent))

gives agent i the exact per-step reward r_t,i = x_t,i: Σ_i r_t,i = r_t, and agent i's return
is its own contribution to ν. The per-step expression must be linear in its ``agents`` calls —
sums and differences of them, each times or divided by a factor common to every agent (a
constant, a per-step scalar such as ``info.interval_s``) — so that

    c · agents(x, p) / s  =  Σ_i c · p_i / s,    agents(x, p) ± agents(y, q) = Σ_i (p_i ± q_i)

and each agent's term is the same expression with ``agents(x, p)`` read as p_i. Anything else
(a per-step value not split over agents, a function of a total, a product of two totals) has
no per-agent form. Where the parts do not sum to the total, the split is refused at run time.

Example:
    >>> import numpy as np
    >>> from metricwrap.expr import NuExpr
    >>> from metricwrap.expr.decompose import decompose
    >>> d = decompose(NuExpr("2 * sum(agents(info.b, info.b_each) / info.s)"))
    >>> agent_form(d) is None
    True
    >>> fields = {"info.b": np.array([4.0]), "info.b_each": np.array([[1.0, 3.0]]),
    ...           "info.s": np.array([0.5])}
    >>> agent_rewards(d, fields).tolist()     # 2 · b_i / s
    [[4.0, 12.0]]
    >>> agent_form(decompose(NuExpr("sum(agents(info.b, info.b_each) + info.s)")))
    'info.s is not split over agents (wrap it in agents(total, parts))'
"""

from __future__ import annotations

import ast
from collections.abc import Mapping

import numpy as np

from .compile import _Numpy, _Walker
from .decompose import Decomposition

#: parts may differ from their total by rounding: |Σ_i p_i − total| ≤ RTOL · (|total| + Σ_i |p_i|)
RTOL = 1e-6


def _is_agents(node: ast.AST) -> bool:
    call = isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
    return call and node.func.id == "agents"  # type: ignore[attr-defined]


def _holds_agents(node: ast.AST) -> bool:
    return any(_is_agents(n) for n in ast.walk(node))


def _form(node: ast.AST) -> str | None:
    """Why the per-step expression `node` is not linear in its ``agents`` totals (None: it is)."""
    if _is_agents(node):
        if any(_holds_agents(a) for a in node.args):  # type: ignore[attr-defined]
            return f"{ast.unparse(node)} nests agents()"
        return None
    if isinstance(node, ast.UnaryOp):
        return _form(node.operand)
    if isinstance(node, ast.BinOp):
        if isinstance(node.op, (ast.Add, ast.Sub)):
            return _form(node.left) or _form(node.right)
        left, right = _holds_agents(node.left), _holds_agents(node.right)
        if isinstance(node.op, ast.Mult) and left != right:  # Σ_i x_i · c, c common to all
            return _form(node.left if left else node.right)
        if isinstance(node.op, ast.Div) and left and not right:  # Σ_i x_i / c
            return _form(node.left)
        what = {ast.Mult: "a product", ast.Div: "a ratio", ast.Pow: "a power"}.get(
            type(node.op), "an operation"
        )
        return f"{what} ({ast.unparse(node)}) is not a sum over agents"
    if not _holds_agents(node):
        return f"{ast.unparse(node)} is not split over agents (wrap it in agents(total, parts))"
    return f"{ast.unparse(node)} is not a sum over agents"


def agent_form(d: Decomposition) -> str | None:
    """Why the decomposed component `d` gives no per-agent rewards (None: it does)."""
    if not d.decomposes:
        return d.reason
    for t in d.terms:
        if t.node is None:
            return "length() counts steps, not a sum over agents"
        reason = _form(t.node)
        if reason is not None:
            return reason
    return None


def agent_rewards(
    d: Decomposition, fields: Mapping[str, np.ndarray], length: float | None = None
) -> np.ndarray:
    """Each agent's r_t,i over R steps, float64 ``(R, H)``, where ``agent_form(d)`` is None:
    ``fields`` as :meth:`Decomposition.evaluate` takes them (per-agent info fields ``(R, H)``),
    ``length`` L for a mean. Σ_i of the result is ``d.evaluate(fields, length)``."""
    assert d.nu is not None and agent_form(d) is None
    rows = len(next(iter(fields.values())))
    nu = d.nu

    def field(name: str) -> np.ndarray:
        return np.asarray(fields[name], dtype=np.float64)

    def lookup(name: str) -> np.ndarray:
        raise AssertionError(name)

    walker = _Walker(nu.kinds, nu.scope, _Numpy, lookup, field=field, length=rows)

    def per_agent(node: ast.AST) -> np.ndarray:  # (R, H), or a value common to the agents
        if _is_agents(node):
            total_node, parts_node = node.args  # type: ignore[attr-defined]
            parts = np.asarray(walker.ev(parts_node), np.float64)
            if parts.ndim != 2 or parts.shape[0] != rows:
                raise ValueError(
                    f"{ast.unparse(parts_node)} in {ast.unparse(node)} needs one entry per "
                    f"agent at each step; it has shape {parts.shape} over {rows} steps"
                )
            total = np.broadcast_to(np.asarray(walker.ev(total_node), np.float64), (rows,))
            gap = np.abs(parts.sum(-1) - total)
            bad = gap > RTOL * (np.abs(total) + np.abs(parts).sum(-1)) + 1e-12
            if bad.any():
                t = int(np.argmax(bad))
                raise ValueError(
                    f"{ast.unparse(node)}: the parts sum to {parts[t].sum():.9g} at a step "
                    f"whose total is {total[t]:.9g} — parts must sum to the total"
                )
            return parts
        if isinstance(node, ast.UnaryOp):
            v = per_agent(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        assert isinstance(node, ast.BinOp)
        if isinstance(node.op, (ast.Add, ast.Sub)):
            a, b = per_agent(node.left), per_agent(node.right)
            return a + b if isinstance(node.op, ast.Add) else a - b
        left = _holds_agents(node.left)
        agents = per_agent(node.left if left else node.right)
        common = np.asarray(walker.ev(node.right if left else node.left), np.float64)
        common = common.reshape(-1, 1) if common.ndim == 1 else common  # (R,) → (R, 1)
        return agents / common if isinstance(node.op, ast.Div) else agents * common

    total: np.ndarray | float = 0.0
    with np.errstate(all="ignore"):
        for t in d.terms:
            scale = t.coef / length if t.per_length else t.coef
            total = total + scale * per_agent(t.node)  # type: ignore[arg-type]
    return np.asarray(total, np.float64)
