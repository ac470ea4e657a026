"""Parse an expression string into a checked tree, with a whitelist over Python's ``ast``.

Nothing is ever passed to ``eval``/``exec``: the source is parsed with ``ast.parse(mode="eval")``
and every node is checked against a whitelist. Allowed: numbers, names in scope, arithmetic
(``+ - * / **``), comparisons (giving 0/1), calls of known functions, constant integer
subscripts (``x[0]``, ``obs[2]``), ``info.<key>`` and list literals of constants. Anything
else (other attributes, lambdas, comprehensions, dunder names, unknown calls) is rejected with
the column of the offending token.

Every node is annotated with a :class:`Kind`: its *level* — ``const`` (a number from params),
``value`` (one number per trajectory, or per set at the ρ level), ``step`` (one number per time
step, inside a reducer) — and whether it is a vector.
"""

from __future__ import annotations

import ast
import difflib
import math
from dataclasses import dataclass, field

from ..errors import ExprError
from .functions import FIELDS, FUNCTIONS, REDUCERS

CONST, VALUE, STEP = 0, 1, 2

# Bounds that keep parsing and every backend's recursive walk cheap: the longest catalog
# expression (expected_utility at dim 1024) is ~47,000 characters but only 4 levels deep; a
# sum of 100 named terms is 100 levels deep.
MAX_LENGTH = 100_000
MAX_DEPTH = 200
MAX_EXPONENT = 1000.0  # |p| in x ** p and power(x, p): cvxpy cannot represent more
_LEVEL_NAMES = {CONST: "constant", VALUE: "value", STEP: "per-step"}


@dataclass(frozen=True)
class Kind:
    level: int
    vector: bool = False
    size: int | None = None  # known vector length, if any


@dataclass
class Scope:
    """What names an expression may use.

    - ``variables``: name → index into the input vector (ρ level: the ν component names);
      ``vector_name`` names the whole input vector (``x``) of length ``size``.
    - ``params``: constants (numbers or lists of numbers).
    - ``trajectory``: True for ν components (reducers and per-step fields allowed);
      ``step_only``: True for a per-step expression (an engineered reward) — fields without
      reducers.
    """

    variables: dict[str, int] = field(default_factory=dict)
    vector_name: str | None = None
    size: int | None = None
    params: dict[str, float | list[float]] = field(default_factory=dict)
    trajectory: bool = False
    step_only: bool = False

    def known_names(self) -> list[str]:
        names = list(self.variables) + list(self.params)
        if self.vector_name:
            names.append(self.vector_name)
        if self.trajectory or self.step_only:
            names += [f for f in FIELDS if "." not in f] + ["info"]
        return names

    def known_functions(self) -> list[str]:
        names = set(FUNCTIONS)
        if self.trajectory:
            names |= set(REDUCERS)
        return sorted(names)


_BINOPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)
_CMPOPS = (ast.Lt, ast.LtE, ast.Gt, ast.GtE, ast.Eq, ast.NotEq)


def _col(node: ast.AST) -> int:
    return getattr(node, "col_offset", 0) + 1


def _did_you_mean(name: str, known: list[str]) -> str:
    close = difflib.get_close_matches(name, known, n=1)
    return f"; did you mean '{close[0]}'?" if close else ""


