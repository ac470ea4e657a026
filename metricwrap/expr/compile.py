"""Compile a checked expression to numpy, torch or cvxpy.

Three compiled forms share one walker over the checked tree:

- :class:`RhoExpr` — the aggregator ρ over the ν component names: numpy and torch batched
  over leading dims ``(..., D) → (...)`` (torch differentiable), cvxpy over a ``(D,)`` variable.
- :class:`NuExpr` — one ν component: reducers over a recorded trajectory's per-step fields.
- :class:`StepExpr` — a per-step expression over fields (an engineered reward), elementwise
  over any shape.
"""

from __future__ import annotations

import ast
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from ..errors import ExprError
from .functions import FUNCTIONS, REDUCERS, STEP_FIELDS
from .parser import CONST, STEP, Kind, Scope, parse


class MissingFieldError(KeyError):
    """A ν component reads a field (``info.<key>``) that the recorded trajectory lacks."""

    def __init__(self, field: str, available: list[str]):
        self.field = field
        self.available = available
        super().__init__(f"field '{field}' is not recorded (available: {', '.join(available)})")


class FieldShapeError(KeyError):
    """A subscript ``field[i]`` that the recorded field's per-step shape does not have."""

    def __init__(self, message: str):
        super().__init__(message)


class _Numpy:
    name = "numpy"

    @staticmethod
    def const(v: Any, like: Any) -> Any:
        return np.asarray(v, dtype=np.float64) if isinstance(v, list) else float(v)

    @staticmethod
    def expand(v: Any) -> Any:
        return np.asarray(v)[..., None]

    @staticmethod
    def index(v: Any, i: int) -> Any:
        return v[..., i]

    @staticmethod
    def stack(vals: list[Any]) -> Any:
        return np.stack(np.broadcast_arrays(*[np.asarray(v, dtype=np.float64) for v in vals]), -1)

    @staticmethod
    def mul(a: Any, b: Any) -> Any:
        return a * b

    @staticmethod
    def compare(a: Any, b: Any, op: ast.cmpop) -> Any:
        return np.asarray(_CMP[type(op)](a, b), dtype=np.float64)


class _Torch:
    name = "torch"

    @staticmethod
    def const(v: Any, like: Any) -> Any:
        dtype = like.dtype if isinstance(like, torch.Tensor) else torch.float64
        return torch.tensor(v, dtype=dtype) if isinstance(v, list) else float(v)

    @staticmethod
    def expand(v: Any) -> Any:
        return torch.as_tensor(v).unsqueeze(-1)

    @staticmethod
    def index(v: Any, i: int) -> Any:
        return v[..., i]

    @staticmethod
    def stack(vals: list[Any]) -> Any:
        ref = next((v for v in vals if isinstance(v, torch.Tensor)), None)
        dtype = ref.dtype if ref is not None else torch.float64
        ts = [
            v if isinstance(v, torch.Tensor) else torch.tensor(float(v), dtype=dtype) for v in vals
        ]
        return torch.stack(torch.broadcast_tensors(*ts), -1)

    @staticmethod
    def mul(a: Any, b: Any) -> Any:
        return a * b

    @staticmethod
    def compare(a: Any, b: Any, op: ast.cmpop) -> Any:
        out = _CMP[type(op)](torch.as_tensor(a), torch.as_tensor(b))
        ref = a if isinstance(a, torch.Tensor) else b
        return out.to(ref.dtype if isinstance(ref, torch.Tensor) else torch.float64)


class _Cvxpy:
    name = "cvxpy"

    @staticmethod
    def const(v: Any, like: Any) -> Any:
        return np.asarray(v, dtype=np.float64) if isinstance(v, list) else float(v)

    @staticmethod
    def expand(v: Any) -> Any:
        return v  # cvxpy broadcasts a scalar expression against a vector itself

    @staticmethod
    def index(v: Any, i: int) -> Any:
        return v[i]

    @staticmethod
    def stack(vals: list[Any]) -> Any:
        import cvxpy as cp

        return cp.hstack(vals)

    @staticmethod
    def mul(a: Any, b: Any) -> Any:
        import cvxpy as cp

        return cp.multiply(a, b)

    @staticmethod
    def compare(a: Any, b: Any, op: ast.cmpop) -> Any:
        raise ExprError("comparisons have no convex form")


