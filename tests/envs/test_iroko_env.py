"""IrokoEnv: gymnasium contract, observation layout, reward, timing, seeding, errors."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from metricwrap.envs.iroko import IrokoEnv
from metricwrap.envs.iroko.env import INFO_KEYS, iroko_queue_bytes

FULL = np.ones(4, dtype=np.float32)


def dumbbell(**kwargs):
    return IrokoEnv(topology="dumbbell", traffic="incast", **kwargs)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"topology": "dumbbell", "traffic": "incast"},
        {
            "topology": "fat_tree",
            "traffic": "random0",
            "state_features": ["olimit", "drops"],
            "flow_matrix": True,
        },
        {"topology": "fat_tree", "observation": "hosts", "state_features": ["backlog", "drops"]},
    ],
)
def test_check_env_passes(kwargs):
    check_env(IrokoEnv(**kwargs), skip_render_check=True)


def test_gym_make_with_plain_kwargs():
    import metricwrap.envs  # noqa: F401  (registers metricwrap/Iroko-v0)

    env = gym.make("metricwrap/Iroko-v0", topology="dumbbell", traffic="incast")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (6 * 3 + 4,) and obs.dtype == np.float32


def test_spaces():
    env = IrokoEnv()  # fat-tree, Iroko's first traffic file
    assert env.action_space.shape == (16,)
    assert env.action_space.low[0] == pytest.approx(0.001)  # 10 kbit/s of 10 Mbit/s
    assert env.observation_space.shape == (80 * 3 + 16,)
    assert IrokoEnv(flow_matrix=True).observation_space.shape == (80 * (3 + 32) + 16,)


def test_queue_size_rule():
    assert iroko_queue_bytes(10) == 4e5
    assert iroko_queue_bytes(500) == 2e6
    assert iroko_queue_bytes(10_000) == 4e6
    assert dumbbell(queue_bytes=1e5).queue_bytes == 1e5


def test_first_steps_by_hand():
    """Hosts 0, 1 -> 2, 3 across s1->s2. Rates start at 0.001; the action acts one step late."""
    env = dumbbell(state_features=["backlog", "drops", "bw_rx", "bw_tx"])
    obs, info = env.reset(seed=0)
    assert set(info) == set(INFO_KEYS)
    np.testing.assert_allclose(obs[-4:], 0.001)

    obs, reward, terminated, truncated, info = env.step(FULL)
    ports = obs[:-4].reshape(6, 4)
    assert info["bytes_sent"] == pytest.approx(2 * 0.001 * 1.25e6 * 0.1)  # old rates in force
    np.testing.assert_allclose(obs[-4:], 0.001)
    np.testing.assert_allclose(ports[0], [0.0, 0.0, 0.0, 0.002], rtol=1e-6)  # s1->s2 tx

    obs, reward, terminated, truncated, info = env.step(FULL)
    ports = obs[:-4].reshape(6, 4)
    np.testing.assert_allclose(obs[-4:], [1, 1, 1, 1])
    # s1->s2: 250 kB arrive, 125 kB leave, 125 kB queued; its interface receives nothing back.
    np.testing.assert_allclose(ports[0], [0.3125, 0.0, 0.0, 1.0], rtol=1e-6)
    np.testing.assert_allclose(ports[2], [0.0, 0.0, 1.0, 0.0])  # s1->h0: rx from h0
    np.testing.assert_allclose(ports[4], [0.0, 0.0, 0.0, 0.5])  # s2->h2: half of C
    assert info["bytes_sent"] == 250_000.0
    assert info["bytes_delivered"] == 125_000.0
    assert info["backlog_bytes"] == 125_000.0
    # r = (1 + 1) - 1.0 * (6/4) * 0.3125^2 - std(1, 1, 1, 1)
    assert reward == pytest.approx(2.0 - 1.5 * 0.3125**2)
    assert info["env_reward"] == reward
    assert not terminated and not truncated
    assert info["sim_time_s"] == pytest.approx(0.2)


def test_reward_std_and_omega():
    env = dumbbell(omega=0.0)
    env.reset(seed=0)
    action = np.array([1.0, 0.0, 0.5, 0.5], dtype=np.float32)  # 0.0 is clipped to 0.001
    _, reward, _, _, _ = env.step(action)
    clipped = np.array([1.0, 0.001, 0.5, 0.5])
    assert reward == pytest.approx(2 * 0.001 - np.std(clipped))
    np.testing.assert_allclose(env.rates_in_force, clipped, rtol=1e-6)


def test_drops_feature_after_the_queue_fills():
    env = dumbbell(state_features=["drops", "olimit"])
    env.reset(seed=0)
    for _ in range(5):  # rates in force: 0.001, then full for 4 intervals: 4 x 125 kB > 400 kB
        obs, *_ = env.step(FULL)
    ports = obs[:-4].reshape(6, 2)
    np.testing.assert_allclose(ports[0], [100_000 / 125_000, 1.0])


def test_flow_matrix_marks_sources_and_destinations():
    env = dumbbell(flow_matrix=True, state_features=[])
    obs, _ = env.reset(seed=0)
    ports = obs[:-4].reshape(6, 8)
    assert ports[0].tolist() == [1, 1, 0, 0, 0, 0, 1, 1]  # s1->s2 carries 0->2 and 1->3
    assert ports[4].tolist() == [1, 0, 0, 0, 0, 0, 1, 0]  # s2->h2 carries 0->2
    assert ports[1].tolist() == [0] * 8  # s2->s1 carries nothing


def test_episode_is_truncated_after_episode_s():
    env = dumbbell(episode_s=1.0, interval_s=0.25)
    env.reset(seed=0)
    flags = [env.step(FULL)[3] for _ in range(4)]
    assert flags == [False, False, False, True]


def test_every_info_has_the_same_float_keys():
    env = IrokoEnv(traffic="hotspot", episode_s=0.5)
    _, info = env.reset(seed=1)
    infos = [info] + [env.step(env.action_space.sample())[4] for _ in range(5)]
    for info in infos:
        assert list(info) == list(INFO_KEYS)
        assert all(type(v) is float for v in info.values())


def rollout(env, seed, steps=15):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    out = [(obs, info)]
    for _ in range(steps):
        obs, _, _, _, info = env.step(rng.uniform(0, 1, 16).astype(np.float32))
        out.append((obs, info))
    return out


def test_same_seed_same_episode_different_seed_different_traffic():
    env = IrokoEnv(traffic="random0")
    first, again, other = rollout(env, 3), rollout(env, 3), rollout(env, 4)
    for (o1, i1), (o2, i2) in zip(first, again):
        np.testing.assert_array_equal(o1, o2)
        assert i1 == i2
    assert any(not np.array_equal(o1, o2) for (o1, _), (o2, _) in zip(first, other))


@pytest.mark.parametrize(
    "kwargs, named",
    [
        ({"topology": "ring"}, "topology='ring'"),
        ({"traffic": "bogus"}, "traffic='bogus'"),
        ({"interval_s": 1.0}, "interval_s=1.0"),
        ({"substeps": 0}, "substeps=0"),
        ({"state_features": ["backlog", "queue"]}, "state_features.1='queue'"),
        ({"state_features": ["backlog", "backlog"]}, "state_features"),
        ({"link_bw_mbps": -1}, "link_bw_mbps=-1"),
        ({"episode_s": 0.01}, "episode_s"),
        ({"render_mode": "human"}, "render_mode='human'"),
        ({"colour": "red"}, "colour='red'"),
        ({"observation": "hosts", "flow_matrix": True}, "drop one of the two"),
    ],
)
def test_bad_config_names_the_argument(kwargs, named):
    with pytest.raises(ValueError, match=named.replace(".", r"\.").replace("[", r"\[")):
        IrokoEnv(**kwargs)


def test_bad_actions():
    env = dumbbell()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(FULL)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.ones(5))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([1.0, np.nan, 1.0, 1.0]))


def test_log_action_mode_sets_rates_on_a_log_scale():
    env = dumbbell(action_mode="log", omega=0.0)
    assert env.action_space.low.tolist() == [-1.0] * 4
    assert env.action_space.high.tolist() == [1.0] * 4
    env.reset(seed=0)
    _, reward, _, _, _ = env.step(np.array([-1.0, 0.0, 1.0, 5.0], np.float32))
    low = env._low
    # y = −1 → low, 0 → √low, 1 and beyond → full rate
    np.testing.assert_allclose(env.rates_in_force, [low, np.sqrt(low), 1.0, 1.0], rtol=1e-9)
    assert reward == pytest.approx(2 * 0.001 - np.std(env.rates_in_force))  # std of the rates
    _, _, _, _, info = env.step(np.zeros(4, np.float32))
    # hosts 0 and 1 send; the previous step's rates are in force for this interval
    assert info["bytes_sent"] == pytest.approx((low + np.sqrt(low)) * 1.25e6 * 0.1)


def test_multiplicative_action_mode_scales_the_current_rate():
    env = dumbbell(action_mode="multiplicative", max_change=2.0)
    env.reset(seed=0)
    rates = [env.rates_in_force.copy()]
    for y in ([1.0, 1.0, 0.0, -1.0], [1.0, 0.5, 0.0, 1.0], [-1.0, -3.0, 1.0, 1.0]):
        env.step(np.array(y, np.float32))
        rates.append(env.rates_in_force.copy())
    low = env._low
    np.testing.assert_allclose(rates[1], [2 * low, 2 * low, low, low])  # low/2 is clipped up
    np.testing.assert_allclose(rates[2], [4 * low, 2 * np.sqrt(2) * low, low, 2 * low])
    np.testing.assert_allclose(rates[3], [2 * low, np.sqrt(2) * low, 2 * low, 4 * low])
    for _ in range(20):  # doubling from 0.001 reaches full rate in 10 steps and stays there
        env.step(np.ones(4, np.float32))
    np.testing.assert_array_equal(env.rates_in_force, 1.0)


@pytest.mark.parametrize("mode", ["absolute", "log", "multiplicative"])
def test_bytes_are_conserved_under_every_action_mode(mode):
    """Over a fat-tree episode with random actions: sent = delivered + dropped + backlog."""
    env = IrokoEnv(traffic="stag_prob_0_2_3", episode_s=3.0, action_mode=mode)
    env.reset(seed=4)
    env.action_space.seed(5)
    sent = delivered = dropped = 0.0
    for _ in range(30):
        _, _, _, truncated, info = env.step(env.action_space.sample())
        sent += info["bytes_sent"]
        delivered += info["bytes_delivered"]
        dropped += info["bytes_dropped"]
        rates = env.rates_in_force
        assert (rates >= env._low).all() and (rates <= 1.0).all()
    in_network = env.sim.flow_backlog().sum()
    assert sent > 1e5  # the episode carried traffic
    assert sent == pytest.approx(delivered + dropped + in_network, rel=1e-9)
    assert info["backlog_bytes"] == pytest.approx(in_network, rel=1e-9)
    assert truncated


def test_initial_rate_is_where_multiplicative_changes_start():
    env = dumbbell(action_mode="multiplicative", initial_rate=0.2)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[-4:], 0.2)
    _, _, _, _, info = env.step(np.array([-1.0, 1.0, 0.0, 0.0], np.float32))
    assert info["bytes_sent"] == pytest.approx(2 * 0.2 * 1.25e6 * 0.1)  # r_0 was in force
    np.testing.assert_allclose(env.rates_in_force, [0.1, 0.4, 0.2, 0.2])


def test_the_hosts_view_is_each_host_s_rate_and_its_paths_port_maxima():
    """Block h of observation='hosts' is [r_h, max over the ports h's flows cross of each
    feature], the same quantities as the ports view of the same episode, whose dynamics and
    info it leaves unchanged."""
    features = ["backlog", "drops", "bw_tx"]
    ports = IrokoEnv(traffic="stag_prob_0_2_3", episode_s=2.0, state_features=features)
    hosts = IrokoEnv(
        traffic="stag_prob_0_2_3", episode_s=2.0, state_features=features, observation="hosts"
    )
    assert hosts.observation_space.shape == (16 * 4,)
    assert hosts.observation_space.high.reshape(16, 4)[:, 2].tolist() == [np.inf] * 16  # drops
    po, _ = ports.reset(seed=3)
    ho, _ = hosts.reset(seed=3)
    np.testing.assert_array_equal(ho.reshape(16, 4)[:, 0], po[-16:])  # the lowest rate
    np.testing.assert_array_equal(ho.reshape(16, 4)[:, 1:], 0.0)
    P = ports.num_ports
    # host h crosses port p: a flow from h is routed through p (the flows, by hand)
    crossed = np.zeros((16, P), bool)
    for (src, _), path in zip(ports.flows, ports.flow_paths):
        crossed[src, [link for link in path if link < P]] = True
    rng = np.random.default_rng(0)
    congested = 0
    for _ in range(12):
        a = rng.uniform(0.2, 1.0, 16).astype(np.float32)
        po, _, _, _, pinfo = ports.step(a)
        ho, _, _, _, hinfo = hosts.step(a)
        assert hinfo == pinfo
        port_view, view = po[: P * 3].reshape(P, 3), ho.reshape(16, 4)
        np.testing.assert_array_equal(view[:, 0], po[-16:])
        for h in range(16):
            want = port_view[crossed[h]].max(axis=0) if crossed[h].any() else np.zeros(3)
            np.testing.assert_array_equal(view[h, 1:], want)
        congested += int((view[:, 1] > 0).sum())
    assert congested > 0  # some path queued: the maxima were not all zero
