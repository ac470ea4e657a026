"""DrivingLoopEnv: route geometry (pure), then the env over highway-env (skipped without it)."""

from __future__ import annotations

import doctest
import math
import subprocess
import sys

import numpy as np
import pytest

from metricwrap.envs.driving.route import LoopRoute, ProgressTracker

# ---------------------------------------------------------------------------------------------
# Route geometry on a toy loop: two straight segments of different lane lengths, no highway-env.


class ToyLane:
    """A straight lane along x at height y0 from x0 over ``length`` metres (duck-typed)."""

    def __init__(self, x0: float, y0: float, length: float) -> None:
        self.x0, self.y0, self.length = x0, y0, length

    def local_coordinates(self, position):
        return position[0] - self.x0, position[1] - self.y0

    def position(self, s, lateral):
        return np.array([self.x0 + s, self.y0 + lateral])

    def width_at(self, s):
        return 4.0


def toy_route() -> LoopRoute:
    # Segment a->b: lanes of 10 and 30 m (ref 20); b->a: lanes of 40 m (ref 40). L = 60.
    # b->a lies 100 m aside, so no lane end falls on another lane: no overlap is trimmed.
    graph = {
        "a": {"b": [ToyLane(0, 0, 10.0), ToyLane(0, 4, 30.0)]},
        "b": {"a": [ToyLane(0, 100, 40.0), ToyLane(0, 104, 40.0)]},
    }
    return LoopRoute(graph)


def test_route_coordinate_maps_lane_fraction_onto_segment_reference():
    route = toy_route()
    assert route.segments == [("a", "b"), ("b", "a")]
    assert route.length == 60.0
    # Half-way along either lane of a->b is half-way along its 20 m reference.
    assert route.coordinate(("a", "b", 0), 5.0) == 10.0
    assert route.coordinate(("a", "b", 1), 15.0) == 10.0
    assert route.coordinate(("b", "a", 1), 10.0) == 30.0
    # The lanes sit at -2 and +2 from the road centre; the road is 2 lanes of 4 m.
    assert route.road_lateral(("a", "b", 0), 0.5) == -1.5
    assert route.road_lateral(("a", "b", 1), 0.0) == 2.0
    assert route.half_width(("a", "b", 0)) == 4.0


def test_route_gap_wraps_around_the_loop():
    route = toy_route()
    assert route.gap(58.0, 1.0) == pytest.approx(3.0)
    assert route.gap(1.0, 58.0) == pytest.approx(-3.0)
    assert route.gap(10.0, 35.0) == 25.0


def test_point_ahead_follows_the_lane_into_the_next_segment():
    route = toy_route()
    # 8 m on lane a->b/0 (10 m long), 5 m ahead: 3 m into b->a/0.
    np.testing.assert_allclose(route.point_ahead(("a", "b", 0), 8.0, 5.0), [3.0, 100.0])


def test_progress_is_the_high_water_mark_of_signed_travel():
    route = toy_route()
    tracker = ProgressTracker(route, max_step=10.0)
    tracker.reset(55.0)
    # Forward 3 (wrapping 55 -> 58), forward 4 across the loop's end (58 -> 2),
    # back 5, forward 3 (still 2 short of the mark), forward 4 (2 beyond it).
    deltas = [tracker.update(x) for x in (58.0, 2.0, 57.0, 0.0, 4.0)]
    assert deltas == pytest.approx([3.0, 4.0, 0.0, 0.0, 2.0])
    assert tracker.progress == pytest.approx(9.0)


def test_progress_ignores_a_step_longer_than_physically_possible():
    tracker = ProgressTracker(toy_route(), max_step=5.0)
    tracker.reset(0.0)
    assert tracker.update(20.0) == 0.0
    assert tracker.update(22.0) == pytest.approx(2.0)


