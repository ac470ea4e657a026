"""SmartsLoopEnv: the paper's driving platform, SMARTS, on our own closed multi-lane loop.

SMARTS 2.0.1 (``HiWayEnvV1``, headless) simulates the ego with its bullet vehicle physics and
the traffic with SUMO (a subprocess per env). This env adds what ``metricwrap/DrivingLoop-v0``
has: a flat observation (:mod:`.observation`), a continuous action in [-1, 1]², and per-step
info with the same fields, so the DAI-2020 metric of ``specs/driving.yaml`` applies unchanged.
Crashes and leaving the road are SMARTS's own events; progress, lane offsets and heading are
measured on the loop's exact geometry (:mod:`.loop`). The scenario is built on first use into
the cache (:mod:`.scenario`, :mod:`.cache`).

SUMO never outlives the env: :meth:`SmartsLoopEnv.close` stops it, any exception (a
``KeyboardInterrupt`` included) raised inside a SMARTS call closes the simulation before it
propagates (the next :meth:`reset` starts a fresh one), and an env dropped without ``close()``
is closed when it is collected or when the interpreter exits.

Needs the optional extra ``metricwrap[smarts]`` when an env is built; importing this module
does not.
"""

from __future__ import annotations

import contextlib
import io
import math
import numbers
import sys
import warnings
import weakref
from collections.abc import Iterator
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from metricwrap.envs.driving.route import ProgressTracker, check_laps
from metricwrap.envs.smarts.cache import redirect_smarts_user_dir
from metricwrap.envs.smarts.extra import import_smarts
from metricwrap.envs.smarts.loop import MAX_VEHICLES, LoopMap
from metricwrap.envs.smarts.observation import SENSE_RANGE, EgoState, Observer
from metricwrap.envs.smarts.scenario import ensure_built

__doctest_requires__ = ("smarts",)  # tests/test_doctests.py skips the example without it

SECONDS_PER_LAP = 120.0  # default time limit per lap (DrivingLoop-v0's): a lap is about 21 s
STEP_SECONDS = 0.2  # one env step [s]: 5 decisions per second, as DrivingLoop-v0
AGENT = "ego"
# SUMO 1.28 deprecates a TraCI argument SMARTS 2.0.1 passes on every step; harmless.
DEPRECATION = "Use of deprecated parameter lane"


def _has_fileno(stream: Any) -> bool:
    try:
        stream.fileno()
    except (AttributeError, OSError, io.UnsupportedOperation):
        return False
    return True


@contextlib.contextmanager
def _stdio_with_fileno() -> Iterator[None]:
    """SMARTS silences pybullet by redirecting ``sys.stdout.fileno()``; where the streams are
    in-memory (doctest, some notebooks and log capturers) it would crash, so SMARTS gets the
    process's real streams for the duration."""
    with contextlib.ExitStack() as stack:
        if not _has_fileno(sys.stdout):
            stack.enter_context(contextlib.redirect_stdout(sys.__stdout__))
        if not _has_fileno(sys.stderr):
            stack.enter_context(contextlib.redirect_stderr(sys.__stderr__))
        yield


def _hiway_env(scenario: str, seed: int) -> Any:
    """SMARTS's ``HiWayEnvV1`` on ``scenario`` with one continuous-control ego."""
    import_smarts("smarts.env.gymnasium.hiway_env_v1")
    from smarts.core.agent_interface import AgentInterface, DoneCriteria, NeighborhoodVehicles
    from smarts.core.controllers import ActionSpaceType
    from smarts.env.gymnasium.hiway_env_v1 import HiWayEnvV1
    from smarts.env.utils.observation_conversion import ObservationOptions

    interface = AgentInterface(
        action=ActionSpaceType.Continuous,
        # Euclidean radius: on the loop it is never more than the along-route distance.
        neighborhood_vehicle_states=NeighborhoodVehicles(radius=SENSE_RANGE),
        done_criteria=DoneCriteria(
            collision=True,
            off_road=True,
            off_route=False,
            on_shoulder=False,
            wrong_way=False,
            not_moving=False,
        ),
    )
    return HiWayEnvV1(
        scenarios=[scenario],
        agent_interfaces={AGENT: interface},
        headless=True,
        seed=seed,
        fixed_timestep_sec=STEP_SECONDS,
        observation_options=ObservationOptions.unformatted,
    )


