"""The SMARTS loop: its description, its centre-line geometry, and its SUMO plain-XML map.

Pure Python (no SMARTS, no SUMO): the same description gives the map that ``netconvert``
builds and the exact geometry the env measures progress and lane offsets with.

The loop is a stadium driven counter-clockwise (SUMO drives on the right, so the rightmost
lane, SUMO index 0, is the outer one). Its road centre line, in map coordinates [m]:

====  ==========================================  ========================================
edge  centre line                                 route coordinate x (0 at the origin)
====  ==========================================  ========================================
S     straight (0, 0) -> (ls, 0), heading east     x = px
E     half circle, centre (ls, r), -90° -> 90°      x = ls + r (θ + π/2)
N     straight (ls, 2r) -> (0, 2r), heading west   x = ls + π r + (ls - px)
W     half circle, centre (0, r), 90° -> 270°       x = 2 ls + π r + r (θ - π/2)
====  ==========================================  ========================================

with θ the polar angle of the point about the arc's centre. The loop length is
``L = 2 ls + 2 π r``. The lateral coordinate is positive to the left of the direction of travel
(towards the inside): ``lat = py`` on S, ``2r - py`` on N, ``r - |p - c|`` on the arcs. Lane
``i`` (0 = rightmost) has its centre at ``lat = (i - (n - 1)/2) w``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

import numpy as np

MAX_VEHICLES = 30
ARC_POINTS = 128  # polyline points per half circle in the SUMO map: chord sag r(1 - cos(π/256))


@dataclass(frozen=True)
class LoopMap:
    """A closed multi-lane loop with looping traffic, in the spirit of DAI-2020's "loop".

    Args:
        straight: length of each of the two straights [m].
        radius: radius of the road centre line on the two half circles [m].
        lanes: number of lanes.
        lane_width: lane width [m].
        speed_limit: the road's speed limit [m/s] (the ego starts at it).
        vehicles: number of traffic vehicles, ``L / vehicles`` apart round the loop, the
            first one ``lead`` metres ahead of the ego in its lane, the others cycling
            through the lanes.
        traffic_speed: traffic's desired speed as a fraction of the speed limit.
        ego_lane: the ego's start lane (0 = rightmost).
        ego_offset: where the ego's front bumper starts on edge S [m].
        lead: distance from the ego's start to the first traffic vehicle's [m].

    Example:
        >>> loop = LoopMap()
        >>> round(loop.length, 2), round(loop.half_road_width, 6), loop.lane_centre(0)
        (308.5, 4.8, -3.2)
        >>> x, lat, heading = loop.project(np.array([10.0, 1.0]))
        >>> float(x), float(lat), float(heading)
        (10.0, 1.0, 0.0)
    """

    straight: float = 60.0
    radius: float = 30.0
    lanes: int = 3
    lane_width: float = 3.2
    speed_limit: float = 15.0
    vehicles: int = 3
    traffic_speed: float = 0.6
    ego_lane: int = 1
    ego_offset: float = 5.0
    lead: float = 30.0

    def __post_init__(self) -> None:
        for name in ("straight", "radius", "lane_width", "speed_limit", "traffic_speed"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not isinstance(self.lanes, int) or not 1 <= self.lanes <= 6:
            raise ValueError(f"lanes must be an integer from 1 to 6, got {self.lanes!r}")
        if not isinstance(self.vehicles, int) or not 0 <= self.vehicles <= MAX_VEHICLES:
            raise ValueError(
                f"vehicles must be an integer from 0 to {MAX_VEHICLES}, got {self.vehicles!r}"
            )
        if not isinstance(self.ego_lane, int) or not 0 <= self.ego_lane < self.lanes:
            raise ValueError(
                f"ego_lane must be an integer from 0 to {self.lanes - 1}, got {self.ego_lane!r}"
            )
        if self.radius <= self.half_road_width + 1.0:
            raise ValueError(
                f"radius must exceed half the road width + 1 m ({self.half_road_width + 1.0}), "
                f"got {self.radius!r}"
            )
        if not 0 < self.lead < self.length:
            raise ValueError(f"lead must be in (0, {self.length}), got {self.lead!r}")
        if not 0 < self.ego_offset < self.straight:
            raise ValueError(f"ego_offset must be in (0, {self.straight}), got {self.ego_offset!r}")

    # ----------------------------------------------------------------------------- geometry

    @property
    def length(self) -> float:
        """``L = 2 ls + 2 π r``, the loop length along the road centre line [m]."""
        return 2.0 * self.straight + 2.0 * math.pi * self.radius

    @property
    def half_road_width(self) -> float:
        return 0.5 * self.lanes * self.lane_width

    @property
    def half_lane_width(self) -> float:
        return 0.5 * self.lane_width

    def lane_centre(self, lane: int) -> float:
        """Lateral coordinate of lane ``lane``'s centre (0 = rightmost) [m]."""
        return (lane - 0.5 * (self.lanes - 1)) * self.lane_width

    def key(self) -> str:
        """A stable text form of the description (the build cache's key)."""
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Route coordinate x, lateral coordinate and centre-line heading of ``points`` (..., 2).

        The heading is the direction of travel at the projection, counter-clockwise from east
        [rad]; the nearest part of the stadium is chosen (the straights for 0 <= px <= ls).
        """
        p = np.asarray(points, dtype=np.float64)
        px, py = p[..., 0], p[..., 1]
        ls, r = self.straight, self.radius
        east = px > ls
        west = px < 0.0
        south = ~east & ~west & (py < r)
        cx = np.where(east, ls, 0.0)
        theta = np.arctan2(py - r, px - cx)  # (-π, π]
        theta_w = np.where(theta < 0.0, theta + 2.0 * math.pi, theta)  # W arc: [π/2, 3π/2]
        dist = np.hypot(px - cx, py - r)
        arc = ~south & (east | west)
        x_arc = np.where(
            east,
            ls + r * (theta + 0.5 * math.pi),
            2 * ls + math.pi * r + r * (theta_w - 0.5 * math.pi),
        )
        x = np.where(south, px, np.where(arc, x_arc, ls + math.pi * r + (ls - px)))
        lat = np.where(south, py, np.where(arc, r - dist, 2.0 * r - py))
        heading_arc = np.where(east, theta, theta_w) + 0.5 * math.pi
        heading = np.where(south, 0.0, np.where(arc, heading_arc, math.pi))
        return np.mod(x, self.length), lat, heading

    def position(self, x: float, lat: float) -> np.ndarray:
        """Map point ``(2,)`` at route coordinate ``x`` and lateral ``lat`` (inverse of project)."""
        ls, r = self.straight, self.radius
        x = x % self.length
        if x < ls:
            return np.array([x, lat])
        x -= ls
        if x < math.pi * r:
            a = x / r - 0.5 * math.pi
            return np.array([ls + (r - lat) * math.cos(a), r + (r - lat) * math.sin(a)])
        x -= math.pi * r
        if x < ls:
            return np.array([ls - x, 2.0 * r - lat])
        a = (x - ls) / r + 0.5 * math.pi
        return np.array([(r - lat) * math.cos(a), r + (r - lat) * math.sin(a)])

    def gap(self, x_from: float, x_to: float) -> float:
        """Signed distance from ``x_from`` to ``x_to`` along the loop, wrapped to [-L/2, L/2)."""
        d = (x_to - x_from) % self.length
        return d - self.length if d >= 0.5 * self.length else d

    def edge_at(self, x: float) -> tuple[str, float]:
        """The SUMO edge at route coordinate ``x`` and the offset into it there [m] (SUMO's lane
        positions run along the edge's centre line, whatever the lane)."""
        ls, r = self.straight, self.radius
        x = x % self.length
        arc = math.pi * r
        segments = [("S", 0.0, ls), ("E", ls, arc), ("N", ls + arc, ls), ("W", 2 * ls + arc, arc)]
        edge, start, length = next(seg for seg in segments if x < seg[1] + seg[2] or seg[0] == "W")
        # SUMO measures every lane of an edge by the edge's centre-line length, inner and outer
        # alike; the junctions take a few decimetres off each end.
        offset = min(max(x - start, 1.0), length - 2.0)
        return edge, offset

    # -------------------------------------------------------------------- SUMO plain XML

    def sumo_nodes(self) -> str:
        """SUMO plain-XML nodes (``*.nod.xml``): the four ends of the straights."""
        ls, r = self.straight, self.radius
        nodes = {"sw": (0.0, 0.0), "se": (ls, 0.0), "ne": (ls, 2 * r), "nw": (0.0, 2 * r)}
        rows = "".join(
            f'    <node id="{n}" x="{x:.3f}" y="{y:.3f}" type="priority"/>\n'
            for n, (x, y) in nodes.items()
        )
        return f"<nodes>\n{rows}</nodes>\n"

    def sumo_edges(self) -> str:
        """SUMO plain-XML edges (``*.edg.xml``): two straights and two polyline half circles,
        each ``shape`` being the road's centre line (``spreadType="center"``)."""
        ls, r = self.straight, self.radius

        def arc(cx: float, a0: float) -> str:
            angles = a0 + math.pi * np.arange(ARC_POINTS + 1) / ARC_POINTS
            return " ".join(f"{cx + r * math.cos(a):.3f},{r + r * math.sin(a):.3f}" for a in angles)

        edges = [
            ("S", "sw", "se", None),
            ("E", "se", "ne", arc(ls, -0.5 * math.pi)),
            ("N", "ne", "nw", None),
            ("W", "nw", "sw", arc(0.0, 0.5 * math.pi)),
        ]
        rows = ""
        for edge, a, b, shape in edges:
            rows += (
                f'    <edge id="{edge}" from="{a}" to="{b}" numLanes="{self.lanes}" '
                f'speed="{self.speed_limit}" width="{self.lane_width}" spreadType="center"'
                + (f' shape="{shape}"' if shape else "")
                + "/>\n"
            )
        return f"<edges>\n{rows}</edges>\n"

    def traffic_starts(self) -> list[tuple[str, int, float]]:
        """``(edge, lane, offset)`` of each traffic vehicle: vehicle k at route coordinate
        ``ego_offset + lead + k L / vehicles``, in lane ``(ego_lane + k) % lanes``."""
        starts = []
        for k in range(self.vehicles):
            lane = (self.ego_lane + k) % self.lanes
            x = self.ego_offset + self.lead + self.length * k / self.vehicles
            edge, offset = self.edge_at(x)
            starts.append((edge, lane, round(offset, 3)))
        return starts