def test_route_rejects_a_network_that_is_not_a_loop():
    graph = {"a": {"b": [ToyLane(0, 0, 10.0)], "c": [ToyLane(0, 0, 10.0)]}}
    with pytest.raises(ValueError, match="simple loop"):
        LoopRoute(graph)


# ---------------------------------------------------------------------------------------------
# The env itself.


@pytest.fixture(scope="module")
def driving():
    pytest.importorskip("highway_env")
    from metricwrap.envs import driving

    return driving


def follow(obs, target_speed=10.0, offset=0.0):
    """Scripted lane follower from the observation alone.

    Steering aims at the 5 m look-ahead point (obs[4:6], ego frame), plus a Stanley-like
    correction of the lateral error to ``offset`` metres from the lane centre:
    delta = bearing - atan(lat_err / 5 m). Throttle holds ``target_speed``:
    a = (v* - v) / 5 m/s² in action units.
    """
    bearing = math.atan2(float(obs[5]), float(obs[4]))
    lat_err = 2.5 * float(obs[2]) - offset
    delta = bearing - math.atan(lat_err / 5.0)
    steer = float(np.clip(delta / (math.pi / 4), -1.0, 1.0))
    throttle = float(np.clip((target_speed - 10.0 * float(obs[0])) / 5.0, -1.0, 1.0))
    return np.array([throttle, steer], dtype=np.float32)


def rollout(env, policy, seed, steps=10_000):
    """(infos including reset's, terminated, truncated) of one episode under ``policy``."""
    obs, info = env.reset(seed=seed)
    infos = [info]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        assert isinstance(reward, float) and reward == info["env_reward"]
        infos.append(info)
        if terminated or truncated:
            break
    return infos, terminated, truncated


INFO_KEYS = {
    "crashed", "on_road", "lane_offset", "progress", "progress_delta", "route_length",
    "lap_complete", "half_road_width", "half_lane_width", "speed", "heading_error", "time",
    "env_reward",
}  # fmt: skip


def test_env_passes_gymnasium_env_checker(driving):
    from gymnasium.utils.env_checker import check_env

    env = driving.DrivingLoopEnv()
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (24,)
    assert env.action_space.shape == (2,)
    assert driving.DrivingLoopEnv(longitudinal=False).action_space.shape == (1,)


def test_closest_lane_lookup_matches_highway_env_exactly(driving):
    from highway_env.road.road import RoadNetwork

    from metricwrap.envs.driving.lane_index import ClosestLane

    env = driving.DrivingLoopEnv()
    network = env._sim.road.network
    fast = network.get_closest_lane_index
    assert isinstance(fast, ClosestLane)
    rng = np.random.default_rng(0)
    queries = []
    # On and near the road: lane points with lateral noise beyond the road's edges, headings
    # near the lane's (and sometimes reversed), then anywhere around the track.
    for lane in fast.lanes:
        for s in rng.uniform(-3.0, lane.length + 3.0, size=40):
            p = lane.position(s, rng.uniform(-7.0, 7.0))
            h = lane.heading_at(s) + rng.choice([0.0, math.pi]) + rng.normal(0.0, 0.3)
            queries.append((p, h))
    queries += [(rng.uniform([-20, -80], [150, 50]), rng.uniform(-4, 4)) for _ in range(300)]
    queries += [(p, None) for p, _ in queries[::10]]
    for p, h in queries:
        assert fast(p, h) == RoadNetwork.get_closest_lane_index(network, p, h)


def test_reset_starts_on_the_lane_centre_with_typed_info(driving):
    env = driving.DrivingLoopEnv()
    obs, info = env.reset(seed=3)
    assert set(info) == INFO_KEYS
    assert info["lane_offset"] == 0.0 and info["heading_error"] == 0.0
    assert info["progress"] == 0.0 and info["progress_delta"] == 0.0
    assert info["speed"] == 10.0 and info["on_road"] and not info["crashed"]
    assert info["half_lane_width"] == 2.5 and info["half_road_width"] == 5.0
    # Lanes' loop lengths are 348.2 m (lane 0) and 381.9 m, less their overlaps at segment
    # joins (3.4 and 5.3 m): the reference is the mean.
    assert info["route_length"] == pytest.approx(360.95, abs=0.01)
    assert obs[2] == 0.0 and abs(obs[3]) == 0.5  # centre of one of the two lanes
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert set(info) == INFO_KEYS
    assert all(type(v) in (float, bool) for v in info.values())


