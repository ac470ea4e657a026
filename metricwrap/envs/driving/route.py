"""The closed loop as a route: a coordinate along it, and progress made on it.

Pure geometry over highway-env's road network, duck-typed (``graph[from][to]`` is a list of
lanes with ``length``, ``local_coordinates(position) -> (s, lateral)`` and
``position(s, lateral)``), so this module imports nothing from highway-env.

Route coordinate. The loop is a cycle of segments ``a->b->...->a``; each segment has one lane
per lane id, and the lanes of a segment differ in length (on an arc the outer lane is longer).
highway-env's racetrack lanes overlap at some joins (lane 1 of ``g->h`` runs 2.6 m into
``h->i``), so each lane's first ``trim`` metres, which the previous lane of the same id already
covers, are not counted twice. A vehicle at lane-local abscissa ``s`` on lane ``(u, v, i)`` of
segment ``k`` sits at

    x = offset_k + (s - trim) * ref_k / (length - trim),
    ref_k = mean over lanes of (length - trim),

that is, its fraction along its own lane mapped onto the segment's reference (the road's centre
line for concentric arcs, where length is proportional to radius). The loop length is
``L = sum_k ref_k``. Mapping by fraction makes ``x`` continuous when the vehicle passes from
one segment to the next, and when it changes lane up to the small angular mismatches of
highway-env's arcs (below a metre).
"""

from __future__ import annotations

import math
import numbers
from typing import Any

LaneIndex = tuple[str, str, int]


class LoopRoute:
    """The loop of a road network, with a coordinate ``x`` in metres along its centre line.

    Args:
        graph: ``network.graph`` of a highway-env ``RoadNetwork`` forming one simple cycle.
        start: the node where the coordinate is 0.

    Attributes:
        length: ``L``, the loop length along the reference line [m].
        segments: the ``(from, to)`` pairs in driving order.
    """

    def __init__(self, graph: dict[str, dict[str, list[Any]]], start: str = "a") -> None:
        segments: list[tuple[str, str]] = []
        node = start
        while True:
            successors = list(graph.get(node, {}))
            if len(successors) != 1:
                raise ValueError(
                    f"road network is not a simple loop: node {node!r} has successors "
                    f"{successors}, expected exactly one"
                )
            segments.append((node, successors[0]))
            node = successors[0]
            if node == start:
                break
            if len(segments) > len(graph):
                raise ValueError(f"road network never returns to the start node {start!r}")
        self.segments = segments
        # Per lane index: (offset - trim * scale, scale = ref/(length - trim), lane, next index).
        self._lanes: dict[LaneIndex, tuple[float, float, Any, LaneIndex]] = {}
        # Per lane index: lateral position of the lane centre from the road centre [m].
        self._centre_offset: dict[LaneIndex, float] = {}
        # Per lane index: half the width of the whole road there [m].
        self._half_width: dict[LaneIndex, float] = {}
        # trim: where the end of the previous segment's lane (same id) falls on this lane.
        trims: dict[LaneIndex, float] = {}
        for k, (u, v) in enumerate(segments):
            prev_u, prev_v = segments[k - 1]
            prev_lanes = graph[prev_u][prev_v]
            for i, lane in enumerate(graph[u][v]):
                prev = prev_lanes[min(i, len(prev_lanes) - 1)]
                s_join, lat_join = lane.local_coordinates(prev.position(prev.length, 0.0))
                joined = abs(float(lat_join)) < 0.5 * float(lane.width_at(0.0))
                trim = min(max(float(s_join), 0.0), 0.5 * float(lane.length)) if joined else 0.0
                trims[(u, v, i)] = trim
        offset = 0.0
        for k, (u, v) in enumerate(segments):
            lanes = graph[u][v]
            kept = [float(lane.length) - trims[(u, v, i)] for i, lane in enumerate(lanes)]
            ref = sum(kept) / len(kept)
            nxt_u, nxt_v = segments[(k + 1) % len(segments)]
            n_next = len(graph[nxt_u][nxt_v])
            # Lateral centre of each lane seen from lane 0 at mid-segment; the road centre is
            # their mean (highway-env's lanes share the lateral axis of a segment).
            mids = [
                float(lanes[0].local_coordinates(lane.position(lane.length / 2, 0.0))[1])
                for lane in lanes
            ]
            road_centre = sum(mids) / len(mids)
            # Half road width = farthest lane centre from the road centre + half a lane.
            half_width = max(
                abs(m - road_centre) + float(lane.width_at(0.0)) / 2 for m, lane in zip(mids, lanes)
            )
            for i, lane in enumerate(lanes):
                nxt = (nxt_u, nxt_v, min(i, n_next - 1))
                scale = ref / kept[i]
                self._lanes[(u, v, i)] = (offset - trims[(u, v, i)] * scale, scale, lane, nxt)
                self._centre_offset[(u, v, i)] = mids[i] - road_centre
                self._half_width[(u, v, i)] = half_width
            offset += ref
        self.length = offset

    def coordinate(self, lane_index: LaneIndex, s: float) -> float:
        """``x`` of lane-local abscissa ``s`` on ``lane_index`` [m], in about ``[0, L)``.

        ``s`` slightly outside ``[0, length]`` maps slightly outside the segment; callers take
        differences through :meth:`gap`, which wraps.
        """
        base, scale, _, _ = self._lanes[lane_index]
        return base + s * scale

    def gap(self, x_from: float, x_to: float) -> float:
        """Signed distance from ``x_from`` to ``x_to`` along the loop, wrapped to [-L/2, L/2)."""
        d = (x_to - x_from) % self.length
        return d - self.length if d >= 0.5 * self.length else d

    def road_lateral(self, lane_index: LaneIndex, lateral: float) -> float:
        """Lateral position from the road's centre line [m], from a lane-local lateral."""
        return lateral + self._centre_offset[lane_index]

    def half_width(self, lane_index: LaneIndex) -> float:
        """Half the width of the road (all its lanes) at the segment of ``lane_index`` [m]."""
        return self._half_width[lane_index]

    def point_ahead(self, lane_index: LaneIndex, s: float, distance: float) -> Any:
        """World position of the lane centre ``distance`` metres ahead of ``s`` on the lane.

        Follows the same lane id into the next segments: ``s' = s + d``, and while ``s'``
        passes the end of a lane, ``s' -= length`` and move to the next segment.
        """
        _, _, lane, nxt = self._lanes[lane_index]
        s_ahead = max(s, 0.0) + distance
        while s_ahead > lane.length:
            s_ahead -= lane.length
            _, _, lane, nxt = self._lanes[nxt]
        return lane.position(s_ahead, 0.0)


