"""From a raw SMARTS observation of the ego to a flat float32 vector and the ego's loop state.

SMARTS's own observation is a nested record (ego state, neighbours, events, waypoints ...);
this adapter keeps what a policy and the metric need, measured on the loop's exact centre-line
geometry (:class:`~metricwrap.envs.smarts.loop.LoopMap`; it matches SMARTS's own lane
coordinates within 5 cm, tested). SMARTS's heading is counter-clockwise from north; the loop's
is counter-clockwise from east, so ``heading = smarts_heading + π/2``.

Layout (``size = 5 + 2 * len(lookahead) + 4 * observed_vehicles``; 25 by default), features
scaled to about [-1, 1] and clipped to ``[-BOUND, BOUND]``, the same as
``metricwrap/DrivingLoop-v0``'s plus route progress:

====================  =========================================================================
index                 feature
====================  =========================================================================
0                     ego speed / speed limit
1                     heading error: ego heading - centre-line heading [rad], in (-π, π]
2                     signed lateral offset from the nearest lane's centre / half lane width
3                     signed lateral offset from the road centre / half road width (|.|>1: off)
4 .. 4+2n-1           for each look-ahead distance d: the nearest lane's centre d metres further
                      along the loop, in the ego frame (x forward, y left), as (x/d, y/d)
then 4 per vehicle    nearest ``observed_vehicles`` others by along-route distance, nearest
                      first, each (present, gap / SENSE_RANGE, lateral gap / half road width,
                      (speed - ego speed) / speed limit); zeros when fewer are within range
last                  route progress / route length
====================  =========================================================================
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from metricwrap.envs.driving.observation import BOUND, DEFAULT_LOOKAHEAD, checked_layout
from metricwrap.envs.smarts.loop import LoopMap

SENSE_RANGE = 50.0  # [m] along-route distance within which other vehicles are observed


@dataclass(frozen=True)
class EgoState:
    """The ego on the loop: route coordinate ``x`` [m], lateral offsets [m], heading error
    [rad], speed [m/s], the lane it is nearest to, and SMARTS's events for this step."""

    x: float
    road_lateral: float
    lane: int
    lane_lateral: float
    heading_error: float
    speed: float
    crashed: bool
    off_road: bool


class Observer:
    """Builds the observation vector and the :class:`EgoState` from a raw SMARTS observation.

    Args:
        loop: the loop's description and geometry.
        observed_vehicles: K, how many nearest other vehicles are described.
        lookahead: distances ahead along the loop where the lane centre is sampled [m].

    Example:
        >>> Observer(LoopMap()).space().shape
        (25,)
    """

    def __init__(
        self,
        loop: LoopMap,
        observed_vehicles: int = 3,
        lookahead: Sequence[float] = DEFAULT_LOOKAHEAD,
    ) -> None:
        self.loop = loop
        self.observed_vehicles, self.lookahead = checked_layout(observed_vehicles, lookahead)
        self.size = 5 + 2 * len(self.lookahead) + 4 * self.observed_vehicles

    def space(self) -> spaces.Box:
        return spaces.Box(-BOUND, BOUND, shape=(self.size,), dtype=np.float32)

    def state(self, raw: Any) -> EgoState:
        """The ego's loop state from SMARTS's ``Observation`` of it."""
        loop = self.loop
        ego = raw.ego_vehicle_state
        x, lat, centre_heading = loop.project(np.asarray(ego.position[:2], dtype=np.float64))
        lat = float(lat)
        lane = min(max(round(lat / loop.lane_width + 0.5 * (loop.lanes - 1)), 0), loop.lanes - 1)
        heading = float(ego.heading) + 0.5 * math.pi
        heading_error = math.remainder(heading - float(centre_heading), 2.0 * math.pi)
        events = raw.events
        return EgoState(
            x=float(x),
            road_lateral=lat,
            lane=int(lane),
            lane_lateral=lat - loop.lane_centre(lane),
            heading_error=heading_error,
            speed=float(ego.speed),
            crashed=len(events.collisions) > 0,
            off_road=bool(events.off_road),
        )

    def observe(self, raw: Any, state: EgoState, progress_fraction: float) -> np.ndarray:
        """Observation ``(size,)`` float32 of the ego in state ``state``."""
        loop = self.loop
        ego = raw.ego_vehicle_state
        features = [
            state.speed / loop.speed_limit,
            state.heading_error,
            state.lane_lateral / loop.half_lane_width,
            state.road_lateral / loop.half_road_width,
        ]
        # Ego frame: x = cos(h) dX + sin(h) dY, y = -sin(h) dX + cos(h) dY.
        px, py = float(ego.position[0]), float(ego.position[1])
        h = float(ego.heading) + 0.5 * math.pi
        c, sn = math.cos(h), math.sin(h)
        centre = loop.lane_centre(state.lane)
        for d in self.lookahead:
            qx, qy = loop.position(state.x + d, centre)
            dx, dy = qx - px, qy - py
            features += ((c * dx + sn * dy) / d, (-sn * dx + c * dy) / d)

        if self.observed_vehicles:
            features += self._neighbours(raw.neighborhood_vehicle_states or (), state)
        features.append(progress_fraction)
        obs = np.asarray(features, dtype=np.float32)
        return np.clip(obs, -BOUND, BOUND, out=obs)

    def _neighbours(self, others: Sequence[Any], state: EgoState) -> list[float]:
        loop = self.loop
        near = []
        if others:
            xy = np.array([v.position[:2] for v in others], dtype=np.float64)
            xs, lats, _ = loop.project(xy)
            for v, x_v, lat_v in zip(others, xs, lats):
                gap = loop.gap(state.x, float(x_v))
                if math.fabs(gap) <= SENSE_RANGE:
                    near.append((math.fabs(gap), gap, float(lat_v), float(v.speed)))
        near.sort()
        features: list[float] = []
        for _, gap, lat_v, speed in near[: self.observed_vehicles]:
            features += (
                1.0,
                gap / SENSE_RANGE,
                (lat_v - state.road_lateral) / loop.half_road_width,
                (speed - state.speed) / loop.speed_limit,
            )
        return features + [0.0] * (4 * self.observed_vehicles - len(features))