def test_same_seed_same_episode_different_seed_differs(driving):
    def actions(seed):
        rng = np.random.default_rng(seed)
        return [rng.uniform(-0.3, 0.3, size=2).astype(np.float32) for _ in range(25)]

    def run(seed):
        env = driving.DrivingLoopEnv(vehicles_count=4)
        obs, info = env.reset(seed=seed)
        obs_seq, info_seq = [obs], [info]
        for a in actions(0):
            obs, _, terminated, truncated, info = env.step(a)
            obs_seq.append(obs)
            info_seq.append(info)
            if terminated or truncated:
                break
        return np.stack(obs_seq), info_seq

    obs_a, info_a = run(7)
    obs_b, info_b = run(7)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert info_a == info_b
    obs_c, _ = run(8)
    assert obs_c.shape != obs_a.shape or not np.array_equal(obs_c, obs_a)


def test_progress_accumulates_over_a_lap_and_completes_the_route(driving):
    env = driving.DrivingLoopEnv(vehicles_count=0)
    infos, terminated, truncated = rollout(env, follow, seed=1)
    last = infos[-1]
    assert terminated and not truncated
    assert last["lap_complete"] and last["on_road"] and not last["crashed"]
    assert last["progress"] >= last["route_length"]
    deltas = np.array([i["progress_delta"] for i in infos[1:]])
    progress = np.array([i["progress"] for i in infos])
    assert (deltas >= 0).all() and (np.diff(progress) >= 0).all()
    np.testing.assert_allclose(np.cumsum(deltas), progress[1:], rtol=1e-9)
    # On the start straight, progress is the distance driven, 10 m/s * 0.2 s, times the lane's
    # ref/length scale (57.125 m / 56.8 or 57.45 m once the joins' overlaps are trimmed).
    assert deltas[0] == pytest.approx(2.0, rel=0.006)
    # Over the lap, progress is measured on the road's centre line while the car follows one
    # lane (348 or 382 m a lap): within 6 % of the distance it drove, sum of speed * dt.
    driven = sum(i["speed"] * env.dt for i in infos[1:])
    assert last["progress"] == pytest.approx(driven, rel=0.06)
    # No step gains more than the car drove, scaled by the largest ref/lane length ratio
    # (arc d->e, 1.167), plus 0.1 m for driving off the lane centre: segment joins and the
    # loop's end add no jumps.
    speeds = np.array([i["speed"] for i in infos[1:]])
    assert (deltas <= 1.167 * speeds * env.dt + 0.1).all()
    assert max(i["lane_offset"] for i in infos) < 0.5


def test_fractional_laps_shorten_the_route(driving):
    env = driving.DrivingLoopEnv(vehicles_count=0, laps=0.1)
    infos, terminated, _ = rollout(env, follow, seed=1)
    assert terminated and infos[-1]["lap_complete"]
    assert infos[-1]["route_length"] == pytest.approx(36.095, abs=1e-3)
    # The route ends on the first step that reaches it, after about 36 m at 2 m per step.
    assert infos[-2]["progress"] < 36.095 <= infos[-1]["progress"]
    assert len(infos) - 1 == pytest.approx(36.095 / 2.0, abs=2)