class ProgressTracker:
    """Distance made good along the loop since reset; driving backwards gains nothing.

    With ``d_t`` the signed wrapped step ``gap(x_{t-1}, x_t)`` and ``T_t = sum_{k<=t} d_k`` the
    signed distance travelled, progress is the high-water mark

        P_t = max(P_{t-1}, T_t),       progress_delta_t = P_t - P_{t-1} >= 0,

    so ground lost by reversing must be driven again before progress grows, and
    oscillating back and forth earns nothing. A step longer than ``max_step`` metres cannot be
    driven (it would mean a lane re-assignment across the track) and counts as 0.

    Args:
        route: the loop.
        max_step: the largest physically possible distance in one env step [m].
    """

    def __init__(self, route: LoopRoute, max_step: float) -> None:
        if not max_step > 0:
            raise ValueError(f"max_step must be > 0 metres, got {max_step!r}")
        self.route = route
        self.max_step = float(max_step)
        self.progress = 0.0
        self._travel = 0.0
        self._x = 0.0

    def reset(self, x: float) -> None:
        self.progress = 0.0
        self._travel = 0.0
        self._x = x

    def update(self, x: float) -> float:
        """Advance to coordinate ``x``; return this step's progress increment [m]."""
        d = self.route.gap(self._x, x)
        self._x = x
        if math.fabs(d) > self.max_step:
            d = 0.0
        self._travel += d
        if self._travel <= self.progress:
            return 0.0
        delta = self._travel - self.progress
        self.progress = self._travel
        return delta


def check_laps(laps: Any) -> None:
    """A loop's episode length in laps must be a finite number > 0 (both driving loops).

    Example:
        >>> check_laps(0.25)
        >>> check_laps(0)
        Traceback (most recent call last):
        ...
        ValueError: laps must be a finite number > 0 (e.g. 1, 2, 0.25), got 0
    """
    if (
        isinstance(laps, bool)
        or not isinstance(laps, numbers.Real)
        or not math.isfinite(laps)
        or laps <= 0
    ):
        raise ValueError(f"laps must be a finite number > 0 (e.g. 1, 2, 0.25), got {laps!r}")
