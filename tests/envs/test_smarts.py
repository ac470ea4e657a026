"""SmartsLoop-v0: the loop's geometry and map (pure), then the env over SMARTS (skipped without
the extra ``metricwrap[smarts]``)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
import time
import types
from pathlib import Path

import numpy as np
import pytest

from metricwrap.envs.smarts import cache
from metricwrap.envs.smarts.loop import LoopMap

ROOT = Path(__file__).resolve().parents[2]
try:
    import smarts  # noqa: F401

    HAVE_SMARTS = True
except ImportError:
    HAVE_SMARTS = False
needs_smarts = pytest.mark.skipif(
    not HAVE_SMARTS, reason="SMARTS is not installed (pip install 'metricwrap[smarts]')"
)

# ---------------------------------------------------------------------------------------------
# The loop description and its geometry, no SMARTS.


def test_loop_length_and_lanes_by_hand():
    loop = LoopMap()  # straights 60 m, centre radius 30 m, 3 lanes of 3.2 m
    assert loop.length == 2 * 60 + 2 * math.pi * 30
    assert (loop.lane_centre(0), loop.lane_centre(1), loop.lane_centre(2)) == (-3.2, 0.0, 3.2)
    assert loop.half_road_width == 4.800000000000001 and loop.half_lane_width == 1.6


@pytest.mark.parametrize(
    ("point", "x", "lat", "heading"),
    [
        ((10.0, 1.0), 10.0, 1.0, 0.0),  # on S, 1 m left (inside)
        ((90.0, 30.0), 60 + 15 * math.pi, 0.0, math.pi / 2),  # E arc's apex, heading north
        ((62.0, 30.0), 60 + 15 * math.pi, 28.0, math.pi / 2),  # 28 m inside it
        ((50.0, 57.0), 60 + 30 * math.pi + 10, 3.0, math.pi),  # on N, heading west
        ((-30.0, 30.0), 120 + 45 * math.pi, 0.0, 3 * math.pi / 2),  # W arc's apex, south
    ],
)
def test_project_by_hand(point, x, lat, heading):
    got = LoopMap().project(np.array(point))
    assert np.allclose([float(g) for g in got], [x, lat, heading], atol=1e-9)


def test_position_inverts_project_all_round_the_loop():
    loop = LoopMap()
    xs = np.linspace(0, loop.length, 97, endpoint=False)
    for lat in (-4.0, 0.0, 3.5):
        points = np.array([loop.position(x, lat) for x in xs])
        x_back, lat_back, _ = loop.project(points)
        assert np.allclose(x_back, xs, atol=1e-9) and np.allclose(lat_back, lat, atol=1e-9)


def test_gap_wraps_around_the_loop():
    loop = LoopMap()
    assert loop.gap(10.0, 30.0) == 20.0
    assert loop.gap(30.0, 10.0) == -20.0
    assert math.isclose(loop.gap(loop.length - 5.0, 5.0), 10.0)


def test_traffic_starts_evenly_spaced_first_in_the_egos_lane():
    # x_k = 5 + 30 + k L / 3: 35 (S, 35 m in), 137.83 (E, 137.83 - 60 = 77.83 m in),
    # 240.66 (W, 240.66 - (120 + 30 π) = 26.42 m in)
    assert LoopMap().traffic_starts() == [("S", 1, 35.0), ("E", 2, 77.832), ("W", 0, 26.416)]
    assert LoopMap(vehicles=0).traffic_starts() == []


def test_sumo_plain_xml_describes_the_stadium():
    loop = LoopMap()
    nodes, edges = loop.sumo_nodes(), loop.sumo_edges()
    assert nodes.count("<node ") == 4 and 'id="ne" x="60.000" y="60.000"' in nodes
    assert edges.count("<edge ") == 4 and edges.count('numLanes="3"') == 4
    assert edges.count('spreadType="center"') == 4 and edges.count('speed="15.0"') == 4
    east = edges.split('id="E"')[1].split('shape="')[1].split('"')[0].split()
    assert (east[0], east[-1]) == ("60.000,0.000", "60.000,60.000")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"lanes": 0}, "lanes"), ({"radius": 5.0}, "radius"), ({"ego_lane": 3}, "ego_lane")],
)
def test_bad_descriptions_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"^{field} must"):
        LoopMap(**kwargs)


def test_cache_dir_resolution(monkeypatch, tmp_path):
    monkeypatch.setenv("METRICWRAP_CACHE_DIR", str(tmp_path / "c"))
    assert cache.cache_dir() == tmp_path / "c"
    monkeypatch.delenv("METRICWRAP_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_dir() == tmp_path / "xdg" / "metricwrap"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "no-such-home"))  # not writable: not used
    assert cache.cache_dir().name == f"metricwrap-{os.getuid()}"


def test_missing_extra_is_one_line_naming_the_pip_install():
    code = (
        "import sys; sys.modules['smarts'] = None\n"
        "from metricwrap.cli import main\n"
        "sys.argv = ['metricwrap', 'check', 'specs/smarts.yaml']\n"
        "main()\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert done.returncode == 2, done.stderr
    assert "pip install 'metricwrap[smarts]'" in done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.strip().splitlines()) == 1


# ---------------------------------------------------------------------------------------------
# The env over SMARTS.


@pytest.fixture(scope="module")
def smarts_cache(tmp_path_factory):
    """A fresh cache for the module (the scenario is built once, ~2 s)."""
    path = tmp_path_factory.mktemp("mw-cache")
    old = os.environ.get("METRICWRAP_CACHE_DIR")
    os.environ["METRICWRAP_CACHE_DIR"] = str(path)
    yield path
    if old is None:
        del os.environ["METRICWRAP_CACHE_DIR"]
    else:
        os.environ["METRICWRAP_CACHE_DIR"] = old


@pytest.fixture(scope="module")
def empty_loop(smarts_cache):
    from metricwrap.envs.smarts import SmartsLoopEnv

    env = SmartsLoopEnv(vehicles_count=0)
    yield env
    env.close()


def live_sumo_children(but: tuple = ()) -> list[int]:
    """Pids of this process's running SUMO children, except those in ``but``."""
    import psutil

    return [
        p.pid
        for p in psutil.Process().children(recursive=True)
        if "sumo" in p.name() and p.status() != psutil.STATUS_ZOMBIE and p.pid not in but
    ]


