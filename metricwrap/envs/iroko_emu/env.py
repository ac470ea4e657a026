"""``IrokoEmuEnv``: Iroko's scenarios on the Linux network stack, stepped in real time.

The same env as ``IrokoEnv`` — same arguments, spaces, observation layout, native reward and
``info`` keys, so any Iroko spec runs on it with only ``env.id`` changed — with the fluid
simulation replaced by a real network (``EmulatedNetwork``): a namespace per host and per
switch, veth links, tbf queues, greedy UDP senders, kernel counters and timestamps.

* The network is built once per env (``Fabric``, about 0.3 s for the dumbbell and 1.5 s for
  the fat-tree) and reused; each ``reset`` empties every queue, draws the episode's flows and
  paths exactly as ``IrokoEnv`` does from the same seed, and starts new senders.
* ``ecmp="fluid"`` (default): each flow's UDP source port is chosen so that the switches'
  kernel ECMP hashes send it along the path ``IrokoEnv`` would draw — both envs carry the
  same flows over the same links. ``ecmp="kernel"``: ports drawn at random; the paths are
  whatever the kernels choose (read back into ``flow_paths`` and ``routing``).
* Real time: ``step`` returns at the end of its interval, so an env runs at most
  ``1 / interval_s`` steps per second (10 at Iroko's 0.1 s) whatever the agent's speed; an
  agent slower than the interval overruns (``sim.overruns``) and its actions apply late;
  ``info["interval_s"]`` is the real length of each interval (0.1 s ± a few ms).
* Rates in force lag one step, as in ``IrokoEnv``: the action of ``step`` is put in force
  the moment the interval ends, for the next interval.
* ``close()`` stops the traffic and deletes every namespace; interpreter exit, ``SIGTERM``
  and ``SIGHUP`` do too, and a new env sweeps what a killed process left (``netns``).

Example (needs root and ``pip install 'metricwrap[emu]'``):
    >>> env = IrokoEmuEnv(topology="dumbbell", traffic="incast", episode_s=1.0)  # doctest: +SKIP
    >>> obs, info = env.reset(seed=0)  # doctest: +SKIP
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.high)  # doctest: +SKIP
    >>> env.close()  # doctest: +SKIP
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np

from metricwrap.envs.iroko.env import IrokoConfig, IrokoEnv
from metricwrap.envs.iroko_emu import capability


class IrokoEmuConfig(IrokoConfig):
    """``IrokoConfig`` plus how flows are routed (``substeps`` is accepted and unused)."""

    ecmp: Literal["fluid", "kernel"] = "fluid"


class IrokoEmuEnv(IrokoEnv):
    """``IrokoEnv`` on network namespaces (see the module docstring)."""

    config_class: ClassVar[type[IrokoConfig]] = IrokoEmuConfig

    def __init__(self, **kwargs: Any):
        super().__init__(**kwargs)  # validates the arguments before anything is built
        capability.require()
        from metricwrap.envs.iroko_emu.fabric import Fabric

        self.fabric = Fabric.build(
            self.topology, self.capacity_Bps, self.queue_bytes, host_rate_Bps=self._low_Bps
        )
        self._episode = 0
        self.sports = self.dports = None

    @property
    def _low_Bps(self) -> float:
        return self._low * self.capacity_Bps

    def _choose_paths(self, flows: np.ndarray, salt: int) -> list[tuple[int, ...]]:
        from metricwrap.envs.iroko_emu.routing import PORTS, kernel_paths, steer

        if self.sim is not None:
            self.sim.close()
            self.sim = None
        self.fabric.flush_queues(self._low_Bps)
        rng = np.random.default_rng(salt)
        self.dports = 20000 + np.arange(len(flows))
        if self.config.ecmp == "kernel":
            self.sports = rng.choice(PORTS, len(flows), replace=False)
            return kernel_paths(self.fabric, flows, self.sports, self.dports)
        paths = super()._choose_paths(flows, salt)
        self.sports = steer(self.fabric, flows, paths, self.dports, rng)
        return paths

    def _make_network(self, base_delay: np.ndarray):
        from metricwrap.envs.iroko_emu.network import EmulatedNetwork

        self._episode += 1
        network = EmulatedNetwork(
            self.fabric,
            self.flows,
            self.sports,
            self.dports,
            base_delay,
            np.full(self.num_hosts, self._low_Bps),
            self._episode,
        )
        network.start()
        return network

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)  # sleeps, reads
        self.sim.set_rates(self.rates_in_force[self.flows[:, 0]] * self._flow_gain)
        info["interval_s"] = self.sim.last_interval_s  # the real time the counts cover
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        if getattr(self, "sim", None) is not None:
            self.sim.close()
            self.sim = None
        if getattr(self, "fabric", None) is not None:
            self.fabric.close()
            self.fabric = None
        super().close()