class Checker:
    """Validates an ``ast`` tree and annotates each node's :class:`Kind` in ``kinds``."""

    def __init__(self, scope: Scope):
        self.scope = scope
        self.kinds: dict[int, Kind] = {}

    def fail(self, node: ast.AST, message: str) -> ExprError:
        return ExprError(message, _col(node))

    def check(self, node: ast.AST) -> Kind:
        kind = self._check(node)
        self.kinds[id(node)] = kind
        return kind

    def _check(self, node: ast.AST) -> Kind:  # noqa: C901 - one branch per node type
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise self.fail(node, f"only numbers are allowed as constants, got {node.value!r}")
            return Kind(CONST)
        if isinstance(node, ast.Name):
            return self._name(node)
        if isinstance(node, ast.Attribute):
            return self._attribute(node)
        if isinstance(node, ast.Subscript):
            return self._subscript(node)
        if isinstance(node, ast.UnaryOp):
            if not isinstance(node.op, (ast.USub, ast.UAdd)):
                raise self.fail(node, "only unary + and - are allowed")
            return self.check(node.operand)
        if isinstance(node, ast.BinOp):
            if not isinstance(node.op, _BINOPS):
                raise self.fail(
                    node, f"operator {type(node.op).__name__} is not allowed (allowed: + - * / **)"
                )
            return self._join(node, [self.check(node.left), self.check(node.right)])
        if isinstance(node, ast.Compare):
            if not all(isinstance(op, _CMPOPS) for op in node.ops):
                raise self.fail(node, "only < <= > >= == != comparisons are allowed")
            return self._join(
                node, [self.check(node.left)] + [self.check(c) for c in node.comparators]
            )
        if isinstance(node, ast.List):
            for elt in node.elts:
                if self.check(elt).level != CONST:
                    raise self.fail(elt, "list literals may hold constants only")
            return Kind(CONST, vector=True, size=len(node.elts))
        if isinstance(node, ast.Call):
            return self._call(node)
        raise self.fail(node, f"{type(node).__name__} is not allowed in a metric expression")

    def _join(self, node: ast.AST, kinds: list[Kind]) -> Kind:
        vec = [k for k in kinds if k.vector]
        sizes = {k.size for k in vec if k.size is not None}
        if len(sizes) > 1:
            raise self.fail(node, f"vectors of different lengths {sorted(sizes)} combined")
        return Kind(max(k.level for k in kinds), bool(vec), sizes.pop() if sizes else None)

    def _name(self, node: ast.Name) -> Kind:
        name, s = node.id, self.scope
        if name.startswith("__"):
            raise self.fail(node, f"dunder name '{name}' is not allowed")
        if name in s.variables:
            return Kind(VALUE)
        if name == s.vector_name:
            return Kind(VALUE, vector=True, size=s.size)
        if name in s.params:
            value = s.params[name]
            if isinstance(value, list):
                return Kind(CONST, vector=True, size=len(value))
            return Kind(CONST)
        if s.trajectory or s.step_only:
            if name in ("reward", "terminated", "truncated"):
                return Kind(STEP)
            if name == "next_obs" and s.step_only:
                raise self.fail(
                    node,
                    "next_obs is recorded for ν components only; a per-step reward reads obs "
                    "(s_t) — for the final state write a ν component such as last(next_obs[0])",
                )
            if name in ("obs", "next_obs", "action"):
                return Kind(STEP, vector=True)
            if name == "info":
                raise self.fail(node, "use info.<key> to read a field of the env's info")
        if name in FUNCTIONS or name in REDUCERS:
            raise self.fail(node, f"'{name}' is a function: call it, e.g. {name}(...)")
        raise self.fail(
            node,
            f"unknown name '{name}'{_did_you_mean(name, s.known_names())} "
            f"(known: {', '.join(s.known_names()) or 'none'})",
        )

    def _attribute(self, node: ast.Attribute) -> Kind:
        if not (
            isinstance(node.value, ast.Name)
            and node.value.id == "info"
            and (self.scope.trajectory or self.scope.step_only)
        ):
            if not isinstance(node.value, ast.Name):
                self.check(node.value)  # report the innermost offence first (e.g. a dunder)
            raise self.fail(
                node,
                "attribute access is not allowed (only info.<key> in a "
                "ν component or a per-step reward)",
            )
        if node.attr.startswith("_"):
            raise self.fail(node, f"info key '{node.attr}' may not start with '_'")
        # An info field may be a scalar or a vector per step; its shape is known only at run time.
        return Kind(STEP)

    def _subscript(self, node: ast.Subscript) -> Kind:
        base = self.check(node.value)
        idx = node.slice
        if not (isinstance(idx, ast.Constant) and type(idx.value) is int):
            raise self.fail(idx, "only constant integer subscripts are allowed, e.g. x[0]")
        if base.level == STEP and isinstance(node.value, ast.Attribute):
            return Kind(STEP)
        if isinstance(node.value, ast.Name) and node.value.id == "reward" and base.level == STEP:
            # a vector-reward env's reward is (T, k); whether it is, is known only at run time
            if self.scope.step_only:
                raise self.fail(
                    node,
                    "a per-step reward reads the env's scalar reward (a vector reward's sum); "
                    "reward[i] selects a component in ν components only",
                )
            return Kind(STEP)
        if not base.vector:
            raise self.fail(node, "subscript of a scalar")
        if base.size is not None and not -base.size <= idx.value < base.size:
            raise self.fail(
                idx, f"index {idx.value} out of range for a vector of length {base.size}"
            )
        return Kind(base.level)

    def _call(self, node: ast.Call) -> Kind:
        if not isinstance(node.func, ast.Name):
            if not isinstance(node.func, ast.Lambda):
                self.check(node.func)  # report the innermost offence first (e.g. a dunder)
            raise self.fail(node, "only calls of named functions are allowed")
        name = node.func.id
        if node.keywords:
            raise self.fail(node.keywords[0].value, f"{name}() takes positional arguments only")
        if name.startswith("__"):
            raise self.fail(node.func, f"dunder name '{name}' is not allowed")
        known = self.scope.known_functions()
        if name not in known:
            raise self.fail(
                node.func,
                f"unknown function '{name}'{_did_you_mean(name, known)} "
                f"(known: {', '.join(known)})",
            )
        args = [self.check(a) for a in node.args]
        if name == "length":
            if args:
                raise self.fail(node, "length() takes no arguments")
            return Kind(VALUE)
        if self.scope.trajectory and name in REDUCERS and len(args) >= 1 and args[0].level == STEP:
            return self._reducer(node, name, args)
        if name not in FUNCTIONS:
            raise self.fail(
                node,
                f"{REDUCERS[name].signature} needs a per-step argument "
                "(a field such as reward or info.<key>)",
            )
        fn = FUNCTIONS[name]
        if fn.kind == "elementwise":
            if len(args) != 1:
                raise self.fail(node, f"{fn.signature} takes one argument, got {len(args)}")
            return args[0]
        if name == "power":
            if len(args) != 2 or args[1].level != CONST or args[1].vector:
                raise self.fail(node, "power(x, p) needs a constant scalar exponent p")
            return args[0]
        if name == "agents":
            if len(args) != 2 or any(a.level != STEP or a.vector for a in args):
                raise self.fail(
                    node,
                    "agents(total, parts) takes two per-step values: the total and the info "
                    "field of its per-agent parts, e.g. "
                    "agents(info.bytes_delivered, info.bytes_delivered_per_host)",
                )
            return Kind(STEP)
        if name == "ggf":
            if len(args) != 2 or not args[0].vector or args[1].level != CONST or not args[1].vector:
                raise self.fail(
                    node, "ggf(x, weights) needs a vector x and a constant list of weights"
                )
            if args[0].size is not None and args[1].size != args[0].size:
                raise self.fail(
                    node.args[1], f"ggf weights have length {args[1].size}, x has {args[0].size}"
                )
            return Kind(args[0].level)
        # aggregate: one vector, or several scalars stacked into a vector
        if not args:
            raise self.fail(node, f"{fn.signature} needs at least one argument")
        if len(args) == 1:
            if not args[0].vector:
                raise self.fail(
                    node, f"{name}() of a single scalar: pass a vector or several values"
                )
            return Kind(args[0].level)
        if any(a.vector for a in args):
            raise self.fail(node, f"{name}(a, b, ...) takes scalars; pass one vector instead")
        return Kind(max(a.level for a in args))

    def _reducer(self, node: ast.Call, name: str, args: list[Kind]) -> Kind:
        red = REDUCERS[name]
        if len(args) != 1 + len(red.params):
            raise self.fail(node, f"{red.signature} takes {1 + len(red.params)} argument(s)")
        for a, p in zip(node.args[1:], red.params):
            if self.kinds[id(a)].level != CONST:
                raise self.fail(a, f"{red.signature}: '{p}' must be a constant")
        return Kind(VALUE, args[0].vector, args[0].size)