def keep_lane(info: dict, obs: np.ndarray, target_speed: float) -> np.ndarray:
    """A scripted driver: pure pursuit of the lane centre 5 m ahead (obs[4:6], ego frame),
    throttle towards ``target_speed``."""
    steer = 2.0 * math.atan2(float(obs[5]), float(obs[4]))
    throttle = 0.5 * (target_speed - info["speed"])
    return np.clip(np.array([throttle, steer], dtype=np.float32), -1.0, 1.0)


def drive(env, policy, seed: int, steps: int):
    obs, info = env.reset(seed=seed)
    infos, observations, terminated = [info], [obs], False
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(policy(info, obs))
        infos.append(info)
        observations.append(obs)
        assert reward == info["env_reward"]
        if terminated or truncated:
            break
    return observations, infos, terminated


@needs_smarts
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"vehicles_count": 31}, "vehicles_count"),
        ({"laps": 0}, "laps"),
        ({"max_steps": 0}, "max_steps"),
    ],
)
def test_bad_env_arguments_name_the_argument(kwargs, field):
    from metricwrap.envs.smarts import SmartsLoopEnv

    with pytest.raises(ValueError, match=f"^{field} must"):
        SmartsLoopEnv(**kwargs)


@needs_smarts
def test_build_goes_to_the_cache_once(smarts_cache):
    from metricwrap.envs.smarts.scenario import BUILT, ensure_built

    folder = ensure_built(LoopMap(vehicles=0))
    assert folder.is_relative_to(smarts_cache) and (folder / BUILT).exists()
    assert (folder / "map.net.xml").exists() and (folder / "build" / "map" / "map.glb").exists()
    stamp = (folder / BUILT).stat().st_mtime_ns
    assert ensure_built(LoopMap(vehicles=0)) == folder
    assert (folder / BUILT).stat().st_mtime_ns == stamp  # not rebuilt
    for source in ("metricwrap", "specs", "tests"):  # never in the source tree
        assert not list((ROOT / source).glob("**/*.net.xml"))


