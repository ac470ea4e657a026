"""``IrokoEnv``: per-host rate control of a data-centre network (Iroko's scenarios, simulated).

Iroko (github dcgym/iroko) runs its scenarios on Mininet and the Linux kernel. This is a
*fluid-level simulation* of the same scenarios (``sim.FluidNetwork``), not Mininet: traffic is
a fluid of greedy UDP-like flows, queues are byte-limited FIFOs at switch egress ports, no
TCP, no packets, no kernel timing noise.

Timing (as in Iroko, whose rate limiter applies an action asynchronously): ``step(a_t)``
simulates one interval of ``interval_s`` seconds with the rates already in force, ``r_t``,
then puts ``a_t`` in force for the next interval (``r_{t+1} = a_t``). Hosts start at the
lowest rate. The observation after a step shows the ports over that interval and ``r_t``.

Observation (float32), port-major, ``P`` switch ports (see ``topology``) in port order:
for each port its ``state_features`` in the order given —

* ``backlog``: queue at the end of the interval ÷ queue size,
* ``olimit``: fraction of the interval the port's queue was non-empty (over its limit),
* ``drops``: bytes dropped in the interval ÷ (capacity · interval),
* ``bw_rx``, ``bw_tx``: bytes received / transmitted by the switch interface in the interval
  ÷ (capacity · interval); an interface receives what the opposite link carries —

then, with ``flow_matrix``, ``2H`` zeros and ones: host ``h`` is the source (first ``H``) or
destination (next ``H``) of a flow crossing the port (Iroko's flow collector); last the ``H``
rates in force ``r_t``.

With ``observation="hosts"`` the same quantities are shown per host instead, host-major, ``H``
blocks of ``1 + len(state_features)``: host ``h``'s rate in force ``r_t[h]``, then for each
feature its largest value over the ports that ``h``'s flows cross (0 for a host with no
flows). Block ``h`` is what a controller at host ``h`` could see of its own paths — the view a
policy shared by every host reads (``agent.params.actor.shared``).

Actions (``action_mode``): what the controller's action says about the next interval's rates.
Every mode ends in the same per-host rates r ∈ [low, 1] (low = 10 kbit/s ÷ capacity), so the
simulation, the observation and the reward do not depend on the mode:

* ``absolute`` (Iroko's, the default): Box(low, 1) per host, r_{t+1} = clip(a_t, low, 1).
* ``log``: Box(-1, 1), the rate on a log scale, r_{t+1} = low^((1 − y)/2) with
  y = clip(a_t, -1, 1): y = -1 is the lowest rate, 0 is √low (0.032), 1 is full rate. Equal
  steps in y are equal *ratios* of rate, as congestion controllers reason.
* ``multiplicative``: Box(-1, 1), a per-interval change of each host's current rate,
  r_{t+1} = clip(r_t · m^y, low, 1) with m = ``max_change`` (2: y = -1 halves, 1 doubles,
  0 keeps) — the AIMD family's move, learnt per host from the observation (which shows r_t).
  ``initial_rate`` (default: the lowest rate, as Iroko) sets r_0, where the changes start.

Native reward (Iroko's at the time of the paper; the paper writes it
Σ_i bw_i/bw_max − ω·(q_i/q_max)² − std):

    r = Σ_{h} rx_h / C  −  ω · (P / H) · Σ_{p} (q_p / q_max)²  −  std_h(a_t)

``rx_h``: bytes/s the switch port facing host ``h`` receives from it (with greedy senders,
``r_t[h]`` for a host with flows, 0 otherwise); ``q_p``: backlog at the end of the interval;
``P/H`` is Iroko's port weight; ``std`` over all hosts of the (clipped) action just received,
as Iroko computes it, in fractions of capacity (under ``log`` and ``multiplicative``, of the
rates that action sets).
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from metricwrap.envs.iroko.sim import FluidNetwork, StepResult
from metricwrap.envs.iroko.topology import choose_paths, make_topology, routing_matrix
from metricwrap.envs.iroko.traffic import check_pattern, make_flows

MTU_BYTES = 1500
MIN_RATE_BPS = 10_000.0  # Iroko's lowest host rate, 10 kbit/s
FEATURES = ("backlog", "olimit", "drops", "bw_rx", "bw_tx")
DEFAULT_TRAFFIC = {"fat_tree": "stag_prob_0_2_3", "dumbbell": "incast"}
INFO_KEYS = (
    "bytes_sent",
    "bytes_delivered",
    "bytes_dropped",
    "backlog_bytes",
    "delay_bytes",
    "interval_s",
    "sim_time_s",
    "env_reward",
)
#: per-host fields of ``info`` with ``per_host_info=True``: ``(H,)`` arrays, the contribution
#: of each host's flows (by source) to the sum of the same name, for per-agent credit
PER_HOST_INFO_KEYS = ("bytes_delivered_per_host", "delay_bytes_per_host")


def iroko_queue_bytes(link_bw_mbps: float) -> float:
    """Iroko's queue size: 4 MB at ≥ 1 Gbit/s, scaled linearly below, never under 400 KB."""
    return max(4e5, 4e6 * min(1.0, link_bw_mbps / 1000.0))


