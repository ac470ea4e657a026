"""The driving loop's observation: a short float32 vector computed from road and vehicle objects.

highway-env's default racetrack observation is an occupancy grid whose road layer costs about
three quarters of a step; this one costs a few lane projections. All features are scaled to
about [-1, 1] on a sane trajectory and clipped to ``[-BOUND, BOUND]``.

Layout (``size = 4 + 2 * len(lookahead) + 4 * observed_vehicles``; 24 by default):

====================  =========================================================================
index                 feature
====================  =========================================================================
0                     ego speed / SPEED_SCALE (signed: negative when reversing)
1                     heading error: ego heading - lane heading at the ego's abscissa [rad]
2                     signed lateral offset from the lane centre / half lane width
3                     signed lateral offset from the road centre / half road width (|.|>1: off)
4 .. 4+2n-1           for each look-ahead distance d: the lane centre d metres ahead along the
                      ego's lane, in the ego frame (x forward, y left), as (x/d, y/d)
then 4 per vehicle    nearest ``observed_vehicles`` others by along-route distance, nearest
                      first, each (present, gap / SENSE_RANGE, lateral gap / half road width,
                      (speed - ego speed) / SPEED_SCALE); zeros when fewer are within range
====================  =========================================================================

The ego frame rotation is ``x = cos(h) dX + sin(h) dY``, ``y = -sin(h) dX + cos(h) dY`` for a
world offset (dX, dY) and ego heading h.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from metricwrap.envs.driving.route import LaneIndex, LoopRoute

SPEED_SCALE = 10.0  # [m/s] the racetrack's speed limit
SENSE_RANGE = 50.0  # [m] along-route distance within which other vehicles are observed
BOUND = 10.0  # clip bound of every feature
DEFAULT_LOOKAHEAD = (5.0, 10.0, 20.0, 30.0)  # [m]


def checked_layout(
    observed_vehicles: int, lookahead: Sequence[float]
) -> tuple[int, tuple[float, ...]]:
    """The observation layout's two knobs, validated (shared by the driving loops' observers).

    Example:
        >>> checked_layout(3, [5, 10])
        (3, (5.0, 10.0))
    """
    if observed_vehicles < 0:
        raise ValueError(f"observed_vehicles must be >= 0, got {observed_vehicles!r}")
    if not lookahead or any(not d > 0 for d in lookahead):
        raise ValueError(f"lookahead must be positive distances in metres, got {lookahead!r}")
    return int(observed_vehicles), tuple(float(d) for d in lookahead)


class Observer:
    """Builds the observation vector of the ego vehicle.

    Args:
        route: the loop, for along-route coordinates and look-ahead points.
        observed_vehicles: K, how many nearest other vehicles are described.
        lookahead: distances ahead along the lane where the lane centre is sampled [m].
    """

    def __init__(
        self,
        route: LoopRoute,
        observed_vehicles: int = 3,
        lookahead: Sequence[float] = DEFAULT_LOOKAHEAD,
    ) -> None:
        self.route = route
        self.observed_vehicles, self.lookahead = checked_layout(observed_vehicles, lookahead)
        self.size = 4 + 2 * len(self.lookahead) + 4 * self.observed_vehicles

    def space(self) -> spaces.Box:
        return spaces.Box(-BOUND, BOUND, shape=(self.size,), dtype=np.float32)

    def observe(
        self,
        ego: Any,
        lane_index: LaneIndex,
        s: float,
        lateral: float,
        heading_error: float,
        x: float,
        others: Sequence[Any],
    ) -> np.ndarray:
        """Observation ``(size,)`` float32 of ``ego``.

        ``lane_index, s, lateral, heading_error`` are the ego's lane-local state and ``x`` its
        route coordinate (the env computes them once per step for the info too); ``others`` are
        the other vehicles on the road.
        """
        route = self.route
        half_lane = 0.5 * float(ego.lane.width_at(s))
        half_road = route.half_width(lane_index)
        road_lat = route.road_lateral(lane_index, lateral)
        speed = float(ego.speed)
        features = [
            speed / SPEED_SCALE,
            heading_error,
            lateral / half_lane,
            road_lat / half_road,
        ]

        px, py = float(ego.position[0]), float(ego.position[1])
        c, sn = math.cos(ego.heading), math.sin(ego.heading)
        for d in self.lookahead:
            point = route.point_ahead(lane_index, s, d)
            dx, dy = float(point[0]) - px, float(point[1]) - py
            features.append((c * dx + sn * dy) / d)
            features.append((-sn * dx + c * dy) / d)

        if self.observed_vehicles:
            near = []
            for v in others:
                s_v, lat_v = v.lane.local_coordinates(v.position)
                gap = route.gap(x, route.coordinate(v.lane_index, s_v))
                if math.fabs(gap) <= SENSE_RANGE:
                    lat_gap = route.road_lateral(v.lane_index, lat_v) - road_lat
                    near.append((math.fabs(gap), gap, lat_gap, float(v.speed) - speed))
            near.sort()
            for _, gap, lat_gap, dv in near[: self.observed_vehicles]:
                features += (1.0, gap / SENSE_RANGE, lat_gap / half_road, dv / SPEED_SCALE)
            features += [0.0] * (
                4 * (self.observed_vehicles - min(len(near), self.observed_vehicles))
            )

        obs = np.asarray(features, dtype=np.float32)
        return np.clip(obs, -BOUND, BOUND, out=obs)