def parse(source: str, scope: Scope) -> tuple[ast.Expression, dict[int, Kind]]:
    """Parse and check ``source``; return the tree and each node's :class:`Kind`.

    Example:
        >>> tree, kinds = parse("log(tput) - 0.5 * log(delay)",
        ...                     Scope(variables={"tput": 0, "delay": 1}))
        >>> kinds[id(tree.body)].level == VALUE
        True
    """
    if not isinstance(source, str) or not source.strip():
        raise ExprError("empty expression")
    source = source.strip()
    if len(source) > MAX_LENGTH:
        raise ExprError(f"the expression is {len(source)} characters long; at most {MAX_LENGTH}", 1)
    try:
        tree = ast.parse(source, mode="eval")
    except (RecursionError, MemoryError):  # CPython's own parser stack
        raise ExprError(
            f"the expression is nested too deeply (at most {MAX_DEPTH} levels)", 1
        ) from None
    except SyntaxError as err:
        # an offset of 0 means "at the end of the input" (an unfinished expression)
        col = err.offset if err.offset and err.lineno == 1 else len(source) + 1
        raise ExprError(f"syntax error: {err.msg}", min(col, len(source) + 1)) from None
    if "\n" in source:
        raise ExprError("an expression must be on one line", source.index("\n") + 1)
    _check_depth(tree.body)
    checker = Checker(scope)
    kind = checker.check(tree.body)
    _check_constants(tree.body, checker.kinds, scope)
    if scope.step_only:
        if kind.vector:
            raise _vector_step(tree.body, checker.kinds)
    elif kind.level == STEP:
        raise ExprError(
            "a ν component must reduce per-step fields over the trajectory, "
            "e.g. sum(reward) or last(info.x)",
            1,
        )
    elif kind.vector:
        raise ExprError(
            "the expression gives a vector; reduce it to one number (e.g. sum(...), x[0])", 1
        )
    return tree, checker.kinds