def test_reversing_gains_no_progress(driving):
    env = driving.DrivingLoopEnv(vehicles_count=0)
    env.reset(seed=0)
    for _ in range(3):
        *_, info = env.step(np.zeros(2, dtype=np.float32))
    infos = []
    for _ in range(16):  # full brake, -5 m/s²: from 10 m/s to -6 m/s in 3.2 s
        *_, info = env.step(np.array([-1.0, 0.0], dtype=np.float32))
        infos.append(info)
    for _ in range(10):  # full throttle: forward again, but short of the furthest point
        *_, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        infos.append(info)
    speeds = np.array([i["speed"] for i in infos])
    progress = np.array([i["progress"] for i in infos])
    assert speeds[15] < 0 < speeds[-1]
    assert (np.diff(progress) >= 0).all()
    reversing = int(np.argmax(speeds < 0))
    # From the first step driven backwards, on through driving forward again, nothing is gained.
    assert (progress[reversing:] == progress[reversing - 1]).all()
    assert progress[reversing - 1] == pytest.approx(6.0 + 10.0, abs=0.5)  # v²/2a = 10 m


def test_leaving_the_road_terminates_without_crash(driving):
    env = driving.DrivingLoopEnv(vehicles_count=0, longitudinal=False)
    infos, terminated, truncated = rollout(env, lambda obs: np.ones(1, np.float32), seed=0)
    last = infos[-1]
    assert terminated and not truncated and len(infos) < 15
    assert not last["on_road"] and not last["crashed"] and not last["lap_complete"]
    assert last["env_reward"] == 0.0  # highway-env's reward is multiplied by on_road


def test_rear_ending_the_front_vehicle_is_a_crash(driving):
    # highway-env's front vehicle starts on the first arc in the ego's lane at 6-9 m/s.
    env = driving.DrivingLoopEnv(vehicles_count=1)
    infos, terminated, _ = rollout(env, lambda obs: follow(obs, target_speed=20.0), seed=0)
    last = infos[-1]
    assert terminated and last["crashed"] and not last["lap_complete"]
    assert not any(i["crashed"] for i in infos[:-1])


def test_time_limit_truncates(driving):
    env = driving.DrivingLoopEnv(vehicles_count=0, max_steps=3)
    infos, terminated, truncated = rollout(env, follow, seed=0)
    assert truncated and not terminated and len(infos) == 4
    assert infos[-1]["time"] == pytest.approx(0.6)
    assert driving.DrivingLoopEnv(vehicles_count=0).max_steps == 600
    assert (
        driving.DrivingLoopEnv(
            vehicles_count=0, laps=2, simulation_frequency=20, policy_frequency=10
        ).max_steps
        == 2400
    )


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"longitudinal": 1}, "longitudinal"),
        ({"vehicles_count": -1}, "vehicles_count"),
        ({"vehicles_count": 11}, "vehicles_count"),
        ({"laps": 0}, "laps"),
        ({"laps": float("inf")}, "laps"),
        ({"max_steps": 0}, "max_steps"),
        ({"policy_frequency": 0}, "policy_frequency"),
        ({"simulation_frequency": 16}, "simulation_frequency"),
        ({"render_mode": "ansi"}, "render_mode"),
    ],
)
def test_invalid_arguments_name_the_argument(driving, kwargs, name):
    with pytest.raises(ValueError, match=name):
        driving.DrivingLoopEnv(**kwargs)


def progress_reward(i):
    """Engineered reward 1: progress, lane keeping and a crash/off-road penalty [per step]."""
    return i["progress_delta"] - 0.1 * i["lane_offset"] - 5.0 * (i["crashed"] or not i["on_road"])


def speed_reward(i):
    """Engineered reward 2: speed along the lane, normalised lane keeping, safety [per step]."""
    return (
        0.1 * i["speed"] * math.cos(i["heading_error"])
        - 0.5 * (i["lane_offset"] / i["half_lane_width"]) ** 2
        - 10.0 * (i["crashed"] or not i["on_road"])
    )


