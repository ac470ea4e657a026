"""Reference controllers for ``IrokoEnv`` and the paper's metric to score them.

Interface: a controller has ``reset(env)``, called after every ``env.reset``, and
``act(env) -> (H,) float32`` action, called before every step. It reads what it needs from
``env.unwrapped``: ``flows`` ``(F, 2)``, ``routing`` ``(F, L)``, ``host_num_flows`` ``(H,)``,
``sim.base_delay`` ``(F,)`` and, after a step, ``last_result`` (``sim.StepResult``).

All rates are fractions of the (common) link capacity. A host's rate is split evenly over its
flows, so host rates ``x`` load the links linearly: ``load = A x`` with
``A[l, h]`` = share of host ``h``'s traffic that crosses link ``l`` (``host_link_matrix``).

* ``OracleController`` — maximises the paper's metric log(throughput) − δ·log(delay) over
  allocations that build no queue (``A x ≤ 1``): throughput ∝ Σ x, delay = Σ_h x_h·d_h / Σ x
  with ``d_h`` the mean fixed delay of ``h``'s paths. Queues only add delay, and the delivered
  rates under overload are themselves feasible, so this is the optimum among even-split
  senders (a queue-building policy could shift shares between one host's flows, at the cost of
  queueing delay). Solved by the concave–convex procedure from the max-throughput LP.
* ``ProportionalFairController`` — maximise Σ_h log x_h subject to ``A x ≤ 1``.
* ``MaxMinFairController`` — progressive filling (raise all rates together, freeze the hosts
  of each link that fills).
* ``AIMDController`` — TCP-like, per host: halve on a loss of one of its flows or a queue above
  ``mark_fraction`` on its paths (an ECN mark), else add ``alpha``.
* ``DCTCPController`` — DCTCP-like (RFC 8257), per host: an EWMA α of the fraction of its
  traffic that crossed a marked port; cut by (1 − α/2) on a mark, halve on a loss, else add.
* ``UniformController`` — every host at full rate.
"""

from __future__ import annotations

import math
from typing import Any

import cvxpy as cp
import numpy as np

from metricwrap.envs.iroko.env import IrokoEnv

