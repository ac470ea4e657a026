"""Which ν components have a known per-step reward (``reward.decompose: auto``).

A ν component decomposes when it is, exactly, a (discounted) sum over time of one per-step
expression e:

    sum(e)                  = Σ_t e_t                      r_t = e_t,      γ′ = 1
    discounted_sum(e, γ′)   = Σ_t γ′^t e_t                 r_t = e_t,      γ′ a constant
    mean(e)                 = (1/L) Σ_t e_t                r_t = e_t / L   (episodes of fixed L)
    length()                = Σ_t 1                        r_t = 1
    a·X + b·Y (X, Y of the above with one γ′, a and b constants)   r_t = a·x_t + b·y_t
    c + X (c a constant)    = c + Σ_t x_t                  r_t = x_t,      offset c

``sum(a, b, ...)`` and ``mean(a, b, ...)`` of such values are linear combinations too, and a
constant coefficient may multiply or divide. Nothing else decomposes: max, min, first, last,
any, all and std over time; products, ratios and powers of trajectory values (``sum(e) /
length()``, ``sum(a) * sum(b)``); functions of them (``log(sum(e))``, ``square(...)``); a constant
component; terms with different discounts; a per-step
expression that itself reads a trajectory value (``sum(reward - mean(reward))``). A per-step
expression must be evaluable on a training rollout's steps, which keep ``obs``, ``action``,
``reward`` (the env's scalar, or its vector where the env's reward is a vector: ``reward[i]``
is objective i), ``terminated``, ``truncated`` and scalar ``info.<key>`` fields: ``next_obs``
and entries of vector info fields (``info.k[i]``) are refused.

A constant term (``1 + sum(e) / 19``) is the component's ``offset``: the return of r_t is
ν − c, and whatever reads ν from returns adds c back (LR4GPM reads such a component at its ν,
:func:`metricwrap.reward.chain_rule.pinned`).

Example:
    >>> from metricwrap.expr import NuExpr
    >>> d = decompose(NuExpr("2 * discounted_sum(info.a, 0.9) - discounted_sum(reward, 0.9)"))
    >>> d.decomposes, d.gamma, d.step_source()
    (True, 0.9, '2 * info.a - reward')
    >>> decompose(NuExpr("max(reward)")).reason
    'max() over time has no per-step reward'
    >>> d = decompose(NuExpr("1 + sum(reward) / 19"))
    >>> d.decomposes, d.offset, d.step_source()
    (True, 1.0, '0.0526316 * reward')
"""

from __future__ import annotations

import ast
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .compile import NuExpr, _Numpy, _Walker
from .functions import FUNCTIONS, REDUCERS
from .parser import CONST, STEP, VALUE

#: reducers whose value is a sum over time of their argument (``mean``: over fixed-length
#: episodes); every other reducer has no per-step reward
SUM_REDUCERS = ("sum", "discounted_sum", "mean")


@dataclass(frozen=True)
class Term:
    """One term ``coef · e_t`` of the per-step reward (``/ L`` where ``per_length``: a mean);
    ``node`` is the per-step expression (None: the constant 1 of ``length()``)."""

    coef: float
    node: ast.AST | None
    per_length: bool = False

    def source(self) -> str:
        e = "1" if self.node is None else ast.unparse(self.node)
        coef = abs(self.coef)
        if isinstance(self.node, (ast.BinOp, ast.Compare)) and (coef != 1 or self.per_length):
            e = f"({e})"
        text = e if coef == 1 else f"{coef:g}" if e == "1" else f"{coef:g} * {e}"
        return f"{text} / L" if self.per_length else text