def _vector_step(root: ast.AST, kinds: dict[int, Kind]) -> ExprError:
    """A per-step reward that is a vector: at the first vector field used whole, saying how to
    index it (``action`` is a vector even for a Discrete action space: ``action[0]``).

    Example:
        >>> scope = Scope(step_only=True)
        >>> parse("reward + 0.3 * (action == 2)", scope)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        metricwrap.errors.ExprError: col 17: ... 'action' is a vector here: index it, action[0] ...
    """
    indexed = {id(n.value) for n in ast.walk(root) if isinstance(n, ast.Subscript)}
    for node in ast.walk(root):
        if isinstance(node, ast.Name) and id(node) not in indexed and kinds[id(node)].vector:
            hint = " (a Discrete action's integer is action[0] too)" if node.id == "action" else ""
            return ExprError(
                f"a per-step reward must be a scalar; '{node.id}' is a vector here: index it, "
                f"{node.id}[0]{hint}",
                node.col_offset + 1,
            )
    return ExprError("a per-step reward must be a scalar", 1)


def _check_depth(root: ast.AST) -> None:
    """Refuse trees deeper than MAX_DEPTH (iteratively: the walkers after this recurse)."""
    stack = [(root, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ExprError(
                f"the expression is nested more than {MAX_DEPTH} levels deep; "
                "use sum(x) or a vector parameter instead of long chains",
                _col(node),
            )
        stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))


def _check_constants(root: ast.AST, kinds: dict[int, Kind], scope: Scope) -> None:
    """Evaluate every constant sub-expression once, in Python floats: a division by zero, an
    overflow or a non-finite value is refused here, with its column, instead of becoming a
    silent inf/NaN (or an exception) while training. Exponents are bounded by MAX_EXPONENT."""
    for node in ast.walk(root):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            if node.func.id == "power" and len(node.args) == 2:
                _exponent(node.args[1], _constant(node.args[1], scope))
        kind = kinds.get(id(node))
        if kind is None or kind.level != CONST or kind.vector:
            continue
        value = _constant(node, scope)
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            _exponent(node.right, _constant(node.right, scope))
        if not math.isfinite(value):
            raise ExprError(f"this constant evaluates to {value}", _col(node))


def _exponent(node: ast.AST, p: float) -> None:
    if not abs(p) <= MAX_EXPONENT:
        raise ExprError(f"the exponent {p:g} is out of range (|p| ≤ {MAX_EXPONENT:g})", _col(node))


def _constant(node: ast.AST, scope: Scope) -> float:
    """The value of a checked scalar constant sub-expression (numbers, params, + - * / **)."""
    try:
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            value = scope.params[node.id]
            return float(value) if not isinstance(value, list) else math.nan
        if isinstance(node, ast.UnaryOp):
            v = _constant(node.operand, scope)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp):
            a, b = _constant(node.left, scope), _constant(node.right, scope)
            if isinstance(node.op, ast.Pow):
                _exponent(node.right, b)
            ops = {ast.Add: a.__add__, ast.Sub: a.__sub__, ast.Mult: a.__mul__}
            if type(node.op) in ops:
                return ops[type(node.op)](b)
            if isinstance(node.op, ast.Div):
                return a / b
            return float(a**b) if not (a < 0 and b != int(b)) else math.nan
    except ZeroDivisionError:
        raise ExprError("division by zero in a constant", _col(node)) from None
    except OverflowError:
        raise ExprError("a constant overflows (larger than 1.8e308)", _col(node)) from None
    return 0.0  # a constant call (log(2), a subscript of a list): left to the backends