@needs_smarts
def test_info_has_exactly_the_driving_loops_fields(empty_loop):
    from metricwrap.envs.driving.env import DrivingLoopEnv

    fake = types.SimpleNamespace(
        _tracker=types.SimpleNamespace(progress=0.0), route_length=1.0, _steps=0, dt=0.2
    )
    state = dict.fromkeys(
        ["crashed", "on_road", "lateral", "half_road_width", "half_lane_width", "speed"], 0.0
    )
    state["heading_error"] = 0.0
    driving_keys = DrivingLoopEnv._info(fake, state, 0.0, False, 0.0).keys()
    _, info = empty_loop.reset(seed=0)
    assert info.keys() == driving_keys


@needs_smarts
def test_hundred_steps_of_lane_keeping(empty_loop):
    raws = []
    observer = empty_loop._observer
    state_of = observer.state

    def recording_state(raw):
        raws.append(raw)
        return state_of(raw)

    observer.state = recording_state
    try:

        def policy(info, obs):
            return keep_lane(info, obs, target_speed=12.0)

        observations, infos, terminated = drive(empty_loop, policy, seed=1, steps=100)
    finally:
        del observer.state
    assert len(infos) == 101 and not terminated, infos[-1]
    for obs in observations:
        assert empty_loop.observation_space.contains(obs)
    last = infos[-1]
    assert last["time"] == pytest.approx(100 * 0.2)
    assert not any(i["crashed"] for i in infos) and all(i["on_road"] for i in infos)
    # Lane 1 is the road's centre line, the loop's reference: progress along it equals the
    # distance SMARTS's trip meter reports (its reward), summed, within 1 %.
    driven = sum(i["env_reward"] for i in infos)
    assert last["progress"] == pytest.approx(driven, rel=0.01)
    assert last["progress"] == pytest.approx(sum(i["progress_delta"] for i in infos))
    assert last["progress"] > 150.0 and max(i["lane_offset"] for i in infos[5:]) < 0.5
    # Our lane offset is SMARTS's own lane coordinate t, within 5 cm, away from junctions.
    for raw, info in zip(raws, infos):
        ego = raw.ego_vehicle_state
        if not ego.lane_id.startswith(":"):
            assert info["lane_offset"] == pytest.approx(abs(ego.lane_position.t), abs=0.05)


@needs_smarts
def test_off_road_when_steering_out(empty_loop):
    _, infos, terminated = drive(
        empty_loop, lambda info, obs: np.array([0.0, -1.0], dtype=np.float32), seed=0, steps=60
    )
    last = infos[-1]
    assert terminated and not last["on_road"] and not last["crashed"], last
    assert last["lane_offset"] > 1.6 and not last["lap_complete"]
    assert len(infos) < 30  # full lock right leaves a 9.6 m road within a few seconds


@needs_smarts
def test_gymnasium_check_env(empty_loop):
    from gymnasium.utils.env_checker import check_env

    check_env(empty_loop, skip_render_check=True)


@needs_smarts
def test_deterministic_given_a_seed(empty_loop):
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, size=(15, 2)).astype(np.float32)
    runs = []
    for _ in range(2):
        obs, _ = empty_loop.reset(seed=7)
        seq = [obs]
        for a in actions:
            obs, _, terminated, _, _ = empty_loop.step(a)
            seq.append(obs)
            if terminated:
                break
        runs.append(np.array(seq))
    assert len(runs[0]) > 5 and np.array_equal(runs[0], runs[1])