class SmartsLoopEnv(gym.Env):
    """Drive laps of a closed three-lane loop among SUMO traffic, in SMARTS.

    Args:
        vehicles_count: number of traffic vehicles, 0 to 30, evenly spaced round the loop,
            the first 30 m ahead of the ego in its lane, driving at 60 % of the 15 m/s limit
            (SUMO's car following and lane changing). Default 3.
        laps: length of the route in laps of the 308.5 m loop, a positive number. Default 1.
        max_steps: time limit in env steps (truncation). Default ``None``: 120 s per lap, 600
            steps for one lap at 5 steps/s (DrivingLoop-v0's).
        traffic_speed: traffic's speed as a fraction of the limit. Default 0.6.

    Action: float32 ``(2,)`` in [-1, 1]: ``[throttle, steering]``; throttle > 0 is SMARTS's
    throttle, < 0 its brake; steering > 0 turns left (counter-clockwise), at full lock.

    Observation: float32 ``(25,)``, described in :mod:`.observation`.

    Reward: SMARTS's default reward, the distance driven in the step [m], also in
    ``info["env_reward"]``.

    Info (Python floats/bools, the same keys as DrivingLoop-v0's, at reset and every step):
        ``crashed`` (SMARTS reported a collision), ``on_road`` (SMARTS did not report
        off-road), ``lane_offset`` (distance from the nearest lane's centre [m]),
        ``progress`` (distance made good along the loop's centre line since reset [m];
        reversing gains nothing), ``progress_delta`` (>= 0), ``route_length``,
        ``lap_complete``, ``half_road_width`` and ``half_lane_width`` [m], ``speed`` [m/s],
        ``heading_error`` [rad], ``time`` [s since reset] and ``env_reward`` (0 at reset).

    Episode end: terminated on a collision, off the road, or when the route is complete;
    truncated at ``max_steps``.

    Example:
        >>> import numpy as np
        >>> env = SmartsLoopEnv(vehicles_count=0)
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, env.action_space.shape, round(info["route_length"], 1), info["speed"]
        ((25,), (2,), 308.5, 15.0)
        >>> obs, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        >>> round(info["progress_delta"], 1), info["crashed"], terminated
        (2.9, False, False)
        >>> env.close()
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "render_fps": 5}

    def __init__(
        self,
        vehicles_count: int = 3,
        laps: float = 1,
        max_steps: int | None = None,
        traffic_speed: float = 0.6,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (headless SMARTS), got {render_mode!r}")
        if (
            isinstance(vehicles_count, bool)
            or not isinstance(vehicles_count, numbers.Integral)
            or not 0 <= vehicles_count <= MAX_VEHICLES
        ):
            raise ValueError(
                f"vehicles_count must be an integer from 0 to {MAX_VEHICLES}, "
                f"got {vehicles_count!r}"
            )
        check_laps(laps)
        if max_steps is None:
            max_steps = math.ceil(SECONDS_PER_LAP / STEP_SECONDS * laps)
        if isinstance(max_steps, bool) or not isinstance(max_steps, numbers.Integral):
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        self.loop = LoopMap(vehicles=int(vehicles_count), traffic_speed=float(traffic_speed))
        self.laps = float(laps)
        self.max_steps = int(max_steps)
        self.route_length = self.laps * self.loop.length
        self.dt = STEP_SECONDS
        self.render_mode = None

        self._observer = Observer(self.loop)
        self.observation_space = self._observer.space()
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        # Farthest the ego can move in one step (50 m/s), plus slack.
        self._tracker = ProgressTracker(self.loop, 50.0 * self.dt + 5.0)

        import_smarts("smarts")
        redirect_smarts_user_dir()
        self._scenario = str(ensure_built(self.loop))
        self._hiway: Any = None
        self._finalizer: weakref.finalize | None = None
        self._steps: int | None = None
        self._ended = False
        self._open()

    # ------------------------------------------------------------------------- lifecycle

    def _open(self) -> None:
        with _stdio_with_fileno():
            self._hiway = _hiway_env(self._scenario, seed=0)
        # One Scenario object for every reset. HiWayEnvV1 otherwise draws a new one from its
        # iterator each time, re-reading the road map (with two gc.collect() calls): 0.85 s of
        # a 1.0 s reset here, against 0.15 s when the object is passed back (measured).
        from smarts.core.scenario import Scenario

        self._scenario_object = next(Scenario.scenario_variations([self._scenario], [AGENT]))
        # Closes SMARTS (and SUMO) if this env is collected or the interpreter exits unclosed.
        self._finalizer = weakref.finalize(self, self._hiway.close)

    def close(self) -> None:
        if self._finalizer is not None:
            self._finalizer()  # runs hiway.close() once, then detaches
        self._hiway = self._finalizer = None
        self._steps = None

    def _call(self, method: str, *args: Any, **kwargs: Any) -> Any:
        """``self._hiway.<method>(...)``; on any exception, close the simulation first."""
        try:
            with warnings.catch_warnings(), _stdio_with_fileno():
                warnings.filterwarnings("ignore", message=DEPRECATION)
                return getattr(self._hiway, method)(*args, **kwargs)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------------- gym API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if self._hiway is None:
            self._open()
        # SMARTS draws SUMO's seed and its own randomness from Python's global generator:
        # seeding it from ours makes every episode a function of the reset seed.
        import_smarts("smarts.core").seed(int(self.np_random.integers(2**31)))
        observations, _ = self._call("reset", options={"scenario": self._scenario_object})
        raw = observations[AGENT]
        self._steps, self._ended = 0, False
        state = self._observer.state(raw)
        self._tracker.reset(state.x)
        obs = self._observer.observe(raw, state, 0.0)
        return obs, self._info(state, progress_delta=0.0, lap_complete=False, env_reward=0.0)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._steps is None:
            raise RuntimeError("SmartsLoopEnv.step() called before reset() (or after close())")
        if self._ended:  # SMARTS has removed the ego: there is nothing left to step
            raise RuntimeError("SmartsLoopEnv.step() called after the episode ended; reset()")
        a = np.clip(np.asarray(action, dtype=np.float32).reshape(2), -1.0, 1.0)
        # [throttle, brake, steering] for SMARTS, whose positive steering turns right.
        control = np.array([max(a[0], 0.0), max(-a[0], 0.0), -a[1]], dtype=np.float32)
        observations, rewards, dones, _, _ = self._call("step", {AGENT: control})
        raw = observations[AGENT]
        env_reward = float(rewards[AGENT])
        self._steps += 1

        state = self._observer.state(raw)
        progress_delta = self._tracker.update(state.x)
        lap_complete = self._tracker.progress >= self.route_length
        fraction = min(self._tracker.progress / self.route_length, 1.0)
        obs = self._observer.observe(raw, state, fraction)
        terminated = bool(
            state.crashed or state.off_road or lap_complete or dones.get(AGENT, False)
        )
        truncated = not terminated and self._steps >= self.max_steps
        self._ended = terminated
        info = self._info(state, progress_delta, lap_complete, env_reward)
        return obs, env_reward, terminated, truncated, info

    def _info(
        self, state: EgoState, progress_delta: float, lap_complete: bool, env_reward: float
    ) -> dict[str, Any]:
        return {
            "crashed": state.crashed,
            "on_road": not state.off_road,
            "lane_offset": abs(state.lane_lateral),
            "progress": self._tracker.progress,
            "progress_delta": progress_delta,
            "route_length": self.route_length,
            "lap_complete": bool(lap_complete),
            "half_road_width": self.loop.half_road_width,
            "half_lane_width": self.loop.half_lane_width,
            "speed": state.speed,
            "heading_error": state.heading_error,
            "time": self._steps * self.dt,
            "env_reward": env_reward,
        }