_CMP = {
    ast.Lt: lambda a, b: a < b,
    ast.LtE: lambda a, b: a <= b,
    ast.Gt: lambda a, b: a > b,
    ast.GtE: lambda a, b: a >= b,
    ast.Eq: lambda a, b: a == b,
    ast.NotEq: lambda a, b: a != b,
}
BACKENDS = {"numpy": _Numpy, "torch": _Torch, "cvxpy": _Cvxpy}


class _Walker:
    """Evaluates a checked tree with one backend.

    ``lookup(name)`` gives a variable's value; ``field(name)`` a per-step field; ``length`` the
    trajectory length (ν level only).
    """

    def __init__(
        self,
        kinds: dict[int, Kind],
        scope: Scope,
        backend: Any,
        lookup: Any,
        field: Any = None,
        length: int | None = None,
        like: Any = None,
    ):
        self.kinds, self.scope, self.b = kinds, scope, backend
        self.lookup, self.field, self.length, self.like = lookup, field, length, like

    def kind(self, node: ast.AST) -> Kind:
        return self.kinds[id(node)]

    def ev(self, node: ast.AST) -> Any:  # noqa: C901 - one branch per node type
        b = self.b
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id in self.scope.params:
                return b.const(self.scope.params[node.id], self.like)
            if node.id in STEP_FIELDS and self.field:
                return self.field(node.id)
            return self.lookup(node.id)
        if isinstance(node, ast.Attribute):
            return self.field(f"info.{node.attr}")
        if isinstance(node, ast.Subscript):
            value = self.ev(node.value)
            if self.scope.trajectory and self.kind(node.value).level == STEP:
                _check_step_index(node, value)
            return b.index(value, node.slice.value)
        if isinstance(node, ast.List):
            return b.const([float(self.ev(e)) for e in node.elts], self.like)
        if isinstance(node, ast.UnaryOp):
            v = self.ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp):
            left, right = self._broadcast(node, [node.left, node.right])
            op = node.op
            if isinstance(op, ast.Add):
                return left + right
            if isinstance(op, ast.Sub):
                return left - right
            if isinstance(op, ast.Mult):
                return b.mul(left, right)
            if isinstance(op, ast.Div):
                return left / right
            if b.name == "cvxpy":
                import cvxpy as cp

                return cp.power(left, right)
            return left**right
        if isinstance(node, ast.Compare):
            vals = self._broadcast(node, [node.left, *node.comparators])
            out = None
            for op, a, c in zip(node.ops, vals[:-1], vals[1:]):
                r = b.compare(a, c, op)
                out = r if out is None else out * r
            return out
        if isinstance(node, ast.Call):
            return self._call(node)
        raise AssertionError(f"unchecked node {type(node).__name__}")

    def _broadcast(self, node: ast.AST, operands: list[ast.AST]) -> list[Any]:
        # A scalar of level ≥ value combined with a vector gets a trailing axis: (..., ) → (..., 1).
        vals = [self.ev(o) for o in operands]
        if self.kind(node).vector:
            vals = [
                self.b.expand(v) if not self.kind(o).vector and self.kind(o).level != CONST else v
                for v, o in zip(vals, operands)
            ]
        return vals

    def _call(self, node: ast.Call) -> Any:
        name = node.func.id
        if name == "length":
            return (
                REDUCERS["length"].numpy(self.length)
                if self.b.name == "numpy"
                else REDUCERS["length"].torch(self.length)
            )
        kinds = [self.kind(a) for a in node.args]
        if self.scope.trajectory and name in REDUCERS and kinds and kinds[0].level == STEP:
            red = REDUCERS[name]
            x = self.ev(node.args[0])
            consts = [float(self.ev(a)) for a in node.args[1:]]
            if not hasattr(x, "shape") or x.shape == () or x.shape[0] != self.length:
                x = self._per_step(x)
            impl = red.numpy if self.b.name == "numpy" else red.torch
            return impl(x, *consts)
        if name == "agents":  # its value is its total; its parts are the per-agent rewards
            return self.ev(node.args[0])
        fn = FUNCTIONS[name]
        impl = getattr(fn, self.b.name)
        if fn.kind == "elementwise":
            return impl(self._as_array(self.ev(node.args[0])))
        if name == "power":
            return impl(self._as_array(self.ev(node.args[0])), float(self.ev(node.args[1])))
        if name == "ggf":
            w = np.asarray(self.ev(node.args[1]), dtype=np.float64)
            if isinstance(w, torch.Tensor):
                w = w.numpy()
            return impl(self.ev(node.args[0]), np.asarray(w, dtype=np.float64))
        vals = [self.ev(a) for a in node.args]
        vec = vals[0] if len(vals) == 1 else self.b.stack(vals)
        return impl(vec)

    def _per_step(self, x: Any) -> Any:
        # a per-step expression that folded to a constant, e.g. sum(1): repeat it T times
        if self.b.name == "numpy":
            return np.full(self.length, float(x))
        return torch.full((self.length,), float(x), dtype=torch.float64)

    def _as_array(self, v: Any) -> Any:
        if isinstance(v, float):
            return np.float64(v) if self.b.name != "torch" else torch.tensor(v, dtype=torch.float64)
        return v


