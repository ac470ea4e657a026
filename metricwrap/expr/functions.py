"""The function and reducer tables of the expression language.

Each function is a triple of implementations — numpy (evaluation), torch (batched and
differentiable: ρ̂ and the chain-rule advantage need gradients) and cvxpy (curvature by DCP
analysis) — so that one parsed expression compiles to all three.

Shapes: in numpy/torch a scalar value has shape ``(...)`` (any batch dims) and a vector value
``(..., k)``; in cvxpy a scalar has shape ``()`` and a vector ``(k,)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

Impl = Callable[..., Any]


def _np_logsumexp(v: np.ndarray) -> np.ndarray:
    m = np.max(v, axis=-1, keepdims=True)
    return (m + np.log(np.sum(np.exp(v - m), axis=-1, keepdims=True)))[..., 0]


def _ggf_np(v: np.ndarray, w: np.ndarray) -> np.ndarray:
    # GGF_w(x) = Σ_i w_i · x_(i), x_(1) ≤ ... ≤ x_(n): the weights in the order given
    return np.sort(v, axis=-1) @ w


def _ggf_torch(v: torch.Tensor, w: np.ndarray) -> torch.Tensor:
    return torch.sort(v, dim=-1).values @ torch.as_tensor(w, dtype=v.dtype)


def _ggf_cvxpy(v: Any, w: np.ndarray) -> Any:
    # Abel summation: Σ_i w_i x_(i) = Σ_k (w_k − w_{k+1}) · S_k(x), S_k = sum of the k smallest,
    # w_{n+1} = 0. Concave (certified) exactly when w is non-increasing, and the weight order
    # is kept (cvxpy's dotsort would silently re-sort w). S_n is written as cp.sum: cvxpy 1.9.3's
    # sum_smallest(x, n) crashes at solve time when x has a value.
    import cvxpy as cp

    n = len(w)
    total = 0
    for k in range(1, n + 1):
        coef = float(w[k - 1] - (w[k] if k < n else 0.0))
        if coef == 0.0:
            continue
        s_k = cp.sum(v) if k == n else cp.sum_smallest(v, k)
        total = total + coef * s_k
    return total


def _agents_total(total: Any, parts: Any = None) -> Any:
    # agents(total, parts) is total wherever it is evaluated; its parts are read only by the
    # per-agent rewards (metricwrap.expr.agents)
    return total


@dataclass(frozen=True)
class Function:
    """A function of the language.

    ``kind``: ``"elementwise"`` (scalar or vector in, same kind out), ``"aggregate"`` (one vector
    or several scalars in, scalar out; over time when given a per-step argument, see
    :data:`REDUCERS`), or ``"special"`` (its own argument rules).
    """

    name: str
    signature: str
    doc: str
    kind: str
    numpy: Impl
    torch: Impl
    cvxpy: Impl


def _cp(name: str) -> Impl:
    def build(*args: Any) -> Any:
        import cvxpy as cp

        return getattr(cp, name)(*args)

    return build


def _no_convex_form(name: str) -> Impl:
    def build(*args: Any) -> Any:
        from ..errors import ExprError

        raise ExprError(f"{name}() has no convex form (curvature unknown)")

    return build


def _cp_mean(v: Any) -> Any:
    import cvxpy as cp

    return cp.sum(v) / v.shape[0]


FUNCTIONS: dict[str, Function] = {
    f.name: f
    for f in [
        Function(
            "log", "log(x)", "natural logarithm", "elementwise", np.log, torch.log, _cp("log")
        ),
        Function("exp", "exp(x)", "exponential", "elementwise", np.exp, torch.exp, _cp("exp")),
        Function("sqrt", "sqrt(x)", "square root", "elementwise", np.sqrt, torch.sqrt, _cp("sqrt")),
        Function("abs", "abs(x)", "absolute value", "elementwise", np.abs, torch.abs, _cp("abs")),
        Function(
            "square", "square(x)", "x²", "elementwise", np.square, torch.square, _cp("square")
        ),
        Function(
            "cos",
            "cos(x)",
            "cosine (no curvature certificate)",
            "elementwise",
            np.cos,
            torch.cos,
            _no_convex_form("cos"),
        ),
        Function(
            "sin",
            "sin(x)",
            "sine (no curvature certificate)",
            "elementwise",
            np.sin,
            torch.sin,
            _no_convex_form("sin"),
        ),
        Function(
            "tanh",
            "tanh(x)",
            "hyperbolic tangent (no curvature certificate)",
            "elementwise",
            np.tanh,
            torch.tanh,
            _no_convex_form("tanh"),
        ),
        Function(
            "power",
            "power(x, p)",
            "x to a constant power p",
            "special",
            np.power,
            torch.pow,
            _cp("power"),
        ),
        Function(
            "min",
            "min(x) | min(a, b, ...)",
            "smallest component (over time inside a ν component)",
            "aggregate",
            lambda v: np.min(v, axis=-1),
            lambda v: torch.amin(v, dim=-1),
            _cp("min"),
        ),
        Function(
            "max",
            "max(x) | max(a, b, ...)",
            "largest component (over time inside a ν component)",
            "aggregate",
            lambda v: np.max(v, axis=-1),
            lambda v: torch.amax(v, dim=-1),
            _cp("max"),
        ),
        Function(
            "sum",
            "sum(x) | sum(a, b, ...)",
            "sum of the components (over time inside a ν component)",
            "aggregate",
            lambda v: np.sum(v, axis=-1),
            lambda v: torch.sum(v, dim=-1),
            _cp("sum"),
        ),
        Function(
            "mean",
            "mean(x) | mean(a, b, ...)",
            "mean of the components (over time inside a ν component)",
            "aggregate",
            lambda v: np.mean(v, axis=-1),
            lambda v: torch.mean(v, dim=-1),
            _cp_mean,
        ),
        Function(
            "log_sum_exp",
            "log_sum_exp(x) | log_sum_exp(a, b, ...)",
            "log Σ exp(x_i), a smooth maximum",
            "aggregate",
            _np_logsumexp,
            lambda v: torch.logsumexp(v, dim=-1),
            _cp("log_sum_exp"),
        ),
        Function(
            "geo_mean",
            "geo_mean(x) | geo_mean(a, b, ...)",
            "geometric mean (Π x_i)^(1/n) of positive components",
            "aggregate",
            lambda v: np.exp(np.mean(np.log(v), axis=-1)),
            lambda v: torch.exp(torch.mean(torch.log(v), dim=-1)),
            _cp("geo_mean"),
        ),
        Function(
            "agents",
            "agents(total, parts)",
            "a per-step total split over agents: its value is total; parts (an info field of "
            "one entry per agent, summing to total) gives each agent its own term of the "
            "component under agent.params.per_agent",
            "special",
            _agents_total,
            _agents_total,
            _agents_total,
        ),
        Function(
            "ggf",
            "ggf(x, weights)",
            "generalised Gini welfare Σ_i w_i·x_(i), values sorted smallest first, "
            "weights in the order given (concave iff non-increasing)",
            "special",
            _ggf_np,
            _ggf_torch,
            _ggf_cvxpy,
        ),
    ]
}


@dataclass(frozen=True)
class Reducer:
    """A reducer of a recorded trajectory's per-step values, shape ``(T,)`` or ``(T, k)`` →
    ``()`` or ``(k,)``. ``params`` names its constant arguments after the per-step one."""

    name: str
    signature: str
    doc: str
    numpy: Impl
    torch: Impl
    params: tuple[str, ...] = ()


def _discounted_np(x: np.ndarray, gamma: float) -> np.ndarray:
    # Σ_t γ^t x_t
    disc = gamma ** np.arange(x.shape[0], dtype=np.float64)
    return np.tensordot(disc, x, axes=(0, 0))


def _discounted_torch(x: torch.Tensor, gamma: float) -> torch.Tensor:
    disc = gamma ** torch.arange(x.shape[0], dtype=x.dtype)
    return torch.tensordot(disc, x, dims=([0], [0]))


def _empty_guard(fn: Impl) -> Impl:
    def reduce(x: Any) -> Any:
        if x.shape[0] == 0:
            raise ValueError("cannot reduce an empty trajectory")
        return fn(x)

    return reduce


REDUCERS: dict[str, Reducer] = {
    r.name: r
    for r in [
        Reducer(
            "discounted_sum",
            "discounted_sum(x, gamma)",
            "Σ_t γ^t x_t over the trajectory",
            _discounted_np,
            _discounted_torch,
            ("gamma",),
        ),
        Reducer("sum", "sum(x)", "Σ_t x_t", lambda x: x.sum(0), lambda x: x.sum(0)),
        Reducer(
            "mean",
            "mean(x)",
            "mean over time steps",
            _empty_guard(lambda x: x.mean(0)),
            _empty_guard(lambda x: x.mean(0)),
        ),
        Reducer(
            "max",
            "max(x)",
            "largest value over time",
            _empty_guard(lambda x: x.max(0)),
            _empty_guard(lambda x: x.amax(0)),
        ),
        Reducer(
            "min",
            "min(x)",
            "smallest value over time",
            _empty_guard(lambda x: x.min(0)),
            _empty_guard(lambda x: x.amin(0)),
        ),
        Reducer(
            "first",
            "first(x)",
            "value at the first step",
            _empty_guard(lambda x: x[0]),
            _empty_guard(lambda x: x[0]),
        ),
        Reducer(
            "last",
            "last(x)",
            "value at the last step",
            _empty_guard(lambda x: x[-1]),
            _empty_guard(lambda x: x[-1]),
        ),
        Reducer(
            "any",
            "any(x)",
            "1 if x ≠ 0 at some step, else 0",
            lambda x: (x != 0).any(0).astype(np.float64),
            lambda x: (x != 0).any(0).to(torch.float64),
        ),
        Reducer(
            "all",
            "all(x)",
            "1 if x ≠ 0 at every step, else 0",
            lambda x: (x != 0).all(0).astype(np.float64),
            lambda x: (x != 0).all(0).to(torch.float64),
        ),
        Reducer(
            "std",
            "std(x)",
            "population standard deviation over time",
            _empty_guard(lambda x: x.std(0)),
            _empty_guard(lambda x: x.std(0, correction=0)),
        ),
        Reducer(
            "length",
            "length()",
            "number of steps in the trajectory",
            lambda n: np.float64(n),
            lambda n: torch.tensor(float(n), dtype=torch.float64),
        ),
    ]
}

#: Per-step fields of a recorded trajectory that a ν component may reduce.
FIELDS: dict[str, str] = {
    "reward": "the env's own reward r_{t+1}, shape (T,); a vector-reward env's (MO-Gymnasium, "
    "`reward_space`) is (T, k): reward[i] selects component i",
    "obs": "observation s_t, shape (T, obs_dim); index with obs[i]",
    "next_obs": "observation s_{t+1} the step returned, shape (T, obs_dim); its last row is the "
    "true final observation s_T",
    "action": "action a_t as sent to the env, shape (T, act_dim); index with action[i]",
    "terminated": "1 at the step where the episode terminated, else 0",
    "truncated": "1 at the step where the episode was truncated, else 0",
    "info.<key>": "the env's info[key] at each step (numbers or bools), shape (T,) or (T, k)",
}

#: The per-step fields read by a bare name (``info.<key>`` is read by attribute).
STEP_FIELDS: tuple[str, ...] = tuple(f for f in FIELDS if "." not in f)