# Interior-point defaults (1e-8 on the objective) leave about 1e-5 in the rates; 1e-11 is
# past what Clarabel reaches reliably.
SOLVER = {"solver": cp.CLARABEL, "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


def host_link_matrix(env) -> np.ndarray:
    """``(L, H)`` share of each host's rate crossing each link: ``A = Rᵀ · S / n``."""
    env = env.unwrapped
    src = env.flows[:, 0]
    share = np.zeros((len(src), env.num_hosts))
    share[np.arange(len(src)), src] = 1.0 / env.host_num_flows[src]
    return env.routing.T @ share


class Controller:
    """Base: override ``act``; ``reset`` may precompute from the episode's flows."""

    def reset(self, env) -> None:
        return None

    def act(self, env) -> np.ndarray:
        raise NotImplementedError


class StaticController(Controller):
    """A fixed allocation per episode: ``solve(A, active, low) -> (H,)`` rates."""

    def reset(self, env) -> None:
        env = env.unwrapped
        active = env.host_num_flows > 0
        rates = np.ones(env.num_hosts)
        rates[active] = self.solve(env, host_link_matrix(env)[:, active], active)
        # Round down into float32 (the action dtype) so the cast cannot overload a link.
        rounded = rates.astype(np.float32)
        self.rates = np.where(rounded > rates, np.nextafter(rounded, np.float32(0)), rounded)

    def solve(self, env, a: np.ndarray, active: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def act(self, env) -> np.ndarray:
        return self.rates


class UniformController(Controller):
    """Every host at full rate (greedy senders with no control)."""

    def act(self, env) -> np.ndarray:
        return np.ones(env.unwrapped.num_hosts, dtype=np.float32)


class ProportionalFairController(StaticController):
    """max Σ_h log x_h  s.t.  A x ≤ 1,  low ≤ x ≤ 1 (cvxpy)."""

    def solve(self, env, a, active):
        return proportional_fair(a, float(env.action_space.low[0]))


def proportional_fair(a: np.ndarray, low: float = 0.0) -> np.ndarray:
    """``(H,)`` maximiser of Σ_h log x_h subject to ``a @ x ≤ 1``, ``low ≤ x ≤ 1``."""
    x = cp.Variable(a.shape[1])
    problem = cp.Problem(cp.Maximize(cp.sum(cp.log(x))), [_rows(a) @ x <= 1, x >= low, x <= 1])
    problem.solve(**SOLVER)
    return _feasible(x.value, a, low)


class MaxMinFairController(StaticController):
    """Progressive filling: the max-min fair host rates for even-split hosts."""

    def solve(self, env, a, active):
        return max_min_fair(a)


def max_min_fair(a: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Max-min fair ``x`` for ``A x ≤ 1``, ``x ≤ 1`` (``a``: ``(L, H)``), by progressive filling.

    All unfrozen rates rise by the largest common ``t`` that keeps every link within capacity;
    the hosts crossing the links that fill, and those reaching 1, freeze. At most ``H`` rounds.
    """
    x = np.zeros(a.shape[1])
    frozen = np.zeros(a.shape[1], dtype=bool)
    while not frozen.all():
        growth = a[:, ~frozen].sum(axis=1)  # (L,) load added per unit of t
        slack = 1.0 - a @ x
        rising = growth > tol
        t = min(np.min(slack[rising] / growth[rising], initial=np.inf), np.min(1.0 - x[~frozen]))
        x[~frozen] += t
        full = rising & (1.0 - a @ x <= tol * (1.0 + growth))
        frozen |= (a[full] > 0).any(axis=0) | (x >= 1.0 - tol)
    return x


class OracleController(StaticController):
    """The zero-queue allocation that maximises log(throughput) − δ·log(delay)."""

    def __init__(self, delta: float = 1.0):
        self.delta = delta

    def solve(self, env, a, active):
        src, num = env.flows[:, 0], env.host_num_flows
        d = np.bincount(src, env.sim.base_delay, env.num_hosts)[active] / num[active]
        return oracle_rates(a, d, float(env.action_space.low[0]), self.delta)


def oracle_rates(
    a: np.ndarray, d: np.ndarray, low: float = 0.0, delta: float = 1.0, iterations: int = 50
) -> np.ndarray:
    """``(H,)`` maximiser of f(x) = (1 + δ)·log(Σ x) − δ·log(d·x) over ``a @ x ≤ 1``, bounds.

    ``d``: ``(H,)`` mean fixed delay of each host's paths. The first term of f is concave, the
    second convex; the concave–convex procedure replaces log(d·x) by its tangent at the current
    ``D_k`` (log D ≤ log D_k + D/D_k − 1), so no step decreases f. It starts from the
    max-throughput LP solution.
    """
    x = cp.Variable(a.shape[1])
    limits = [_rows(a) @ x <= 1, x >= low, x <= 1]
    cp.Problem(cp.Maximize(cp.sum(x)), limits).solve(**SOLVER)
    best = _feasible(x.value, a, low)
    inv_d = cp.Parameter(nonneg=True)
    step = cp.Problem(
        cp.Maximize((1 + delta) * cp.log(cp.sum(x)) - delta * inv_d * (d @ x)), limits
    )

    def objective(v):
        return (1 + delta) * math.log(v.sum()) - delta * math.log(d @ v)

    for _ in range(iterations):
        inv_d.value = 1.0 / float(d @ best)
        step.solve(**SOLVER)
        candidate = _feasible(x.value, a, low)
        if objective(candidate) <= objective(best) + 1e-12:
            break
        best = candidate
    return best


class AIMDController(Controller):
    """TCP-like additive increase, multiplicative decrease per host.

    Each step a host halves its rate (``beta``) if one of its flows lost bytes in the last
    interval or crossed a port whose backlog exceeds ``mark_fraction`` of the queue (an ECN
    mark); otherwise it adds ``alpha`` (fraction of capacity per interval).
    """

    def __init__(
        self,
        alpha: float = 0.02,
        beta: float = 0.5,
        mark_fraction: float = 0.05,
        initial: float = 0.1,
    ):
        self.alpha, self.beta, self.mark_fraction, self.initial = (
            alpha,
            beta,
            mark_fraction,
            initial,
        )

    def reset(self, env) -> None:
        self.rates = np.full(env.unwrapped.num_hosts, self.initial)

    def act(self, env) -> np.ndarray:
        env = env.unwrapped
        res = env.last_result
        if res is not None:
            lost = res.flow_dropped > 1e-9 * (res.flow_sent + 1.0)
            marked_ports = res.backlog > self.mark_fraction * env.queue_bytes
            marked = env.routing[:, : env.num_ports] @ marked_ports > 0
            signal = np.bincount(env.flows[:, 0], lost | marked, env.num_hosts) > 0
            self.rates = np.where(signal, self.rates * self.beta, self.rates + self.alpha)
            self.rates = np.clip(self.rates, env.action_space.low, env.action_space.high)
        return self.rates.astype(np.float32)


class DCTCPController(Controller):
    """DCTCP-style congestion control per host (RFC 8257), on the interval as its window.

    A port marks (ECN) while its backlog at the end of the interval exceeds
    K = ``mark_fraction`` · queue size. After each interval, for each host h:

        F_h = Σ_{f of h, path marked} sent_f / Σ_{f of h} sent_f    (fraction of its traffic
                                                                     that crossed a mark)
        α_h ← (1 − g)·α_h + g·F_h                                   (g = 1/16, RFC 8257)
        r_h ← r_h / 2             if one of h's flows lost bytes
              r_h · (1 − α_h/2)   else if F_h > 0
              r_h + ``increase``  otherwise

    clipped to the action bounds. α starts at ``initial_alpha`` (1, as RFC 8257 initialises
    DCTCP.Alpha), so a mark early in an episode cuts as hard as a loss, and ever less as
    α decays over unmarked intervals. A host that sent nothing counts its flows instead of
    bytes. Hosts with no flows see F = 0 and only add.
    """

    def __init__(
        self,
        increase: float = 0.02,
        g: float = 1.0 / 16.0,
        mark_fraction: float = 0.05,
        initial: float = 0.1,
        initial_alpha: float = 1.0,
    ):
        if not 0.0 < g <= 1.0:
            raise ValueError(f"DCTCPController: g={g!r} must be in (0, 1] (RFC 8257: 1/16)")
        self.increase, self.g, self.mark_fraction = increase, g, mark_fraction
        self.initial, self.initial_alpha = initial, initial_alpha

    def reset(self, env) -> None:
        num_hosts = env.unwrapped.num_hosts
        self.rates = np.full(num_hosts, self.initial)
        self.alpha = np.full(num_hosts, self.initial_alpha)

    def act(self, env) -> np.ndarray:
        env = env.unwrapped
        res = env.last_result
        if res is not None:
            src, h = env.flows[:, 0], env.num_hosts
            lost = np.bincount(src, res.flow_dropped > 1e-9 * (res.flow_sent + 1.0), h) > 0
            marked_ports = res.backlog > self.mark_fraction * env.queue_bytes
            marked = env.routing[:, : env.num_ports] @ marked_ports > 0  # (F,) path marked
            sent = np.bincount(src, res.flow_sent, h)
            weight = np.where(sent[src] > 0, res.flow_sent, 1.0)  # bytes, else flows
            total = np.bincount(src, weight, h)
            fraction = np.bincount(src, weight * marked, h) / np.maximum(total, 1e-300)
            # α ← (1 − g)·α + g·F
            self.alpha = (1.0 - self.g) * self.alpha + self.g * fraction
            signal = lost | (fraction > 0)
            cut = np.where(lost, 0.5, 1.0 - self.alpha / 2.0)  # a loss halves, a mark cuts α/2
            self.rates = np.where(signal, self.rates * cut, self.rates + self.increase)
            self.rates = np.clip(self.rates, env.action_space.low, env.action_space.high)
        return self.rates.astype(np.float32)


def evaluate_controller(
    env_kwargs: dict[str, Any],
    controller: Controller,
    episodes: int = 1,
    seed: int = 0,
    delta: float = 1.0,
) -> dict[str, Any]:
    """Run ``controller`` for whole episodes and score the paper's metric.

    Per episode ν = (bytes delivered, duration = steps · interval_s, delay byte·seconds).
    ρ of the mean ν: throughput = mean bytes / mean duration (bytes/s), delay = mean delay
    byte·seconds / mean bytes (s), metric = log(throughput) − δ·log(delay).
    Episode ``i`` resets with seed ``seed + i``.

    Returns:
        ``{"metric", "throughput", "delay", "delta", "episodes"}``; ``episodes`` lists each
        episode's ν and its own metric.
    """
    env = IrokoEnv(**env_kwargs)
    rows = []
    for i in range(episodes):
        env.reset(seed=seed + i)
        controller.reset(env)
        row = {"bytes_delivered": 0.0, "duration_s": 0.0, "delay_bytes": 0.0, "bytes_dropped": 0.0}
        truncated = False
        while not truncated:
            _, _, _, truncated, info = env.step(controller.act(env))
            row["bytes_delivered"] += info["bytes_delivered"]
            row["duration_s"] += info["interval_s"]
            row["delay_bytes"] += info["delay_bytes"]
            row["bytes_dropped"] += info["bytes_dropped"]
        row.update(_metric(row["bytes_delivered"], row["duration_s"], row["delay_bytes"], delta))
        rows.append(row)
    mean = {
        k: float(np.mean([r[k] for r in rows]))
        for k in ("bytes_delivered", "duration_s", "delay_bytes")
    }
    result = _metric(mean["bytes_delivered"], mean["duration_s"], mean["delay_bytes"], delta)
    return {**result, "delta": delta, "episodes": rows}


def _metric(delivered: float, duration: float, delay_bytes: float, delta: float) -> dict:
    throughput = delivered / duration
    delay = delay_bytes / delivered
    return {
        "throughput": throughput,
        "delay": delay,
        "metric": math.log(throughput) - delta * math.log(delay),
    }


def _rows(a: np.ndarray) -> np.ndarray:
    """The distinct non-empty rows of ``a``: repeated constraints upset interior-point solvers."""
    return np.unique(a[a.any(axis=1)], axis=0)


def _feasible(x: np.ndarray, a: np.ndarray, low: float) -> np.ndarray:
    """Clip a solver's answer into bounds and scale off any overload left by its tolerance."""
    x = np.clip(x, low, 1.0)
    return x / max(1.0, float(np.max(a @ x)))
