"""``EmulatedNetwork``: one episode of traffic on a fabric, stepped in real time.

It stands where ``sim.FluidNetwork`` stands in ``IrokoEnv``: ``step(...)`` returns the same
``sim.StepResult`` for one interval, so the env computes observations and rewards from either
with the same code. The difference is that time is real: ``step`` sleeps until the interval's
end (intervals are laid end to end from ``start()``; an overrun — the caller came back after
the deadline — is counted and the schedule restarts from now), then reads the counters.

Rates. A host's rate limit is its uplink's tbf. ``set_rates`` changes only the hosts whose
rate changed: every ``tc qdisc change`` refills the token bucket, so changing all rates every
interval would let each host send an extra bucket per interval. After an *increase* it kicks
the host's queue: tbf does not reschedule its wake-up timer when its rate changes, so a
throttled tbf (waiting for tokens at the old, lower rate — up to 1.2 s at 10 kbit/s) would
stay silent until the old timer fires; a frame enqueued on the interface makes it look at
its bucket at once.

What each field of the result is made of:

* port sent / dropped / backlog: the switch tbf counters (``counters``), differenced;
  ``port_arrived`` = sent + dropped + Δbacklog (what entered the queue).
* ``port_busy_s``: an estimate from two samples: the whole interval when the port had a
  backlog at both ends, half of it when at one end, none otherwise.
* flow sent / delivered / dropped / delay: the senders' and receivers' kernel timestamps
  (``traffic``). Delay is the measured time between the source's interface and the
  destination, plus ``base_delay`` per byte — the fluid env's fixed per-path delay
  (propagation and one MTU's serialisation per link), which veth does not have.
"""

from __future__ import annotations

import time

import numpy as np

from metricwrap.envs.iroko.sim import StepResult
from metricwrap.envs.iroko_emu.counters import PortCounters
from metricwrap.envs.iroko_emu.fabric import Fabric
from metricwrap.envs.iroko_emu.traffic import Traffic


class EmulatedNetwork:
    """Routed flows on a ``Fabric``, with the ``FluidNetwork`` interface the env uses.

    Args:
        fabric: the built network (queues empty).
        flows: ``(F, 2)`` host pairs; sports, dports: ``(F,)`` their UDP ports.
        base_delay: ``(F,)`` seconds of fixed delay added per delivered byte (see above).
        host_rate_Bps: ``(H,)`` rates in force at the start.
        episode: an id stamped in every packet.
    """

    def __init__(
        self,
        fabric: Fabric,
        flows: np.ndarray,
        sports: np.ndarray,
        dports: np.ndarray,
        base_delay: np.ndarray,
        host_rate_Bps: np.ndarray,
        episode: int,
    ):
        self.fabric = fabric
        self.flows = flows
        self.num_flows, self.num_ports = len(flows), fabric.topo.num_ports
        self.base_delay = np.asarray(base_delay, dtype=np.float64)
        self.host_rate_Bps = np.asarray(host_rate_Bps, dtype=np.float64).copy()
        self.rate_changes = 0  # `tc change` calls made
        self.kicks = 0
        self.overruns = 0
        self.counters = PortCounters(fabric)
        self.traffic = Traffic(fabric, flows, sports, dports, episode)
        self._deadline = None
        self.last_interval_s = 0.0  # the real length of the last interval

    def start(self) -> None:
        """Start the senders; the first interval starts once they run."""
        self.traffic.start()
        self._last = self.counters.read()
        self._deadline = time.monotonic()
        self._boundary = time.time_ns()

    def set_rates(self, flow_rate: np.ndarray) -> None:
        """Put the hosts' rates (``(F,)`` bytes/s per flow, summed per host) in force now."""
        hosts = np.bincount(self.flows[:, 0], flow_rate, self.fabric.topo.num_hosts)
        for h in np.flatnonzero(np.bincount(self.flows[:, 0], minlength=len(hosts))):
            new = float(hosts[h])
            old = self.host_rate_Bps[h]
            if round(new * 8) == round(old * 8):
                continue  # unchanged: a `tc change` would only refill the bucket
            self.fabric.set_host_rate(int(h), new)
            self.rate_changes += 1
            self.host_rate_Bps[h] = new
            if new > old:
                self.traffic.kick(int(h))
                self.kicks += 1

    def step(self, flow_rate: np.ndarray, interval_s: float, substeps: int = 1) -> StepResult:
        """Wait for the end of the current interval and report it (``flow_rate`` and
        ``substeps`` are the fluid interface's: the rates were put in force by ``set_rates``).
        """
        if self._deadline is None:
            self.start()
        self._deadline += interval_s
        pause = self._deadline - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        else:  # late: this interval is longer, the next shorter, the grid holds...
            self.overruns += 1
            if -pause > interval_s:  # ...unless a whole interval is lost: start again now
                self._deadline = time.monotonic()
        boundary = time.time_ns()
        self.last_interval_s = (boundary - self._boundary) * 1e-9
        self._boundary = boundary
        now = self.counters.read()
        flows = self.traffic.collect(boundary)
        last, self._last = self._last, now
        sent = now.sent_bytes - last.sent_bytes
        dropped = now.dropped_bytes - last.dropped_bytes
        backlogged = (now.backlog_bytes > 0).astype(float) + (last.backlog_bytes > 0)
        return StepResult(
            port_arrived=sent + dropped + now.backlog_bytes - last.backlog_bytes,
            port_sent=sent,
            port_dropped=dropped,
            port_busy_s=0.5 * backlogged * interval_s,
            backlog=now.backlog_bytes.copy(),
            flow_sent=flows.sent,
            flow_delivered=flows.delivered,
            flow_dropped=flows.dropped,
            flow_delay=flows.delay + flows.delivered * self.base_delay,
        )

    def close(self) -> None:
        """Stop the traffic (the fabric stays; the env closes it)."""
        self.traffic.stop()
        self.counters.close()