class IrokoConfig(BaseModel):
    """Configuration of ``IrokoEnv``; every field is a plain scalar, string or list.

    ``substeps`` = 2 by default: against 64 sub-steps, an episode's metric is off by under
    0.001 and the worst single step's delay by about 5 % (1 sub-step: 0.002 and 10 %), while
    the fat-tree all-to-all case keeps above 5,000 steps/s (docs/RESULTS.md, integration costs).
    Backlog and throughput are exact at any ``substeps`` at a single bottleneck.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    topology: Literal["fat_tree", "dumbbell"] = "fat_tree"
    traffic: str | None = Field(None, description="pattern; None: Iroko's first for topology")
    link_bw_mbps: float = Field(10.0, gt=0)
    queue_bytes: float | None = Field(None, gt=0, description="None: iroko_queue_bytes rule")
    interval_s: float = Field(0.1, ge=0.05, le=0.5)
    substeps: int = Field(2, ge=1, le=1000)
    episode_s: float = Field(60.0, gt=0)
    state_features: list[Literal["backlog", "olimit", "drops", "bw_rx", "bw_tx"]] = Field(
        default_factory=lambda: ["backlog", "bw_rx", "bw_tx"]
    )
    flow_matrix: bool = False
    observation: Literal["ports", "hosts"] = Field(
        "ports",
        description="ports: every port's features and every rate (Iroko's); hosts: per host, "
        "its rate and the largest of each feature over its flows' ports",
    )
    omega: float = Field(1.0, ge=0)
    action_mode: Literal["absolute", "log", "multiplicative"] = "absolute"
    max_change: float = Field(
        2.0, gt=1, le=100, description="multiplicative: the rate's factor per interval at |a| = 1"
    )
    initial_rate: float | None = Field(
        None, gt=0, le=1, description="every host's rate before the first action (None: lowest)"
    )
    prop_delay_ms: float = Field(0.05, ge=0)
    per_host_info: bool = Field(
        False,
        description="also report PER_HOST_INFO_KEYS: each host's share (its flows, by source) "
        "of bytes_delivered and delay_bytes, an (H,) array per step",
    )
    render_mode: None = None

    @model_validator(mode="after")
    def _check(self) -> IrokoConfig:
        if len(set(self.state_features)) != len(self.state_features):
            raise ValueError(
                f"state_features={self.state_features!r} repeats a feature; list each once"
            )
        if self.observation == "hosts" and self.flow_matrix:
            raise ValueError(
                "flow_matrix=True shows which hosts use each port; observation='hosts' already "
                "restricts each host's view to its own flows' ports — drop one of the two"
            )
        if self.episode_s < self.interval_s:
            raise ValueError(
                f"episode_s={self.episode_s!r} is shorter than interval_s={self.interval_s!r}"
            )
        return self

    @classmethod
    def build(cls, **kwargs: Any) -> IrokoConfig:
        """Validate, turning pydantic's errors into one ``ValueError`` naming the argument."""
        try:
            config = cls(**kwargs)
        except ValidationError as error:
            first = error.errors()[0]
            where = ".".join(str(part) for part in first["loc"])
            if first["type"] == "extra_forbidden":
                message = f"unknown argument {where}={first['input']!r}; expected one of " + (
                    ", ".join(cls.model_fields)
                )
            elif where:
                message = f"{where}={first['input']!r} is invalid: {first['msg']}"
            else:
                message = first["msg"].removeprefix("Value error, ")
            raise ValueError(f"IrokoEnv: {message}") from None
        num_hosts = 16 if config.topology == "fat_tree" else 4
        try:
            check_pattern(config.pattern, num_hosts)
        except ValueError as error:
            raise ValueError(f"IrokoEnv: {error} (topology={config.topology!r})") from None
        return config

    @property
    def pattern(self) -> str:
        return self.traffic or DEFAULT_TRAFFIC[self.topology]

    @property
    def num_steps(self) -> int:
        return max(1, round(self.episode_s / self.interval_s))


