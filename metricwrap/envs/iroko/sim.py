"""Vectorised fluid simulation of routed flows through byte-limited FIFO switch ports.

Traffic is a fluid: no packets, no per-flow Python loop. Time advances in sub-steps of
``dt = interval / substeps``; within one sub-step every source rate is constant. A flow's
path is its list of queued ports (see ``topology``); an *entry* ``e`` is one (flow, port) hop.
Ports are processed level by level, so in one sub-step fluid goes from its source through
every port of its path (levels strictly increase along a path).

Per sub-step, at each port ``p`` with backlog ``q``, capacity ``C`` and queue size ``qmax``
(all in bytes and bytes/s), receiving ``x_e`` bytes from each entry:

    in   = Σ_e x_e                       arrivals
    s    = min(q + in, C·dt)             bytes transmitted (work-conserving server)
    q'   = min(q + in − s, qmax)         new backlog
    d    = q + in − s − q'               tail drop: arrivals that do not fit (d ≤ in)
    adm_e = x_e·(in − d)/in              every flow loses the same fraction of its arrivals
    out_e = (c_e + adm_e)·s/(s + q')     the port serves its content in proportion to each
    c_e'  = (c_e + adm_e) − out_e        flow's share of it (FIFO fluid: shares of content
                                         equal shares of input once the queue has turned over)

so bytes are conserved per entry, per port (q' = q + in − s − d) and overall to float
precision, with Σ_e c_e = q. With constant arrivals the backlog trajectory is exact: it grows
by (in − C·dt) per sub-step until it hits ``qmax``, then drops exactly the excess.

Delay: a byte admitted in a sub-step waits the FIFO backlog ahead of it, ``q/C``; we use the
trapezoid ``(q + q')/(2C)`` (exact while the queue moves linearly in the sub-step). Each entry
carries the delay mass (byte·seconds) of its content alongside its bytes, split and served in
the same proportions; a path's fixed delay (propagation + one-MTU serialisation per link) is
added when bytes are delivered. Sum of delay mass ÷ bytes delivered = mean per-byte delay.
Each byte's queueing delay is the FIFO wait it found on admission; only *when* it leaves is
approximate (the content mix, not strict first-in-first-out), so per-interval delay lags a
true FIFO's by up to a queue's turnover time, while an episode's total is right.

Accuracy: a sub-step sees each port's arrivals as uniform. Where an upstream queue fills or
empties mid-sub-step the downstream port sees the sub-step's average rate, and the trapezoid
misplaces the delay of a queue that reaches 0 or ``qmax`` inside a sub-step; both errors are
bounded by what a queue can change in one sub-step, ``(fan-in − 1)·C·dt``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

TINY = np.finfo(np.float64).tiny


@dataclass
class StepResult:
    """What happened in one interval (all in bytes, seconds; arrays are fresh each step).

    Attributes:
        port_arrived, port_sent, port_dropped: ``(P,)`` bytes arriving at / transmitted by /
            dropped at each port.
        port_busy_s: ``(P,)`` seconds each port had a non-empty queue.
        backlog: ``(P,)`` bytes queued at the end of the interval.
        flow_sent, flow_delivered, flow_dropped: ``(F,)`` per-flow bytes.
        flow_delay: ``(F,)`` byte·seconds of delay of the bytes delivered this interval.
    """

    port_arrived: np.ndarray
    port_sent: np.ndarray
    port_dropped: np.ndarray
    port_busy_s: np.ndarray
    backlog: np.ndarray
    flow_sent: np.ndarray
    flow_delivered: np.ndarray
    flow_dropped: np.ndarray
    flow_delay: np.ndarray


class FluidNetwork:
    """Fluid FIFO network for a fixed set of routed flows.

    Args:
        port_paths: ``F`` sequences of port ids (queued hops only, in path order, levels
            strictly increasing). Every flow needs at least one port.
        port_level: ``(P,)`` non-decreasing level of each port.
        capacity: ``(P,)`` bytes/s of each port's link.
        queue_bytes: ``(P,)`` queue size of each port.
        base_delay: ``(F,)`` seconds of fixed delay of each flow's path.
        track_busy: also measure each port's backlogged time (``port_busy_s``); costs
            about a tenth of a sub-step, so it is off unless an observation needs it.
    """

    def __init__(
        self,
        port_paths: Sequence[Sequence[int]],
        port_level: np.ndarray,
        capacity: np.ndarray,
        queue_bytes: np.ndarray,
        base_delay: np.ndarray,
        track_busy: bool = True,
    ):
        num_flows = len(port_paths)
        num_ports = len(port_level)
        if np.any(np.diff(port_level) < 0):
            raise ValueError("port_level must be sorted (ports numbered level by level)")
        self.num_flows, self.num_ports = num_flows, num_ports
        self.capacity = np.asarray(capacity, dtype=np.float64)
        self.queue_bytes = np.asarray(queue_bytes, dtype=np.float64)
        self.base_delay = np.asarray(base_delay, dtype=np.float64)

        # Entries (flow, hop) ordered by (port level, flow): one contiguous slice per level.
        hops = [
            (int(port_level[p]), f, k, p)
            for f, path in enumerate(port_paths)
            for k, p in enumerate(path)
        ]
        for f, path in enumerate(port_paths):
            if len(path) == 0 or np.any(np.diff(port_level[list(path)]) <= 0):
                raise ValueError(f"flow {f}: path {list(path)} must visit increasing levels")
        hops.sort()
        self.entry_level = np.array([h[0] for h in hops])
        self.entry_flow = np.array([h[1] for h in hops])
        self.entry_port = np.array([h[3] for h in hops])
        index = {(h[1], h[2]): e for e, h in enumerate(hops)}
        # pred: where an entry's input comes from in the output buffer ``out`` of length
        # F + E: slot f holds flow f's injection, slot F + e entry e's output.
        pred = [h[1] if h[2] == 0 else num_flows + index[(h[1], h[2] - 1)] for h in hops]
        self.last_slot = np.array(
            [num_flows + index[(f, len(path) - 1)] for f, path in enumerate(port_paths)]
        )
        self._pred = np.array(pred, dtype=np.int64)
        self.num_entries = len(hops)
        self.content = np.zeros(self.num_entries)  # c_e bytes
        self.content_delay = np.zeros(self.num_entries)  # byte·seconds carried by c_e
        self.backlog = np.zeros(num_ports)  # q_p bytes
        self._out = np.zeros(num_flows + self.num_entries)
        self._out_delay = np.zeros(num_flows + self.num_entries)
        self._port_acc = np.zeros((4, num_ports))  # arrived, sent, dropped, busy
        self._entry_drop = np.zeros(self.num_entries)
        self._levels: list[tuple] = []
        self._dt = None
        self.track_busy = track_busy

    def reset(self) -> None:
        """Empty every queue."""
        self.content[:] = 0.0
        self.content_delay[:] = 0.0
        self.backlog[:] = 0.0

    def _prepare(self, dt: float) -> None:
        """Per-level index arrays and constants for sub-step length ``dt`` (cached)."""
        self._dt = dt
        self._levels = []
        for level in np.unique(self.entry_level):
            es = np.flatnonzero(self.entry_level == level)
            e0, e1 = int(es[0]), int(es[-1]) + 1
            p0, p1 = int(self.entry_port[e0:e1].min()), int(self.entry_port[e0:e1].max()) + 1
            cap = self.capacity[p0:p1]
            f = self.num_flows
            self._levels.append(
                (
                    self._pred[e0:e1],
                    self.entry_port[e0:e1] - p0,  # local port index
                    p1 - p0,
                    self.backlog[p0:p1],
                    cap * dt,
                    self.queue_bytes[p0:p1],
                    0.5 / cap,
                    self.content[e0:e1],
                    self.content_delay[e0:e1],
                    self._out[f + e0 : f + e1],
                    self._out_delay[f + e0 : f + e1],
                    self._entry_drop[e0:e1],
                    self._port_acc[:, p0:p1],
                )
            )

    def step(self, flow_rate: np.ndarray, interval_s: float, substeps: int) -> StepResult:
        """Advance one interval with constant per-flow sending rates.

        Args:
            flow_rate: ``(F,)`` bytes/s each flow injects.
        """
        dt = interval_s / substeps
        if dt != self._dt:
            self._prepare(dt)
        f = self.num_flows
        out, out_delay, last = self._out, self._out_delay, self.last_slot
        track_busy = self.track_busy
        out[:f] = flow_rate * dt
        self._port_acc[:] = 0.0
        self._entry_drop[:] = 0.0
        delivered = np.zeros(f)
        delivered_delay = np.zeros(f)
        for _ in range(substeps):
            for (
                pred,
                lport,
                nports,
                q,
                cdt,
                qmax,
                half_inv_c,
                c,
                cd,
                o,
                od,
                edrop,
                acc,
            ) in self._levels:
                x = out[pred]
                xd = out_delay[pred]
                arrived = np.bincount(lport, x, nports)
                total = q + arrived
                sent = np.minimum(total, cdt)
                left = total - sent
                q1 = np.minimum(left, qmax)
                dropped = left - q1
                keep = (arrived - dropped) / (arrived + TINY)  # admitted fraction
                serve = sent / (sent + q1 + TINY)  # served fraction of pool
                wait = (q + q1) * half_inv_c  # (q + q')/(2C)
                k = keep[lport]
                adm = x * k
                pool = c + adm
                pool_d = cd + xd * k + adm * wait[lport]
                edrop += x - adm
                srv = serve[lport]
                np.multiply(pool, srv, out=o)
                np.multiply(pool_d, srv, out=od)
                np.subtract(pool, o, out=c)
                np.subtract(pool_d, od, out=cd)
                acc[0] += arrived
                acc[1] += sent
                acc[2] += dropped
                if track_busy:
                    # Backlogged time ÷ dt: all of it if q' > 0, else time to drain q at C − in.
                    acc[3] += np.divide(q, cdt - arrived + TINY, out=np.ones(nports), where=q1 == 0)
                q[:] = q1
            delivered += out[last]
            delivered_delay += out_delay[last]
        acc = self._port_acc
        return StepResult(
            port_arrived=acc[0].copy(),
            port_sent=acc[1].copy(),
            port_dropped=acc[2].copy(),
            port_busy_s=acc[3] * dt,
            backlog=self.backlog.copy(),
            flow_sent=out[:f] * substeps,
            flow_delivered=delivered,
            flow_dropped=np.bincount(self.entry_flow, self._entry_drop, f),
            flow_delay=delivered_delay + delivered * self.base_delay,
        )

    def flow_backlog(self) -> np.ndarray:
        """``(F,)`` bytes of each flow queued in the network now."""
        return np.bincount(self.entry_flow, self.content, self.num_flows)