def test_engineered_rewards_rank_scripted_drivers_sensibly(driving):
    env = driving.DrivingLoopEnv(vehicles_count=0, max_steps=60)
    drivers = {
        "centred": follow,
        "off_centre": lambda obs: follow(obs, offset=1.8),
        "slow": lambda obs: follow(obs, target_speed=4.0),
        "off_road": lambda obs: np.array([0.0, 1.0], dtype=np.float32),
    }
    for reward in (progress_reward, speed_reward):
        returns = {
            name: sum(reward(i) for i in rollout(env, policy, seed=2)[0][1:])
            for name, policy in drivers.items()
        }
        assert returns["centred"] > returns["off_centre"] > returns["off_road"], returns
        assert returns["centred"] > returns["slow"] > returns["off_road"], returns


def test_docstring_example_runs(driving):
    from metricwrap.envs.driving import env as env_module

    result = doctest.testmod(env_module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


def test_missing_highway_env_raises_an_import_error_naming_the_extra():
    code = (
        "import sys; sys.modules['highway_env'] = None\n"
        "import metricwrap, metricwrap.envs.driving as d\n"
        "try:\n    d.DrivingLoopEnv()\n"
        "except ImportError as e:\n    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "pip install 'metricwrap[driving]'" in out.stdout


@pytest.mark.parametrize(
    "name, split",
    [
        ("driving_hybrid", [False, True, False, True]),  # time and distance exact
        ("driving", [True, True, False, True]),  # safe too: only lane learned
    ],
)
def test_hybrid_spec_scores_every_episode_as_the_catalog_metric_does(driving, name, split):
    """specs/driving_hybrid.yaml writes the distance as 100 · Σ progress_delta / route_length so
    that it decomposes, and specs/driving.yaml also safe, as Σ lap_complete · (1 −
    crashed) · on_road (the episode ends at each of these events): on whole episodes (a lap, a
    crash into traffic, random ones) their ν is the catalog's, the distance in % of the route,
    and their ρ is the catalog's to rounding."""
    from metricwrap.data.collection import RandomPolicy, collect_episodes
    from metricwrap.data.runner import EnvRunner, StepCounter
    from metricwrap.envs import make_vector_env
    from metricwrap.evaluation import _SingleObsPolicy
    from metricwrap.loader import load_plan
    from metricwrap.reward.exact import decompositions

    paper, hybrid = (load_plan(f"specs/{n}.yaml") for n in ("driving_paper", name))
    assert paper.spec.env == hybrid.spec.env
    runner = EnvRunner(make_vector_env(hybrid.spec.env, num_envs=1), StepCounter(), None)
    try:
        episodes = [
            *collect_episodes(_SingleObsPolicy(lambda o: follow(o, 5.0)), runner, 2, "eval", 3),
            *collect_episodes(_SingleObsPolicy(follow), runner, 2, "eval", seed=3),  # crashes
            *collect_episodes(RandomPolicy(runner), runner, 6, "random", seed=5),
        ]
    finally:
        runner.envs.close()
    a = np.stack([paper.metric.nu(t.fields) for t in episodes])
    b = np.stack([hybrid.metric.nu(t.fields) for t in episodes])
    assert paper.metric.names == hybrid.metric.names == ["safe", "time", "lane", "distance"]
    assert a[:2, 0].tolist() == [1.0, 1.0] and a[2:, 0].max() == 0.0  # laps, then crashes
    assert min(t.length for t in episodes[:2]) > 300
    np.testing.assert_array_equal(b[:, :3], a[:, :3])
    np.testing.assert_allclose(b[:, 3], 100 * a[:, 3], rtol=1e-9)
    np.testing.assert_allclose(hybrid.metric.rho(b), paper.metric.rho(a), rtol=1e-9)
    np.testing.assert_allclose(
        hybrid.metric.rho(b.reshape(2, 5, 4).mean(1)), paper.metric.rho(a.reshape(2, 5, 4).mean(1))
    )
    found = [d.decomposes for d in decompositions(hybrid.metric, hybrid.spec.env.max_episode_steps)]
    assert found == split
    assert hybrid.spec.reward.decompose == "auto" and paper.spec.reward.decompose == "learned"