class IrokoEnv(gym.Env):
    """Per-host rate control of a simulated Iroko network (see the module docstring).

    Args:
        **kwargs: the fields of ``IrokoConfig``.

    Example:
        >>> env = IrokoEnv(topology="dumbbell", traffic="incast", episode_s=1.0)
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape  # 6 ports x 3 features + 4 rates
        (22,)
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.high)
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.high)
        >>> info["bytes_delivered"]  # two hosts at full rate share a 10 Mbit/s bottleneck
        125000.0
        >>> info["backlog_bytes"]  # (2 - 1) * 1.25e6 B/s * 0.1 s queued at s1->s2
        125000.0
    """

    metadata: ClassVar[dict] = {"render_modes": []}
    config_class: ClassVar[type[IrokoConfig]] = IrokoConfig

    def __init__(self, **kwargs: Any):
        self.config = config = self.config_class.build(**kwargs)
        self.render_mode = None
        self.topology = topo = make_topology(config.topology)
        self.capacity_Bps = config.link_bw_mbps * 1e6 / 8.0
        self.queue_bytes = (
            iroko_queue_bytes(config.link_bw_mbps)
            if config.queue_bytes is None
            else float(config.queue_bytes)
        )
        self.num_hosts, self.num_ports = topo.num_hosts, topo.num_ports
        low = float(np.float32(MIN_RATE_BPS / (self.capacity_Bps * 8.0)))
        self._low = low
        if config.action_mode == "absolute":
            self.action_space = gym.spaces.Box(low, 1.0, (self.num_hosts,), np.float32)
        else:
            self.action_space = gym.spaces.Box(-1.0, 1.0, (self.num_hosts,), np.float32)

        nf = len(config.state_features)
        width = nf + (2 * self.num_hosts if config.flow_matrix else 0)
        self._width = width
        feature_high = np.ones(nf, dtype=np.float32)
        if "drops" in config.state_features:
            feature_high[config.state_features.index("drops")] = np.inf
        if config.observation == "hosts":  # H blocks: r_h, then the features' path maxima
            blocks = np.concatenate([[1.0], feature_high]).astype(np.float32)
            high = np.tile(blocks, self.num_hosts)
            self._port_obs = np.zeros((self.num_ports, width), dtype=np.float32)
        else:
            port_high = np.ones((self.num_ports, width), dtype=np.float32)
            port_high[:, :nf] = feature_high
            high = np.concatenate([port_high.ravel(), np.ones(self.num_hosts, np.float32)])
        self.observation_space = gym.spaces.Box(np.zeros_like(high), high, dtype=np.float32)
        self._obs_high = high
        self._obs = np.zeros(high.shape, dtype=np.float32)
        if config.observation == "ports":
            self._port_obs = self._obs[: self.num_ports * width].reshape(self.num_ports, width)
        self._host_ports = np.zeros((self.num_hosts, self.num_ports), dtype=bool)
        self.sim: FluidNetwork | None = None
        self.last_result: StepResult | None = None

    # Episode set-up --------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        config, topo = self.config, self.topology
        traffic_seed, ecmp_salt = (int(v) for v in self.np_random.integers(2**31, size=2))
        self.flows = flows = make_flows(config.pattern, topo, traffic_seed)  # (F, 2)
        self.flow_paths = self._choose_paths(flows, ecmp_salt)
        self.routing = routing_matrix(self.flow_paths, topo.num_links)  # (F, L)
        per_link_delay = config.prop_delay_ms * 1e-3 + MTU_BYTES / self.capacity_Bps
        src = flows[:, 0]
        self.host_num_flows = np.bincount(src, minlength=self.num_hosts)  # (H,)
        self._flow_gain = self.capacity_Bps / self.host_num_flows[src]  # (F,) B/s per unit
        start = self._low if config.initial_rate is None else max(config.initial_rate, self._low)
        self.rates_in_force = np.full(self.num_hosts, start)
        self.sim = self._make_network(
            base_delay=np.array([len(path) for path in self.flow_paths]) * per_link_delay
        )
        self.last_result = None
        self.steps = 0
        self._port_obs[:] = 0.0
        if config.flow_matrix:
            nf, h = len(config.state_features), self.num_hosts
            ports_of_flow = self.routing[:, : topo.num_ports].T  # (P, F)
            self._port_obs[:, nf : nf + h] = ports_of_flow @ np.eye(h)[flows[:, 0]] > 0
            self._port_obs[:, nf + h :] = ports_of_flow @ np.eye(h)[flows[:, 1]] > 0
        # (H, P): the ports host h's flows cross, for observation="hosts"
        self._host_ports = (np.eye(self.num_hosts)[src].T @ self.routing[:, : topo.num_ports]) > 0
        self._show(self.rates_in_force)
        info = dict.fromkeys(INFO_KEYS, 0.0)
        info["interval_s"] = config.interval_s
        if config.per_host_info:
            info.update({key: np.zeros(self.num_hosts) for key in PER_HOST_INFO_KEYS})
        return self._obs.copy(), info

    def _choose_paths(self, flows: np.ndarray, salt: int) -> list[tuple[int, ...]]:
        """ECMP: one of each flow's equal-cost paths (``topology.choose_paths``)."""
        return choose_paths(self.topology, flows, salt)

    def _make_network(self, base_delay: np.ndarray) -> FluidNetwork:
        """The network that carries this episode's flows along ``self.flow_paths``."""
        topo = self.topology
        return FluidNetwork(
            [[link for link in path if link < topo.num_ports] for path in self.flow_paths],
            topo.port_level,
            np.full(topo.num_ports, self.capacity_Bps),
            np.full(topo.num_ports, self.queue_bytes),
            base_delay=base_delay,
            track_busy="olimit" in self.config.state_features,
        )

    def _rates_from_action(self, a: np.ndarray) -> np.ndarray:
        """The rates ``(H,)`` in force for the next interval, per ``action_mode``."""
        mode = self.config.action_mode
        if mode == "absolute":
            return np.minimum(np.maximum(a, self._low), 1.0)
        y = np.minimum(np.maximum(a, -1.0), 1.0)
        if mode == "log":
            # log r = (1 − y)/2 · log low: linear in y from log low (y = −1) to 0 (y = 1)
            rates = np.exp(0.5 * (1.0 - y) * np.log(self._low))
            return np.minimum(np.maximum(rates, self._low), 1.0)  # exp(log low) may round under
        # multiplicative: r_{t+1} = clip(r_t · m^y, low, 1)
        rates = self.rates_in_force * np.power(self.config.max_change, y)
        return np.minimum(np.maximum(rates, self._low), 1.0)

    def _show(self, rates: np.ndarray) -> None:
        """Write the observation from ``rates`` and the port features in ``self._port_obs``,
        in the configured view (``observation``), capped at the space's bounds."""
        if self.config.observation == "ports":
            self._obs[-self.num_hosts :] = rates
        else:  # host h: r_h, then max over the ports its flows cross of each feature
            view = self._obs.reshape(self.num_hosts, -1)
            view[:, 0] = rates
            crossed = np.where(self._host_ports[:, :, None], self._port_obs[None], 0.0)
            view[:, 1:] = crossed.max(axis=1)
        np.minimum(self._obs, self._obs_high, out=self._obs)

    # Dynamics --------------------------------------------------------------------------
    def step(self, action):
        if self.sim is None:
            raise RuntimeError("IrokoEnv.step called before reset(); call env.reset() first")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self.num_hosts,):
            raise ValueError(
                f"action has shape {a.shape}; expected ({self.num_hosts},), one rate per host"
            )
        if not np.isfinite(a).all():
            raise ValueError(f"action={a!r} has a NaN or infinite entry; rates must be finite")
        config, topo = self.config, self.topology
        a = self._rates_from_action(a)
        interval, rates = config.interval_s, self.rates_in_force
        res = self.sim.step(rates[self.flows[:, 0]] * self._flow_gain, interval, config.substeps)
        self.last_result = res
        self.steps += 1

        per_interval = 1.0 / (self.capacity_Bps * interval)  # bytes -> fraction of capacity
        host_sent = np.bincount(self.flows[:, 0], res.flow_sent, self.num_hosts)
        backlog = res.backlog / self.queue_bytes
        for j, name in enumerate(config.state_features):
            if name == "backlog":
                self._port_obs[:, j] = backlog
            elif name == "olimit":
                self._port_obs[:, j] = res.port_busy_s / interval
            elif name == "drops":
                self._port_obs[:, j] = res.port_dropped * per_interval
            elif name == "bw_tx":
                self._port_obs[:, j] = res.port_sent * per_interval
            else:  # bw_rx: what the opposite link carried into this interface
                link_tx = np.concatenate([res.port_sent, host_sent])
                self._port_obs[:, j] = link_tx[topo.reverse[: self.num_ports]] * per_interval
        self._show(rates)

        # r = Σ_h rx_h/C − ω·(P/H)·Σ_p (q_p/q_max)² − std(a)
        bandwidth = host_sent.sum() * per_interval
        queue = config.omega * (self.num_ports / self.num_hosts) * np.dot(backlog, backlog)
        centred = a - a.mean()
        reward = float(bandwidth - queue - np.sqrt(np.dot(centred, centred) / a.size))

        self.rates_in_force = a
        info = {
            "bytes_sent": float(host_sent.sum()),
            "bytes_delivered": float(res.flow_delivered.sum()),
            "bytes_dropped": float(res.port_dropped.sum()),
            "backlog_bytes": float(res.backlog.sum()),
            "delay_bytes": float(res.flow_delay.sum()),
            "interval_s": interval,
            "sim_time_s": self.steps * interval,
            "env_reward": reward,
        }
        if config.per_host_info:  # Σ_h of each is the scalar above (the flows grouped by source)
            src = self.flows[:, 0]
            info["bytes_delivered_per_host"] = np.bincount(src, res.flow_delivered, self.num_hosts)
            info["delay_bytes_per_host"] = np.bincount(src, res.flow_delay, self.num_hosts)
        truncated = self.steps >= config.num_steps
        return self._obs.copy(), reward, False, truncated, info
