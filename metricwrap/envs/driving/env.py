"""DrivingLoopEnv: highway-env's racetrack as a fast, metric-friendly gymnasium env.

The scene and its dynamics are highway-env's (a closed loop of straights and arcs, 2 lanes of
5 m, IDM traffic, the ego a kinematic bicycle under continuous control). What this env adds:

- its own cheap observation (:mod:`.observation`) instead of the occupancy grid, whose road
  layer is most of the cost of a default ``racetrack-v0`` step;
- per-step info with what a global performance metric needs (DAI-2020's parts: safety, time,
  distance to the lane centre, distance along the route), progress being measured along the
  loop by :mod:`.route`;
- a route of ``laps`` laps whose completion ends the episode.

highway-env is imported when an env is built, not when this module is.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from metricwrap.envs.driving.observation import Observer
from metricwrap.envs.driving.route import LoopRoute, ProgressTracker, check_laps
from metricwrap.errors import MissingExtraError

SECONDS_PER_LAP = 120.0  # default time limit per lap: a lap is 361 m, 36 s at 10 m/s
RENDER_MODES = ("rgb_array", "human")


def _racetrack_class() -> type:
    try:
        from metricwrap.envs.driving.track import Racetrack
    except ImportError as err:
        if (err.name or "").split(".")[0] in ("highway_env", "pygame"):
            raise MissingExtraError(
                f"metricwrap/DrivingLoop-v0 needs highway-env, which is not installed (no module "
                f"named {err.name!r}); install it with: pip install 'metricwrap[driving]'"
            ) from err
        raise
    return Racetrack


def _positive_int(name: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


class DrivingLoopEnv(gym.Env):
    """Drive laps of highway-env's racetrack among traffic, with continuous control.

    Args:
        longitudinal: control throttle as well as steering. Action ``(2,)`` in [-1, 1] is
            ``[throttle, steering]`` (throttle maps to [-5, 5] m/s², steering to [-45°, 45°]);
            with ``False`` the action is ``(1,)`` steering and the speed stays at its initial
            10 m/s. Default True.
        vehicles_count: number of other (IDM) vehicles on the loop, 0 to 10. Default 3.
        laps: length of the route in laps of the loop, a positive number; a fraction gives a
            shorter route (``laps=0.1`` is 36.1 m). Default 1.
        max_steps: time limit in env steps (truncation). Default ``None``: 120 s per lap,
            ``ceil(120 * policy_frequency * laps)`` = 600 steps for one lap at 5 Hz — a lap is
            about 37 s at the 10 m/s speed limit, so a decent policy has time to spare.
        simulation_frequency: dynamics integration rate [Hz], a multiple of
            ``policy_frequency``. Default 15 (highway-env's).
        policy_frequency: decisions per second [Hz]; one env step lasts ``1/policy_frequency``
            seconds. Default 5 (highway-env's).
        render_mode: None, ``"rgb_array"`` or ``"human"`` (highway-env's pygame viewer).

    Observation: float32 ``(24,)`` by default, described in :mod:`.observation`.

    Reward: highway-env's racetrack reward, ``on_road * lmap(1/(1+4 lat²) - 0.3 |a| -
    crashed, [-1, 1] -> [0, 1])``, also in ``info["env_reward"]``.

    Info (Python floats/bools, the same keys at reset and every step):
        ``crashed``, ``on_road`` (the ego is within its lane's width: off it means off the
        road), ``lane_offset`` (absolute distance from the centre of the ego's lane [m], at
        most ``half_lane_width`` while on the road), ``progress`` (distance made good along the
        loop since reset [m]; reversing gains nothing), ``progress_delta`` (this step's
        increment, >= 0), ``route_length`` (laps x loop length [m]), ``lap_complete``
        (progress reached route_length), ``half_road_width`` and ``half_lane_width`` [m],
        ``speed`` [m/s, signed], ``heading_error`` (ego heading - lane heading [rad]),
        ``time`` (seconds since reset) and ``env_reward`` (0 at reset).

    Episode end: terminated on a crash, on leaving the road, or when the route is complete;
    truncated at ``max_steps``.

    Example:
        >>> import numpy as np
        >>> from metricwrap.envs.driving import DrivingLoopEnv
        >>> env = DrivingLoopEnv(vehicles_count=2)
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, obs.dtype, env.action_space.shape
        ((24,), dtype('float32'), (2,))
        >>> round(info["route_length"], 1), info["progress"], info["lap_complete"]
        (360.9, 0.0, False)
        >>> obs, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        >>> round(info["progress_delta"], 1), round(info["speed"], 1), terminated
        (2.0, 10.0, False)
        >>> env.close()
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES), "render_fps": 5}

    def __init__(
        self,
        longitudinal: bool = True,
        vehicles_count: int = 3,
        laps: float = 1,
        max_steps: int | None = None,
        simulation_frequency: int = 15,
        policy_frequency: int = 5,
        render_mode: str | None = None,
    ) -> None:
        if not isinstance(longitudinal, (bool, np.bool_)):
            # A ValueError like every other bad argument, so callers catch one type.
            raise ValueError(f"longitudinal must be True or False, got {longitudinal!r}")  # noqa: TRY004
        Racetrack = _racetrack_class()
        from metricwrap.envs.driving.track import MAX_VEHICLES

        vehicles_count = _positive_int("vehicles_count", vehicles_count, minimum=0)
        if vehicles_count > MAX_VEHICLES:
            raise ValueError(
                f"vehicles_count must be between 0 and {MAX_VEHICLES}, got {vehicles_count!r}"
            )
        check_laps(laps)
        policy_frequency = _positive_int("policy_frequency", policy_frequency)
        simulation_frequency = _positive_int("simulation_frequency", simulation_frequency)
        if simulation_frequency % policy_frequency:
            raise ValueError(
                f"simulation_frequency must be a multiple of policy_frequency "
                f"({policy_frequency}), got {simulation_frequency!r}"
            )
        if max_steps is None:
            max_steps = math.ceil(SECONDS_PER_LAP * policy_frequency * laps)
        max_steps = _positive_int("max_steps", max_steps)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}"
            )

        self.longitudinal = bool(longitudinal)
        self.vehicles_count = vehicles_count
        self.laps = float(laps)
        self.max_steps = max_steps
        self.simulation_frequency = simulation_frequency
        self.policy_frequency = policy_frequency
        self.render_mode = render_mode
        self.dt = 1.0 / policy_frequency
        self.metadata = {**self.metadata, "render_fps": policy_frequency}

        config = {
            # A trivial observation: ours is computed here; highway-env's is never used.
            "observation": {"type": "AttributesObservation", "attributes": ["time"]},
            "action": {
                "type": "ContinuousAction",
                "longitudinal": self.longitudinal,
                "lateral": True,
            },
            "simulation_frequency": simulation_frequency,
            "policy_frequency": policy_frequency,
            "duration": math.inf,  # the time limit is ours (max_steps)
        }
        self._sim = Racetrack(vehicles_count, config=config, render_mode=render_mode)
        self.action_space = self._sim.action_space
        self._route = LoopRoute(self._sim.road.network.graph)
        self.route_length = self.laps * self._route.length
        self._observer = Observer(self._route)
        self.observation_space = self._observer.space()
        # Farthest the ego can move in one step, plus slack for lane re-assignment.
        max_step = self._sim.vehicle.MAX_SPEED * self.dt + 5.0
        self._tracker = ProgressTracker(self._route, max_step)
        self._steps: int | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._sim.reset(seed=seed)
        # highway-env builds a new road network on every reset: re-bind the route to its lanes.
        self._route = LoopRoute(self._sim.road.network.graph)
        self._observer.route = self._tracker.route = self._route
        self._steps = 0
        obs, state = self._observe()
        self._tracker.reset(state["x"])
        info = self._info(state, progress_delta=0.0, lap_complete=False, env_reward=0.0)
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._steps is None:
            raise RuntimeError("DrivingLoopEnv.step() called before reset()")
        sim = self._sim
        # What highway-env's AbstractEnv.step does, minus its observation and _info.
        sim.time += self.dt
        sim._simulate(action)
        env_reward = float(sim._reward(action))
        self._steps += 1

        obs, state = self._observe()
        progress_delta = self._tracker.update(state["x"])
        lap_complete = self._tracker.progress >= self.route_length
        terminated = state["crashed"] or not state["on_road"] or lap_complete
        truncated = not terminated and self._steps >= self.max_steps
        info = self._info(
            state, progress_delta=progress_delta, lap_complete=lap_complete, env_reward=env_reward
        )
        return obs, env_reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        return self._sim.render()

    def close(self) -> None:
        self._sim.close()

    def _observe(self) -> tuple[np.ndarray, dict[str, Any]]:
        """The observation and the ego's state, from one projection on its lane."""
        sim = self._sim
        ego = sim.vehicle
        lane_index, lane = ego.lane_index, ego.lane
        s, lateral = lane.local_coordinates(ego.position)
        s, lateral = float(s), float(lateral)
        heading_error = float(lane.local_angle(ego.heading, s))
        x = self._route.coordinate(lane_index, s)
        others = [v for v in sim.road.vehicles if v is not ego]
        obs = self._observer.observe(ego, lane_index, s, lateral, heading_error, x, others)
        state = {
            "x": x,
            "lateral": lateral,
            "heading_error": heading_error,
            "crashed": bool(ego.crashed),
            "on_road": bool(lane.on_lane(ego.position, s, lateral)),
            "speed": float(ego.speed),
            "half_lane_width": 0.5 * float(lane.width_at(s)),
            "half_road_width": self._route.half_width(lane_index),
        }
        return obs, state

    def _info(
        self, state: dict[str, Any], progress_delta: float, lap_complete: bool, env_reward: float
    ) -> dict[str, Any]:
        return {
            "crashed": state["crashed"],
            "on_road": state["on_road"],
            "lane_offset": abs(state["lateral"]),
            "progress": self._tracker.progress,
            "progress_delta": progress_delta,
            "route_length": self.route_length,
            "lap_complete": bool(lap_complete),
            "half_road_width": state["half_road_width"],
            "half_lane_width": state["half_lane_width"],
            "speed": state["speed"],
            "heading_error": state["heading_error"],
            "time": self._steps * self.dt,
            "env_reward": env_reward,
        }