@dataclass(frozen=True)
class Decomposition:
    """The per-step form of one ν component: ``terms`` with discount ``gamma`` (γ′), or the
    ``reason`` it has none."""

    source: str
    terms: tuple[Term, ...] = ()
    gamma: float | None = None
    reason: str | None = None
    nu: NuExpr | None = None
    offset: float = 0.0  # c of ν = c + Σ_t γ′^t r_t

    @property
    def decomposes(self) -> bool:
        return self.reason is None

    @property
    def per_length(self) -> bool:
        """Does r_t divide by the episode length L (a ``mean``)?"""
        return any(t.per_length for t in self.terms)

    @property
    def reads_reward_entries(self) -> bool:
        """Does r_t read entries of a vector reward (``reward[i]``)?"""
        nodes = (n for t in self.terms if t.node is not None for n in ast.walk(t.node))
        return any(_is_reward_entry(n) for n in nodes)

    @property
    def info_keys(self) -> frozenset[str]:
        keys = set()
        for t in self.terms:
            if t.node is not None:
                keys |= {n.attr for n in ast.walk(t.node) if isinstance(n, ast.Attribute)}
        return frozenset(keys)

    def step_source(self) -> str:
        """r_t as an expression, e.g. ``'info.reward_dist + 0.5 * reward'``."""
        out = ""
        for i, t in enumerate(self.terms):
            text = t.source()
            if i == 0:
                out = f"-{text}" if t.coef < 0 else text
            else:
                out += f" - {text}" if t.coef < 0 else f" + {text}"
        return out

    def evaluate(self, fields: Mapping[str, np.ndarray], length: float | None = None) -> np.ndarray:
        """r_t over R steps: ``fields`` maps each field the terms read to ``(R, ...)`` arrays
        (``obs``, ``action``, ``reward``, ``terminated``, ``truncated``, ``info.<key>``);
        ``length`` is L for a mean. Returns float64 ``(R,)``.

        Example:
            >>> import numpy as np
            >>> d = decompose(NuExpr("mean(obs[0] > 0.5) + 3 * length()"))
            >>> d.evaluate({"obs": np.array([[0.9], [0.1]])}, length=4).tolist()
            [3.25, 3.0]
        """
        assert self.nu is not None and self.decomposes, self.reason
        rows = len(next(iter(fields.values())))
        nu = self.nu

        def field(name: str) -> np.ndarray:
            return np.asarray(fields[name], dtype=np.float64)

        def lookup(name: str) -> Any:
            raise AssertionError(name)

        walker = _Walker(nu.kinds, nu.scope, _Numpy, lookup, field=field, length=rows)
        total = np.zeros(rows)
        with np.errstate(all="ignore"):
            for t in self.terms:
                value = 1.0 if t.node is None else walker.ev(t.node)
                scale = t.coef / length if t.per_length else t.coef
                total = total + scale * np.broadcast_to(np.asarray(value, np.float64), (rows,))
        return total


class _Refused(Exception):
    """The expression has no per-step form; ``args[0]`` says why."""


def decompose(nu: NuExpr | Any) -> Decomposition:
    """The per-step form of a ν component (a :class:`NuExpr`), or why it has none (user code
    ``'pkg.mod:fn'`` never decomposes: its form is unknown)."""
    source = getattr(nu, "source", str(nu))
    if not isinstance(nu, NuExpr):
        return Decomposition(source, reason="user code: its form is unknown")
    body = nu.tree.body
    if nu.kinds[id(body)].level == CONST:
        return Decomposition(source, reason="a constant: it does not depend on the trajectory")
    try:
        terms = _linear(nu, body, 1.0)
    except _Refused as why:
        return Decomposition(source, reason=str(why.args[0]))
    constants = [t.coef for g, t in terms if g is None]  # the offset's parts
    terms = [(g, t) for g, t in terms if g is not None]
    if not terms:
        return Decomposition(source, reason="a constant: it does not depend on the trajectory")
    gammas = sorted({g for g, _ in terms})
    if len(gammas) > 1:
        shown = ", ".join(f"{g:g}" for g in gammas)
        return Decomposition(
            source, reason=f"its terms have different discounts ({shown}): one per-step "
            "reward has one discount",
        )  # fmt: skip
    kept = tuple(t for _, t in terms if t.coef != 0.0)
    if not kept:
        return Decomposition(source, reason="every term has coefficient 0")
    return Decomposition(source, kept, gammas[0], None, nu, sum(c for c in constants))