def _check_step_index(node: ast.Subscript, value: Any) -> None:
    # A recorded field is (T, ...): x[i] picks entry i of each step's vector — never step i of
    # a scalar field (a Discrete action is one integer per step).
    shape, i, name = tuple(np.shape(value)), node.slice.value, ast.unparse(node.value)
    if len(shape) < 2:
        raise FieldShapeError(f"{name} is one number per step; {name}[{i}] has no meaning")
    if not -shape[-1] <= i < shape[-1]:
        raise FieldShapeError(
            f"{name}[{i}] is out of range: {name} has {shape[-1]} entries per step"
        )


def _fields_used(tree: ast.Expression) -> set[str]:
    used = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            used.add(f"info.{node.attr}")
        elif isinstance(node, ast.Name) and node.id in STEP_FIELDS:
            used.add(node.id)
    return used


class RhoExpr:
    """The aggregator ρ: an expression over named components and params.

    Example:
        >>> import numpy as np, torch
        >>> rho = RhoExpr("log(tput) - delta * log(delay)", ["tput", "delay"], {"delta": 1.0})
        >>> float(rho.numpy(np.array([np.e ** 2, np.e])))
        1.0
        >>> x = torch.tensor([[np.e ** 2, np.e]], dtype=torch.float64, requires_grad=True)
        >>> rho.torch(x).sum().backward(); x.grad.shape
        torch.Size([1, 2])
    """

    def __init__(
        self,
        source: str,
        names: list[str],
        params: Mapping[str, Any] | None = None,
        vector_name: str = "x",
    ):
        self.source, self.names = source, list(names)
        if vector_name in self.names or vector_name in (params or {}):
            where = "components" if vector_name in self.names else "params"
            raise ExprError(
                f"'{vector_name}' names the vector of every ν component in the aggregator "
                f"(e.g. min({vector_name})); give this {where[:-1]} another name",
                source=f"{where}.{vector_name}",
            )
        clash = next((n for n in self.names if n in (params or {})), None)
        if clash is not None:  # the walker reads params first: the parameter would win
            raise ExprError(
                f"parameter '{clash}' has the name of a ν component; rename one of them",
                source=f"params.{clash}",
            )
        self.scope = Scope(
            variables={n: i for i, n in enumerate(names)},
            vector_name=vector_name,
            size=len(names),
            params=dict(params or {}),
        )
        self.tree, self.kinds = parse(source, self.scope)

    @property
    def dim(self) -> int:
        return len(self.names)

    def _run(self, backend: str, x: Any) -> Any:
        b = BACKENDS[backend]

        def lookup(name: str) -> Any:
            return x if name == self.scope.vector_name else b.index(x, self.scope.variables[name])

        out = _Walker(self.kinds, self.scope, b, lookup, like=x).ev(self.tree.body)
        return out

    def numpy(self, x: np.ndarray) -> np.ndarray:
        """ρ over ``(..., D)`` → ``(...)``, float64."""
        x = np.asarray(x, dtype=np.float64)
        with np.errstate(all="ignore"):
            out = self._run("numpy", x)
        return np.broadcast_to(np.asarray(out, dtype=np.float64), x.shape[:-1])

    def torch(self, x: torch.Tensor) -> torch.Tensor:
        """ρ over ``(..., D)`` → ``(...)``, differentiable."""
        out = self._run("torch", x)
        if not isinstance(out, torch.Tensor):
            out = torch.tensor(out, dtype=x.dtype)
        return out.expand(x.shape[:-1]) if out.dim() == 0 else out

    def cvxpy(self, x: Any) -> Any:
        """ρ as a cvxpy expression of a ``(D,)`` variable (ExprError if not representable)."""
        return self._run("cvxpy", x)


