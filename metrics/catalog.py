"""Ready-made metrics: every instance of the paper's framework table and every experiment domain.

Each entry is a function of its parameters returning a :class:`MetricDef` (ν components as
expressions, ρ as an expression, and the params they use). A spec names one with
``metric.catalog: NAME`` and may override its ``params``, ``components`` or ``aggregator``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class MetricDef:
    name: str
    doc: str
    components: dict[str, str]
    aggregator: str
    params: dict[str, Any] = field(default_factory=dict)


MAX_DIM = 1024  # as metricwrap.spec.MAX_DIM: a 10⁸-objective metric is a typo


def _discount(gamma: Any) -> float:
    """A catalog discount γ: a number in (0, 1] (γ < 0 flips the sign of every other step,
    γ = 0 keeps the first reward only)."""
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) or not 0 < gamma <= 1:
        raise ValueError(f"gamma must be a number in (0, 1]; got {gamma!r}")
    return float(gamma)


def _dim(dim: Any) -> int:
    """A catalog ``dim``: an integer from 1 to MAX_DIM (a float or 10⁸ is refused, not built)."""
    if isinstance(dim, bool) or not isinstance(dim, int) or not 1 <= dim <= MAX_DIM:
        raise ValueError(f"dim must be an integer from 1 to {MAX_DIM}; got {dim!r}")
    return dim


def _objectives(source: str, dim: int, gamma_name: str = "gamma") -> dict[str, str]:
    dim = _dim(dim)
    return {f"return_{i}": f"discounted_sum({source}[{i}], {gamma_name})" for i in range(dim)}


def standard_rl(gamma: float = 0.99) -> MetricDef:
    """Standard RL: ν = Σ_t γ^t r_t, ρ = identity."""
    return MetricDef(
        "standard_rl",
        standard_rl.__doc__,
        {"ret": "discounted_sum(reward, gamma)"},
        "ret",
        {"gamma": _discount(gamma)},
    )


def fairness(
    dim: int = 2,
    source: str = "info.vector_reward",
    gamma: float = 0.99,
    weights: list[float] | None = None,
) -> MetricDef:
    """Fairness (Siddique et al.): ν = vector discounted return, ρ = generalised Gini welfare
    GGF_w with non-increasing weights (default w_i = 2^-i, normalised)."""
    w = weights or [2.0**-i for i in range(_dim(dim))]
    if len(w) != dim or any(not 0 <= wi < float("inf") for wi in w) or sum(w) <= 0:
        raise ValueError(
            f"weights must be {dim} (dim) non-negative finite numbers, not all 0; got {w!r}"
        )
    total = sum(w)
    w = [wi / total for wi in w]
    return MetricDef(
        "fairness",
        fairness.__doc__,
        _objectives(source, dim),
        "ggf(x, weights)",
        {"gamma": _discount(gamma), "weights": w},
    )


def risk_sensitive(beta: float = -0.1, gamma: float = 0.99) -> MetricDef:
    """Risk-sensitive (Fei et al.): ν = exp(β·Σ_t γ^t r_t), ρ = (1/β)·log(x), the entropic risk
    (1/β)·log E[exp(β·return)]; β < 0 is risk-averse."""
    if beta == 0:
        raise ValueError("beta must not be 0 (ρ divides by β; β → 0 is standard_rl)")
    return MetricDef(
        "risk_sensitive",
        risk_sensitive.__doc__,
        {"exp_return": "exp(beta * discounted_sum(reward, gamma))"},
        "log(exp_return) / beta",
        {"beta": beta, "gamma": _discount(gamma)},
    )


def concave_utility(
    dim: int = 2, source: str = "info.vector_reward", gamma: float = 0.99, shift: float = 1.0
) -> MetricDef:
    """Concave utility of the vector return (Cheung): ν = vector return, ρ = Σ_i log(x_i + c)
    (proportional fairness of the objectives; concave)."""
    return MetricDef(
        "concave_utility",
        concave_utility.__doc__,
        _objectives(source, dim),
        "sum(log(x + shift))",
        {"gamma": _discount(gamma), "shift": shift},
    )


def expected_utility(
    dim: int = 2, source: str = "info.vector_reward", gamma: float = 0.99
) -> MetricDef:
    """Expected utility (Roijers et al.): ν = u(vector return) with u = min over objectives,
    ρ = identity."""
    returns = ", ".join(f"discounted_sum({source}[{i}], gamma)" for i in range(_dim(dim)))
    return MetricDef(
        "expected_utility",
        expected_utility.__doc__,
        {"utility": f"min({returns})"},
        "utility",
        {"gamma": _discount(gamma)},
    )


def networking(delta: float = 1.0) -> MetricDef:
    """Networking (Iroko, Copa): ρ = log(throughput) − δ·log(delay); throughput = bytes
    delivered over the delivery time (Mbit/s), delay = mean per-byte delay (ms). Reads the info
    fields bytes_delivered, delay_bytes (Σ bytes × their delay, byte·s) and interval_s."""
    return MetricDef(
        "networking",
        networking.__doc__,
        {
            "throughput": "8e-6 * sum(info.bytes_delivered) / (length() * last(info.interval_s))",
            "delay": "1000 * sum(info.delay_bytes) / max(sum(info.bytes_delivered), 1)",
        },
        "log(throughput) - delta * log(delay)",
        {"delta": delta},
    )


def driving(
    max_steps: float = 600.0, alpha: float = 0.4, beta: float = 0.1, gamma: float = 0.5
) -> MetricDef:
    """DAI-2020 driving score: α·A·(1 − B/B_max) + β·(1 − C/W_road) + γ·D/L_route, with
    A = route completed without crash or leaving the road, B = steps taken, C/W_road = mean
    distance to the lane centre over half the road width, D/L_route = distance along the route
    over its length."""
    return MetricDef(
        "driving",
        driving.__doc__,
        {
            "safe": "last(info.lap_complete) * (1 - any(info.crashed)) * all(info.on_road)",
            "time": "length()",
            "lane": "mean(info.lane_offset) / last(info.half_road_width)",
            "distance": "last(info.progress) / last(info.route_length)",
        },
        "alpha * safe * (1 - time / max_steps) + beta * (1 - lane) + gamma * distance",
        {"max_steps": max_steps, "alpha": alpha, "beta": beta, "gamma": gamma},
    )


def sharpe(gamma: float = 0.99) -> MetricDef:
    """Sharpe ratio of the return: ν = (R, R²), ρ = E[R] / sqrt(E[R²] − E[R]²)."""
    return MetricDef(
        "sharpe",
        sharpe.__doc__,
        {"ret": "discounted_sum(reward, gamma)", "ret_sq": "square(discounted_sum(reward, gamma))"},
        "ret / sqrt(ret_sq - square(ret))",
        {"gamma": _discount(gamma)},
    )


CATALOG: dict[str, Callable[..., MetricDef]] = {
    f.__name__: f
    for f in [
        standard_rl,
        fairness,
        risk_sensitive,
        concave_utility,
        expected_utility,
        networking,
        driving,
        sharpe,
    ]
}


def get(name: str, **params: Any) -> MetricDef:
    """A catalog entry by name, with its parameters.

    Example:
        >>> get("networking", delta=0.5).aggregator
        'log(throughput) - delta * log(delay)'
    """
    if name not in CATALOG:
        raise KeyError(f"unknown catalog metric '{name}' (known: {', '.join(CATALOG)})")
    return CATALOG[name](**params)
