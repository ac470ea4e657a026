"""An exact, faster closest-lane lookup for highway-env road networks.

``RoadNetwork.get_closest_lane_index(position, heading)`` is called for every vehicle at every
simulation step and evaluates every lane of the network (18 on the racetrack): about 60 % of a
step once the occupancy-grid observation is gone. It returns

    argmin_l D_l,    D_l = |r_l| + max(s_l - length_l, 0) + max(-s_l, 0) + |angle_l|

with ``(s_l, r_l)`` the lane-local coordinates and ``angle_l`` the heading error (absent when
``heading`` is None), ties going to the first lane in the graph's order.

Lower bound. The positional part of ``D_l`` is at least the Euclidean distance from the point
to the lane's centre line: on a straight lane it is the L1 norm of (r, overshoot); on an arc,
going radially (|r|) then along the arc (overshoot) is a path to the nearest end, longer than
the straight line. Cut each centre line into pieces of at most ``PIECE`` metres of arc length;
a piece of arc length c lies within c/2 of its middle point m (distance along the curve bounds
the straight one), so for every lane

    D_l >= B_l = max(0, min over its pieces of (|p - m| - c/2)).

Search. Evaluate ``D_l`` in increasing order of ``B_l`` and stop at the first lane whose
bound exceeds the best distance found: the remaining lanes cannot beat it. Ties are resolved
on the graph order exactly as highway-env does, so the answer is identical.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

PIECE = 8.0  # [m] arc length of a centre-line piece: small enough to keep bounds tight


class ClosestLane:
    """Drop-in replacement for ``network.get_closest_lane_index`` of one road network.

    Args:
        network: a highway-env ``RoadNetwork``; its lanes must not change afterwards.
    """

    def __init__(self, network: Any) -> None:
        self.indexes: list[tuple[str, str, int]] = []
        self.lanes: list[Any] = []
        middles, half_lengths, owners = [], [], []
        for _from, to_dict in network.graph.items():
            for _to, lanes in to_dict.items():
                for _id, lane in enumerate(lanes):
                    k = len(self.lanes)
                    self.indexes.append((_from, _to, _id))
                    self.lanes.append(lane)
                    n = max(1, math.ceil(float(lane.length) / PIECE))
                    c = float(lane.length) / n
                    for j in range(n):
                        middles.append(np.asarray(lane.position((j + 0.5) * c, 0.0), dtype=float))
                        half_lengths.append(0.5 * c)
                        owners.append(k)
        self._middles = np.array(middles)  # (P, 2)
        self._half = np.array(half_lengths)  # (P,)
        owners_arr = np.array(owners)
        # Pieces are stored lane by lane: reduceat over each lane's first piece gives B_l.
        self._starts = np.flatnonzero(np.r_[True, owners_arr[1:] != owners_arr[:-1]])

    def __call__(self, position: np.ndarray, heading: float | None = None) -> tuple[str, str, int]:
        gaps = (
            np.hypot(self._middles[:, 0] - position[0], self._middles[:, 1] - position[1])
            - self._half
        )
        bounds = np.minimum.reduceat(gaps, self._starts)
        best_d, best_k = math.inf, -1
        for k in np.argsort(bounds, kind="stable").tolist():
            if bounds[k] > best_d:
                break
            lane = self.lanes[k]
            if heading is None:
                d = lane.distance(position)
            else:
                d = lane.distance_with_heading(position, heading)
            # First lane in graph order wins a tie, as np.argmin does in highway-env.
            if d < best_d or (d == best_d and k < best_k):
                best_d, best_k = d, k
        return self.indexes[best_k]