class NuExpr:
    """One ν component: an expression of reducers over a trajectory's per-step fields.

    Example:
        >>> import numpy as np
        >>> nu = NuExpr("discounted_sum(reward, 0.5) + last(info.done_ok)")
        >>> nu.evaluate({"reward": np.array([1.0, 2.0, 4.0]), "info.done_ok": np.array([0, 0, 1])})
        4.0
    """

    def __init__(self, source: str, params: Mapping[str, Any] | None = None):
        self.source = source
        self.scope = Scope(params=dict(params or {}), trajectory=True)
        self.tree, self.kinds = parse(source, self.scope)
        self.fields = _fields_used(self.tree)

    def evaluate(self, trajectory: Mapping[str, np.ndarray], backend: str = "numpy") -> float:
        """ν of one recorded trajectory; ``trajectory`` maps field names to ``(T, ...)`` arrays."""
        b = BACKENDS[backend]
        length = len(next(iter(trajectory.values()))) if trajectory else 0

        def field(name: str) -> Any:
            if name not in trajectory:
                raise MissingFieldError(name, sorted(trajectory))
            v = trajectory[name]
            if backend == "torch":
                return torch.as_tensor(np.asarray(v, dtype=np.float64))
            return np.asarray(v, dtype=np.float64)

        def lookup(name: str) -> Any:
            raise AssertionError(name)

        with np.errstate(all="ignore"):
            out = _Walker(self.kinds, self.scope, b, lookup, field=field, length=length).ev(
                self.tree.body
            )
        if np.ndim(out.detach().numpy() if backend == "torch" else out) != 0:
            # a reducer over a field with several entries per step (a vector reward)
            vector = sorted(
                f for f in self.fields if f in trajectory and np.ndim(trajectory[f]) > 1
            )
            raise FieldShapeError(
                f"'{self.source}' gives {np.shape(out)} numbers, not one: "
                f"{', '.join(vector) or 'a field'} has several entries per step — select one, "
                f"e.g. {(vector or ['reward'])[0]}[0]"
            )
        return float(out)


class StepExpr:
    """A per-step expression over fields (an engineered reward), elementwise over any shape.

    Example:
        >>> import numpy as np
        >>> r = StepExpr("info.progress_delta - 5 * info.crashed")
        >>> r.evaluate({"info.progress_delta": np.array([1.0, 2.0]),
        ...             "info.crashed": np.array([0, 1])})
        array([ 1., -3.])
    """

    def __init__(self, source: str, params: Mapping[str, Any] | None = None):
        self.source = source
        self.scope = Scope(params=dict(params or {}), step_only=True)
        self.tree, self.kinds = parse(source, self.scope)
        self.fields = _fields_used(self.tree)

    def evaluate(self, fields: Mapping[str, np.ndarray]) -> np.ndarray:
        def field(name: str) -> Any:
            if name not in fields:
                raise MissingFieldError(name, sorted(fields))
            return np.asarray(fields[name], dtype=np.float64)

        def lookup(name: str) -> Any:
            raise AssertionError(name)

        shape = np.shape(next(iter(fields.values()))) if fields else ()
        out = _Walker(self.kinds, self.scope, _Numpy, lookup, field=field).ev(self.tree.body)
        return np.broadcast_to(np.asarray(out, dtype=np.float64), shape[:1] or ()).copy()


#: a per-step expression compiled for one step: the step's fields → its value
StepFunction = Any