@needs_smarts
def test_collision_driving_into_traffic_at_25_m_per_s(smarts_cache):
    from metricwrap.envs.smarts import SmartsLoopEnv

    before = tuple(live_sumo_children())  # the module's other env may hold one
    env = SmartsLoopEnv(vehicles_count=3)  # the first car is 30 m ahead in the ego's lane
    try:
        _, infos, terminated = drive(
            env,
            lambda info, obs: keep_lane(info, obs, target_speed=25.0),
            seed=0,
            steps=100,
        )
        assert len(live_sumo_children(but=before)) == 1
    finally:
        env.close()
    last = infos[-1]
    assert terminated and last["crashed"] and last["on_road"], last
    assert max(i["speed"] for i in infos) > 20.0
    # It caught the car that started 30 m ahead at 9 m/s, on the first straight (60 m).
    assert 20.0 < last["progress"] < 55.0
    assert live_sumo_children(but=before) == []


@needs_smarts
def test_no_sumo_left_after_resets_close_and_an_interrupt(smarts_cache):
    from metricwrap.envs.smarts import SmartsLoopEnv

    before = tuple(live_sumo_children())
    env = SmartsLoopEnv(vehicles_count=1)
    for seed in range(3):
        env.reset(seed=seed)
        env.step(np.zeros(2, dtype=np.float32))
        assert len(live_sumo_children(but=before)) == 1  # each reset replaces SUMO, never adds one
    smarts_core = env._hiway._smarts

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    smarts_core.step = interrupted  # an interrupt inside SMARTS's step
    with pytest.raises(KeyboardInterrupt):
        env.step(np.zeros(2, dtype=np.float32))
    assert live_sumo_children(but=before) == []
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(2, dtype=np.float32))
    assert env.reset(seed=0)[1]["speed"] == 15.0  # a fresh simulation
    env.step(np.zeros(2, dtype=np.float32))
    assert len(live_sumo_children(but=before)) == 1
    env.close()
    env.close()  # idempotent
    assert live_sumo_children(but=before) == []


CHILD = textwrap.dedent(
    """
    import os, signal, sys
    import numpy as np, psutil
    import gymnasium as gym, metricwrap
    env = gym.make("metricwrap/SmartsLoop-v0", vehicles_count=1)
    env.reset(seed=0)
    env.step(np.zeros(2, dtype=np.float32))
    sumo = [p.pid for p in psutil.Process().children(recursive=True) if "sumo" in p.name()]
    print(*sumo, flush=True)
    if sys.argv[1] == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    raise RuntimeError("a crash without close()")
    """
)


@needs_smarts
def test_no_sumo_left_when_the_process_dies_and_no_state_under_home(smarts_cache, tmp_path):
    import psutil

    home = tmp_path / "home"
    home.mkdir()
    env = {**os.environ, "HOME": str(home), "METRICWRAP_CACHE_DIR": str(smarts_cache)}
    children = {  # both at once: each spends most of its few seconds importing
        how: subprocess.Popen(
            [sys.executable, "-c", CHILD, how],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for how in ("crash", "kill")
    }
    for how, child in children.items():
        out, err = child.communicate(timeout=120)
        assert child.returncode == (-9 if how == "kill" else 1), err
        (sumo,) = (int(p) for p in out.split())
        for _ in range(50):  # SUMO exits once its TraCI client is gone (a zombie is gone)
            try:
                if psutil.Process(sumo).status() == psutil.STATUS_ZOMBIE:
                    break
            except psutil.NoSuchProcess:
                break
            time.sleep(0.1)
        else:
            raise AssertionError(f"SUMO outlived its env's process ({how})")
    assert list(home.iterdir()) == []  # SMARTS wrote nothing under $HOME
    assert (smarts_cache / "smarts" / "user" / "_sumo_run_logs").is_dir()