def _linear(  # noqa: C901
    nu: NuExpr, node: ast.AST, coef: float
) -> list[tuple[float | None, Term]]:
    """``node`` (a trajectory value) times ``coef`` as (γ′, term) pairs — (None, c) for a
    constant term c, the offset — or _Refused."""
    kind = nu.kinds[id(node)]
    if kind.level == CONST:
        return [(None, Term(coef * _const(nu, node), None))]
    if kind.vector:
        raise _Refused(f"{ast.unparse(node)} is a vector: select one entry inside the reducer")
    if isinstance(node, ast.UnaryOp):
        return _linear(nu, node.operand, -coef if isinstance(node.op, ast.USub) else coef)
    if isinstance(node, ast.BinOp):
        left, right = nu.kinds[id(node.left)], nu.kinds[id(node.right)]
        if isinstance(node.op, (ast.Add, ast.Sub)):
            sign = 1.0 if isinstance(node.op, ast.Add) else -1.0
            return _linear(nu, node.left, coef) + _linear(nu, node.right, sign * coef)
        if isinstance(node.op, ast.Mult) and CONST in (left.level, right.level):
            const, value = (
                (node.left, node.right) if left.level == CONST else (node.right, node.left)
            )
            return _linear(nu, value, coef * _const(nu, const))
        if isinstance(node.op, ast.Div) and right.level == CONST:
            divisor = _const(nu, node.right)
            if divisor == 0:
                raise _Refused(f"{ast.unparse(node)} divides by zero")
            return _linear(nu, node.left, coef / divisor)
        what = {ast.Mult: "a product", ast.Div: "a ratio", ast.Pow: "a power"}[type(node.op)]
        raise _Refused(f"{what} of trajectory values ({ast.unparse(node)}) is not a sum over steps")
    if isinstance(node, ast.Call):
        return _call(nu, node, coef)
    if isinstance(node, ast.Compare):
        raise _Refused(f"a comparison of trajectory values ({ast.unparse(node)})")
    raise _Refused(f"{ast.unparse(node)} is not a sum over steps")


def _call(nu: NuExpr, node: ast.Call, coef: float) -> list[tuple[float, Term]]:
    name = node.func.id  # type: ignore[attr-defined]  # the parser allows named calls only
    if name == "length":
        return [(1.0, Term(coef, None))]
    args = node.args
    if name in REDUCERS and args and nu.kinds[id(args[0])].level == STEP:
        if name not in SUM_REDUCERS:
            raise _Refused(f"{name}() over time has no per-step reward")
        _per_step(nu, args[0])
        gamma = _const(nu, args[1]) if name == "discounted_sum" else 1.0
        return [(gamma, Term(coef, args[0], per_length=name == "mean"))]
    fn = FUNCTIONS[name]
    if fn.kind == "aggregate" and name in ("sum", "mean") and len(args) > 1:
        # sum(a, b, ...) = a + b + ...; mean(a, b, ...) = (a + b + ...) / n
        scale = coef if name == "sum" else coef / len(args)
        return [p for a in args for p in _linear(nu, a, scale)]
    raise _Refused(f"{name}() of a trajectory value is not a sum over steps")


def _const(nu: NuExpr, node: ast.AST) -> float:
    """The value of a constant sub-expression (numbers, params, functions of them)."""

    def lookup(name: str) -> Any:
        raise AssertionError(name)

    return float(_Walker(nu.kinds, nu.scope, _Numpy, lookup).ev(node))


def _is_reward_entry(node: ast.AST) -> bool:
    """``reward[i]``: an entry of a vector reward."""
    return (
        isinstance(node, ast.Subscript)
        and isinstance(node.value, ast.Name)
        and node.value.id == "reward"
    )


def _per_step(nu: NuExpr, node: ast.AST) -> None:
    """Refuse a per-step expression that reads a trajectory value or a field a training
    rollout does not keep per step."""
    for sub in ast.walk(node):
        kind = nu.kinds.get(id(sub))
        if kind is not None and kind.level == VALUE:
            raise _Refused(
                f"its per-step expression reads a trajectory value ({ast.unparse(sub)}): "
                "not a function of one step"
            )
        if isinstance(sub, ast.Name) and sub.id == "next_obs":
            raise _Refused("it reads next_obs, which a training rollout does not keep per step")
        if isinstance(sub, ast.Subscript) and isinstance(sub.value, ast.Attribute):
            raise _Refused(
                f"it reads {ast.unparse(sub)}, an entry of a vector info field, which a "
                "training rollout does not keep per step"
            )