def step_function(node: ast.AST, kinds: dict[int, Kind], scope: Scope) -> StepFunction | None:
    """A scalar per-step expression of a checked tree compiled once into nested closures
    over one step's fields: ``fn(fields) -> float``, where ``fields`` maps ``obs``,
    ``action`` (1-D float64 arrays, or a scalar for a Discrete action), ``reward``,
    ``terminated``, ``truncated`` and ``info.<key>`` (float64 scalars, or a 1-D array for a
    vector reward) to that step's values. The numbers are the numpy walker's on the same
    fields (the same float64 operations in the same order), without walking the tree at every
    step. None where the expression holds a node this compiler leaves to the walker (a vector
    value, an aggregate, a list): evaluate it with the walker.

    Example:
        >>> import numpy as np
        >>> nu = NuExpr("sum(2 * obs[1] - abs(action[0]) * (reward > 0))")
        >>> fn = step_function(nu.tree.body.args[0], nu.kinds, nu.scope)
        >>> float(fn({"obs": np.array([0.0, 1.5]), "action": np.array([-0.5]),
        ...           "reward": np.float64(1.0)}))
        2.5
    """
    try:
        return _closure(node, kinds, scope)
    except _NotCompiled:
        return None


class _NotCompiled(Exception):
    """A node :func:`step_function` leaves to the walker."""


def _closure(node: ast.AST, kinds: dict[int, Kind], scope: Scope) -> StepFunction:  # noqa: C901
    if kinds[id(node)].vector:
        raise _NotCompiled
    if isinstance(node, ast.Constant):
        value = float(node.value)
        return lambda f: value
    if isinstance(node, ast.Name):
        if node.id in scope.params:
            param = scope.params[node.id]
            if isinstance(param, list):
                raise _NotCompiled
            value = float(param)
            return lambda f: value
        if node.id in STEP_FIELDS:
            name = node.id
            return lambda f: f[name]
        raise _NotCompiled
    if isinstance(node, ast.Attribute):
        key = f"info.{node.attr}"
        return lambda f: f[key]
    if isinstance(node, ast.Subscript):
        if not isinstance(node.value, (ast.Name, ast.Attribute)):
            raise _NotCompiled
        inner = _field_closure(node.value, scope)
        i = node.slice.value
        return lambda f: inner(f)[i]
    if isinstance(node, ast.UnaryOp):
        operand = _closure(node.operand, kinds, scope)
        if isinstance(node.op, ast.USub):
            return lambda f: -operand(f)
        return operand
    if isinstance(node, ast.BinOp):
        a, b = _closure(node.left, kinds, scope), _closure(node.right, kinds, scope)
        op = node.op
        if isinstance(op, ast.Add):
            return lambda f: a(f) + b(f)
        if isinstance(op, ast.Sub):
            return lambda f: a(f) - b(f)
        if isinstance(op, ast.Mult):
            return lambda f: a(f) * b(f)
        if isinstance(op, ast.Div):
            return lambda f: a(f) / b(f)
        return lambda f: a(f) ** b(f)
    if isinstance(node, ast.Compare):
        operands = [_closure(o, kinds, scope) for o in [node.left, *node.comparators]]
        tests = [_CMP[type(op)] for op in node.ops]

        def compare(f: Mapping[str, Any]) -> float:
            vals = [o(f) for o in operands]
            out = 1.0
            for test, x, y in zip(tests, vals[:-1], vals[1:]):
                out = out * float(test(x, y))
            return out

        return compare
    if isinstance(node, ast.Call):
        name = node.func.id
        if name == "agents":  # agents(total, parts) is total
            return _closure(node.args[0], kinds, scope)
        fn = FUNCTIONS.get(name)
        if fn is None or name in REDUCERS or not (fn.kind == "elementwise" or name == "power"):
            raise _NotCompiled
        arg = _closure(node.args[0], kinds, scope)
        impl = fn.numpy
        if name == "power":
            exponent = _closure(node.args[1], kinds, scope)
            return lambda f: impl(np.float64(arg(f)), float(exponent(f)))
        return lambda f: impl(np.float64(arg(f)))
    raise _NotCompiled


def _field_closure(node: ast.AST, scope: Scope) -> StepFunction:
    """A field read whole (the value a subscript indexes)."""
    if isinstance(node, ast.Attribute):
        key = f"info.{node.attr}"
        return lambda f: f[key]
    if node.id in STEP_FIELDS:
        name = node.id
        return lambda f: f[name]
    raise _NotCompiled
