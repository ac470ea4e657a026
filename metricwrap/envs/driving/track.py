"""highway-env's racetrack scene, with an exact number of other vehicles.

This is the only module that imports highway-env; :mod:`metricwrap.envs.driving.env` imports
it when a :class:`DrivingLoopEnv` is built, so ``import metricwrap`` works without the extra.

highway-env's ``RacetrackEnv`` places one vehicle ahead of the ego plus a random number
``integers(other_vehicles)`` of others, silently dropping any within 20 m of a placed one, so
the count varies between episodes. Here the road, the vehicle models (the ego's kinematic
bicycle, ``IDMVehicle`` traffic), the reward and the ego's start are highway-env's own; only the
placement is redone so that exactly ``vehicles_count`` others are on the loop, and the road
network's closest-lane lookup is replaced by an exact faster one (:mod:`.lane_index`).
"""

from __future__ import annotations

import numpy as np
from highway_env.envs.racetrack_env import RacetrackEnv
from highway_env.vehicle.behavior import IDMVehicle

from metricwrap.envs.driving.lane_index import ClosestLane

MIN_SPAWN_GAP = 20.0  # [m] as highway-env: no vehicle spawns within this of another
SPAWN_TRIES = 200  # per vehicle; the loop holds far more than MAX_VEHICLES at this spacing
MAX_VEHICLES = 10


class Racetrack(RacetrackEnv):
    """``RacetrackEnv`` with ``vehicles_count`` IDM vehicles besides the ego.

    The first other vehicle starts on the arc right after the start straight in the ego's lane
    (highway-env's "front vehicle"), the others on random lanes, all at 6-9 m/s.
    """

    def __init__(self, vehicles_count: int, config: dict, render_mode: str | None) -> None:
        # Set before the base constructor, which resets the scene.
        self.vehicles_count = vehicles_count
        super().__init__(config=config, render_mode=render_mode)

    def _make_road(self) -> None:
        super()._make_road()
        # Vehicles call network.get_closest_lane_index(position, heading) on every state
        # update; the instance attribute shadows the method with the same answer, faster.
        network = self.road.network
        network.get_closest_lane_index = ClosestLane(network)

    def _make_vehicles(self) -> None:
        rng = self.np_random
        road, network = self.road, self.road.network
        ego_lane = ("a", "b", int(rng.integers(2)))
        ego = self.action_type.vehicle_class.make_on_lane(
            road, ego_lane, speed=None, longitudinal=rng.uniform(20, 50)
        )
        self.controlled_vehicles = [ego]
        road.vehicles.append(ego)
        for k in range(self.vehicles_count):
            for _ in range(SPAWN_TRIES):
                lane_index = ("b", "c", ego_lane[2]) if k == 0 else network.random_lane_index(rng)
                lane = network.get_lane(lane_index)
                vehicle = IDMVehicle.make_on_lane(
                    road,
                    lane_index,
                    longitudinal=rng.uniform(0.0, lane.length),
                    speed=6.0 + rng.uniform(high=3.0),
                )
                if all(
                    np.linalg.norm(vehicle.position - other.position) >= MIN_SPAWN_GAP
                    for other in road.vehicles
                ):
                    road.vehicles.append(vehicle)
                    break
            else:
                raise RuntimeError(
                    f"could not place vehicle {k + 1} of {self.vehicles_count} at least "
                    f"{MIN_SPAWN_GAP} m from the others in {SPAWN_TRIES} tries"
                )
