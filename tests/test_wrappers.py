"""The reward wrappers: exact learned rewards, episode recording, refits, state, env checkers."""

from __future__ import annotations

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode

import metricwrap
from metricwrap.loader import load_spec_text
from metricwrap.wrappers import MetricReward, MetricRewardVector, wrap

SPEC = """
env: {id: CartPole-v1}          # not used by the wrappers: the env is the one wrapped
metric:
  components: {total: "sum(reward)", tagged: "sum(info.tag)"}
  aggregator: "total + tagged"
  set_size: 2
reward: {hidden_sizes: [], updates: 2, target_mix: 0.5, decompose: learned}
outer: {batch_sets: 2, extra_sets: 1, replay_capacity: 8}
agent: {params: {gamma: 0.5}}
"""


class Line(gym.Env):
    """obs = [t, episode]; env reward = 10·t + a; info.tag = t + 100; episode i lasts 2 + i % 2
    steps, terminated when even, truncated when odd."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, first: int = 0, stride: int = 1):
        self.episode, self.stride = first - stride, stride

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode += self.stride
        self.t = 0
        return self._obs(), {"tag": 100.0}

    def _obs(self):
        return np.array([self.t, self.episode], np.float32)

    def step(self, action):
        reward = 10.0 * self.t + float(np.asarray(action).reshape(-1)[0])
        self.t += 1
        end = self.t >= 2 + self.episode % 2
        odd = self.episode % 2 == 1
        return self._obs(), reward, end and not odd, end and odd, {"tag": self.t + 100.0}


def spec(**overrides):
    return load_spec_text(SPEC, "test.yaml", overrides)


def set_linear(net, weight, bias):
    """r(s, a) = W·[s, a] + b exactly: a bare linear layer, identity input normaliser."""
    with torch.no_grad():
        net.body[0].weight.copy_(torch.as_tensor(weight, dtype=torch.float32))
        net.body[0].bias.copy_(torch.as_tensor(bias, dtype=torch.float32))
        net.in_mean.zero_()
        net.in_var.fill_(1.0)


W1, B1 = [[1.0, 2.0, 3.0], [0.5, -1.0, 0.0]], [0.25, -0.5]
W2, B2 = [[-1.0, 0.0, 1.0], [2.0, 1.0, -2.0]], [0.0, 1.0]


def known(online):
    set_linear(online.learner.net, W1, B1)
    set_linear(online.learner.target, W2, B2)
    online.refresh()  # the per-step path reads numpy copies of the nets


def expected_vector(obs, act):
    x = np.clip(np.concatenate([obs, act]), -10, 10)  # the normaliser clamps inputs to ±10
    return 0.5 * (np.array(W1) @ x + B1) + 0.5 * (np.array(W2) @ x + B2)


def steps(env, actions, seed=0):
    """Step through ``actions``, resetting at episode ends; yields (s_t, reward, info)."""
    obs, _ = env.reset(seed=seed)
    for a in actions:
        prev = obs
        obs, r, term, trunc, info = env.step(np.array([a], np.float32))
        yield prev, r, info
        if term or trunc:
            obs, _ = env.reset()


def play(env, actions, seed=0):
    return list(steps(env, actions, seed))


def test_scalar_reward_is_w_dot_r_of_the_state_the_action_was_taken_in():
    env = wrap(Line(), spec(), refit_every=100)
    known(env.online)
    np.testing.assert_array_equal(env.online.weights, [0.5, 0.5])  # w before the first refit
    for prev, r, info in play(env, [0.5, -0.25, 1.0, 0.0, 0.75]):
        vec = expected_vector(prev, [info["env_reward"] - 10.0 * prev[0]])
        assert type(r) is float
        np.testing.assert_allclose(info["vector_reward"], vec, rtol=1e-6)
        assert info["vector_reward"].dtype == np.float32 and info["vector_reward"].shape == (2,)
        assert r == pytest.approx(0.5 * vec[0] + 0.5 * vec[1], rel=1e-6)
        assert "tag" in info  # the env's own info is kept
    assert [round(info["env_reward"], 6) for _, _, info in play(env, [0.5, -0.25])] == [0.5, 9.75]


def test_vector_output_and_reward_space():
    env = wrap(Line(), spec(), vector=True, refit_every=100)
    known(env.online)
    assert env.reward_space == gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    ((prev, r, info),) = play(env, [0.5])
    assert isinstance(r, np.ndarray) and r.dtype == np.float32 and r.shape == (2,)
    np.testing.assert_allclose(r, expected_vector(prev, [0.5]), rtol=1e-6)
    np.testing.assert_array_equal(r, info["vector_reward"])


def test_buffer_receives_nu_of_each_finished_episode():
    env = wrap(Line(), spec(), refit_every=100)
    acts = [0.5, -0.25, 1.0, 0.0, 0.75, 0.5, 0.5]  # episodes of 2, 3, 2 steps
    play(env, acts)
    # ν = (Σ env reward, Σ info.tag); rewards 10·t + a, tags t + 100 for t = 1..T
    expected = [
        [0.5 + 9.75, 101 + 102],
        [1.0 + 10.0 + 20.75, 101 + 102 + 103],
        [0.5 + 10.5, 101 + 102],
    ]
    np.testing.assert_allclose(env.online.buffer.nus, expected)
    assert env.online.episodes == 3
    np.testing.assert_array_equal(env.online.buffer.obs[1].numpy(), [[0, 1], [1, 1], [2, 1]])
    np.testing.assert_array_equal(env.online.buffer.action[1].numpy(), [[1.0], [0.0], [0.75]])


def test_refit_every_k_episodes_and_weights_from_j_hat():
    env = wrap(Line(), spec(), refit_every=2, refit_budget=None)
    online = env.online
    history = []
    env.reset(seed=0)
    for _ in range(12):  # episodes of 2, 3, 2, 3, 2 steps end at steps 2, 5, 7, 10, 12
        _, _, term, trunc, _ = env.step(np.array([0.5], np.float32))
        history.append((online.episodes, online.refits))
        if term or trunc:
            env.reset()
    assert [h[0] for h in history] == [0, 1, 1, 1, 2, 2, 3, 3, 3, 4, 4, 5]
    assert [h[1] for h in history] == [0, 0, 0, 0, 1, 1, 1, 1, 1, 2, 2, 2]
    assert online.pending == 1

    # w = ∇ρ̂(Ĵ) at the mean learned return of the n_η·k = 4 latest trajectories (γ = 0.5)
    known(online)
    with torch.no_grad():  # ρ̂(y) = μ + σ·(c·[y0, y1, y0², y0·y1, y1²] + bias)
        online.learner.rho_hat.coef.copy_(torch.tensor([1.0, -2.0, 0.5, 0.25, -1.0]))
        online.learner.rho_hat.sigma.fill_(2.0)
    online.update_weights()
    returns = []
    for k in (1, 2, 3, 4):  # episode k lasts 2 + k % 2 steps, action 0.5 throughout
        steps = [expected_vector([t, k], [0.5]) * 0.5**t for t in range(2 + k % 2)]
        returns.append(np.sum(steps, axis=0))
    j0, j1 = np.mean(returns, axis=0)
    np.testing.assert_allclose(online.j_hat, [j0, j1], rtol=1e-6)
    grad = 2.0 * np.array([1.0 + 2 * 0.5 * j0 + 0.25 * j1, -2.0 + 0.25 * j0 - 2 * 1.0 * j1])
    np.testing.assert_allclose(online.weights, grad, rtol=1e-5)


def test_a_refit_changes_the_reward_only_at_the_kth_episode():
    env = wrap(Line(), spec(), refit_every=2, refit_budget=None)
    probe_obs, probe_act = np.array([[1.0, 7.0]]), np.array([[0.3]])
    seen = []
    for _ in steps(env, [0.5] * 10):
        seen.append(env.online.vector_rewards(probe_obs, probe_act)[0].copy())
    changes = [i for i in range(1, len(seen)) if not np.array_equal(seen[i], seen[i - 1])]
    assert changes == [4, 9]  # the steps that finished the 2nd and 4th episodes


def test_vector_wrapper_records_the_same_episodes_under_both_autoreset_modes():
    episodes = {}
    for mode in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        # sub-env 0 plays episodes 0, 2, 4 ... (2 steps), sub-env 1 plays 1, 3, 5 ... (3 steps)
        envs = gym.vector.SyncVectorEnv(
            [lambda: Line(0, 2), lambda: Line(1, 2)], autoreset_mode=mode
        )
        env = wrap(envs, spec(**{"outer.replay_capacity": 32}), refit_every=100)
        assert isinstance(env, MetricRewardVector)
        known(env.online)
        obs, _ = env.reset(seed=0)
        for _ in range(14):
            act = 0.1 * obs[:, :1] - 0.02 * obs[:, 1:]  # a function of the state: same in both
            prev = obs
            obs, r, term, trunc, info = env.step(act)
            valid = info["_vector_reward"]
            assert r.shape == (2,) and r.dtype == np.float64
            for i in np.flatnonzero(valid):
                np.testing.assert_allclose(
                    info["vector_reward"][i], expected_vector(prev[i], act[i]), rtol=1e-6
                )
                assert r[i] == pytest.approx(info["vector_reward"][i].mean(), rel=1e-6)
            # NEXT_STEP's fake reset transition earns exactly 0; SAME_STEP has none
            assert (r[~valid] == 0).all() and (info["vector_reward"][~valid] == 0).all()
            assert valid.all() or mode == AutoresetMode.NEXT_STEP
        buf = env.online.buffer
        episodes[mode] = [
            (o.numpy().tolist(), a.numpy().tolist(), n.tolist())
            for o, a, n in zip(buf.obs, buf.action, buf.nus, strict=True)
        ]
    nxt, same = episodes[AutoresetMode.NEXT_STEP], episodes[AutoresetMode.SAME_STEP]
    # 14 steps: SAME_STEP finishes 7 + 4 episodes; NEXT_STEP spends a step per reset: 5 + 3
    assert (len(same), len(nxt)) == (11, 8)
    assert all(ep in same for ep in nxt)
    for obs, act, _ in nxt:  # whole episodes from t = 0, s_t the state a_t was taken in
        ep = int(obs[0][1])
        assert [row[0] for row in obs] == list(range(2 + ep % 2))
        expected = [0.1 * t - 0.02 * ep for t in range(len(obs))]
        np.testing.assert_allclose([a[0] for a in act], expected, atol=1e-6)


def test_state_round_trip_gives_identical_rewards(tmp_path):
    a = wrap(Line(), spec(), refit_every=2, refit_budget=None, seed=3)
    play(a, [0.5, -0.5, 0.25, 1.0, 0.0, 0.5, 0.5])  # 3 episodes, 1 refit
    assert a.online.refits == 1
    a.save(tmp_path / "reward.pt")
    b = wrap(Line(first=4), spec(), refit_every=2, refit_budget=None, seed=99)  # where a stopped
    b.load_state_dict(torch.load(tmp_path / "reward.pt", weights_only=True))
    acts = [0.1 * k for k in range(20)]
    ra, rb = play(a, acts, seed=5), play(b, acts, seed=5)
    assert a.online.refits == b.online.refits == 5  # 1 pending + 8 more episodes: 4 refits
    assert [r for _, r, _ in ra] == [r for _, r, _ in rb]
    np.testing.assert_array_equal(a.online.weights, b.online.weights)


def test_state_of_another_env_is_refused():
    a = wrap(Line(), spec())
    b = wrap(gym.make("CartPole-v1"), spec())
    with pytest.raises(ValueError, match="obs_dim, act_dim"):
        b.load_state_dict(a.state_dict())


def test_discrete_actions_enter_the_reward_one_hot():
    env = wrap(gym.make("CartPole-v1"), spec(), refit_every=100)
    w = np.arange(12, dtype=np.float32).reshape(2, 6) / 10
    set_linear(env.online.learner.net, w, [0.0, 0.0])
    set_linear(env.online.learner.target, w, [0.0, 0.0])
    env.online.refresh()
    obs, _ = env.reset(seed=0)
    _, r, _, _, info = env.step(1)
    np.testing.assert_allclose(
        info["vector_reward"], w @ np.concatenate([obs, [0.0, 1.0]]), rtol=1e-6
    )


def test_gamma_comes_from_the_agent_params():
    assert wrap(Line(), spec()).online.gamma == 0.5
    assert wrap(Line(), spec(**{"agent.params": {}})).online.gamma == 0.99


@pytest.mark.parametrize("path", [None, "specs/pendulum_hybrid.yaml"])  # learned; mixed
def test_env_checkers_pass_on_the_wrapped_env(path):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    given = spec() if path is None else path
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Pendulum's asymmetric action box; wrapped-env notices
        gym_check(wrap(gym.make("Pendulum-v1"), given))
        sb3_check(wrap(gym.make("Pendulum-v1"), given))


def test_wrap_is_public_and_checks_its_arguments(tmp_path):
    assert metricwrap.wrap is wrap and "wrap" in metricwrap.__all__
    path = tmp_path / "s.yaml"
    path.write_text(SPEC)
    assert isinstance(wrap(Line(), str(path)), MetricReward)
    with pytest.raises(FileNotFoundError, match="spec: no spec file at .*missing.yaml"):
        wrap(Line(), tmp_path / "missing.yaml")
    with pytest.raises(TypeError, match="spec: expected a metricwrap Spec.*got dict"):
        wrap(Line(), {"env": {}})
    with pytest.raises(TypeError, match="env: expected a gymnasium.Env.*got str"):
        wrap("Pendulum-v1", spec())
    with pytest.raises(ValueError, match="refit_every: expected a positive int"):
        wrap(Line(), spec(), refit_every=0)
    with pytest.raises(TypeError, match="env.observation_space.*FlattenObservation"):
        wrap(gym.make("Blackjack-v1"), spec())


# ---- the per-step numpy path and background refits ------------------------------------------


@pytest.mark.parametrize("activation", ["relu", "tanh"])
@pytest.mark.parametrize("use_target", [True, False])
def test_numpy_rewards_agree_with_the_torch_nets(activation, use_target):
    from metricwrap.metrics import Metric
    from metricwrap.reward import RewardLearner
    from metricwrap.spec import MetricSpec, RewardSpec

    metric = Metric(MetricSpec(catalog="standard_rl"))
    reward = RewardSpec(
        hidden_sizes=[32, 16], activation=activation, use_target=use_target, target_mix=0.3
    )
    learner = RewardLearner(5, 2, metric, reward, 0.99, dim=3, seed=1)
    rng = np.random.default_rng(0)
    obs = rng.normal(3.0, 5.0, (64, 5)).astype(np.float32)
    act = rng.normal(0.0, 40.0, (64, 2)).astype(np.float32)  # some inputs beyond the ±10 clamp
    learner.observe(torch.from_numpy(obs[:32]), torch.from_numpy(act[:32]))
    with torch.no_grad():  # a target that differs from the net, as after some fits
        for p in learner.target.parameters():
            p.add_(torch.randn(p.shape, generator=torch.Generator().manual_seed(2)))
    learner.target.in_mean.fill_(0.5)
    fast = learner.numpy_rewards()(obs, act)
    slow = learner.rewards(torch.from_numpy(obs), torch.from_numpy(act)).numpy()
    assert fast.dtype == np.float32 and fast.shape == (64, 3)
    np.testing.assert_allclose(fast, slow, rtol=1e-5, atol=1e-6)  # float32, other sum order


@pytest.mark.parametrize("activation", ["relu", "tanh"])
@pytest.mark.parametrize("shared", [True, False])
@pytest.mark.parametrize("hidden", [[32, 16], []])
def test_the_one_pair_path_agrees_with_the_torch_nets_and_folds_the_action_clip(
    activation, shared, hidden
):
    """NumpyReward.one: one (s, a) at a time, the Box clip folded into the normaliser's,
    against the torch nets on the clipped action (inputs beyond both clips included)."""
    from metricwrap.metrics import Metric
    from metricwrap.reward import RewardLearner
    from metricwrap.spec import MetricSpec, RewardSpec

    metric = Metric(MetricSpec(catalog="standard_rl"))
    reward = RewardSpec(hidden_sizes=hidden, activation=activation, target_mix=0.3)
    learner = RewardLearner(5, 2, metric, reward, 0.99, dim=3, seed=1)
    rng = np.random.default_rng(0)
    obs = rng.normal(3.0, 5.0, (64, 5)).astype(np.float32)
    act = rng.normal(0.0, 4.0, (64, 2)).astype(np.float32)
    learner.observe(torch.from_numpy(obs[:32]), torch.from_numpy(act[:32] / 10))
    with torch.no_grad():
        for p in learner.target.parameters():
            p.add_(torch.randn(p.shape, generator=torch.Generator().manual_seed(2)))
        if shared:  # as after a soft update: the target has the net's normaliser
            learner.target.in_mean.copy_(learner.net.in_mean)
            learner.target.in_var.copy_(learner.net.in_var)
        else:
            learner.target.in_mean.fill_(0.5)
    fast = learner.numpy_rewards()
    assert fast.tiles == (1 if shared else 2)
    low, high = np.array([-1.0, -np.inf], np.float32), np.array([0.5, 2.0], np.float32)
    one = fast.one(low, high)
    clipped = np.clip(act, low, high)
    slow = learner.rewards(torch.from_numpy(obs), torch.from_numpy(clipped)).numpy()
    got = np.stack([one(o, a) for o, a in zip(obs, act)])
    assert got.dtype == np.float32 and got.shape == (64, 3)
    tol = 1e-6 * np.abs(slow).max()  # float32 sums in another order (outputs up to ~400)
    np.testing.assert_allclose(got, slow, rtol=1e-5, atol=tol)
    np.testing.assert_allclose(fast(obs, clipped), slow, rtol=1e-5, atol=tol)
    first = one(obs[0], act[0])
    one(obs[1], act[1])
    np.testing.assert_array_equal(first, got[0])  # a new array each call, not a buffer


def test_the_wrapper_step_reward_is_the_batched_reward_for_discrete_and_box_actions():
    """MetricReward's per-step path (one pair) gives the batched path's numbers: a Box action
    outside its bounds is clipped, a Discrete one encoded one-hot."""
    box = wrap(Line(), spec())
    box.reset(seed=0)
    obs_t = box._obs.copy()
    _, r, _, _, info = box.step(np.array([3.0], np.float32))  # beyond the bound 1
    vec, scalar = box.online.rewards(obs_t[None], np.array([[3.0]], np.float32))
    np.testing.assert_allclose(info["vector_reward"], vec[0], rtol=1e-6, atol=1e-7)
    assert r == pytest.approx(float(scalar[0]), rel=1e-5, abs=1e-7)
    cart = wrap(gym.make("CartPole-v1"), spec(**{"metric.components.ret": "sum(reward)"}))
    obs, _ = cart.reset(seed=0)
    _, r, _, _, info = cart.step(1)
    vec, scalar = cart.online.rewards(np.asarray(obs)[None], np.array([1]))
    np.testing.assert_allclose(info["vector_reward"], vec[0], rtol=1e-6, atol=1e-7)
    assert r == pytest.approx(float(scalar[0]), rel=1e-5, abs=1e-7)


def test_background_refit_never_exposes_a_half_updated_net(monkeypatch):
    import threading

    env = wrap(Line(), spec(), refit_every=2, refit_budget=None, refit="background")
    online = env.online
    inside, release = threading.Event(), threading.Event()
    real_fit = online.learner.fit

    def slow_fit(*args, **kwargs):
        stats = real_fit(*args, **kwargs)  # the torch nets are now new...
        inside.set()
        release.wait(10)  # ... while the caller keeps stepping
        return stats

    monkeypatch.setattr(online.learner, "fit", slow_fit)
    probe = (np.array([[1.0, 7.0]], np.float32), np.array([[0.3]], np.float32))
    before = online.vector_rewards(*probe).copy()
    weights = online.weights.copy()
    env.reset(seed=0)
    for _ in range(5):  # episodes of 2 and 3 steps: the 2nd ends at step 5, a refit point
        env.step(np.array([0.5], np.float32))
    assert inside.wait(10)
    torch_now = online.learner.rewards(torch.from_numpy(probe[0]), torch.from_numpy(probe[1]))
    assert not np.allclose(torch_now.numpy(), before)  # the fit has changed the nets
    for _ in range(4):  # stepping on: the old reward and weights, exactly
        _, r, _, _, info = env.step(np.array([0.5], np.float32))
        np.testing.assert_array_equal(online.vector_rewards(*probe), before)
        np.testing.assert_array_equal(online.weights, weights)
        assert r == pytest.approx(float(info["vector_reward"] @ weights), rel=1e-6)
    assert online.refits == 0
    release.set()
    online.wait()
    assert online.refits == 1
    np.testing.assert_allclose(online.vector_rewards(*probe), torch_now.numpy(), rtol=1e-5)


def test_background_refits_train_and_state_waits_for_them(tmp_path):
    env = wrap(Line(), spec(), refit_every=2, refit_budget=None, refit="background")
    for _ in steps(env, [0.5] * 60):
        pass
    state = env.state_dict()  # waits for a fit in progress
    assert env.online.refits >= 1 and state["refits"] == env.online.refits
    with pytest.raises(ValueError, match="refit: expected 'sync', 'background' or 'process'"):
        wrap(Line(), spec(), refit="later")


# ---- refits in a child process (each test spawns one: ~1–2 s of start-up) ---------------------


def play_waiting(env, actions, seed=0):
    """``play``, waiting after each step for a fit in progress: the sync mode's refit points."""
    out = []
    for step in steps(env, actions, seed):
        env.online.wait()
        out.append(step)
    return out


def assert_same_state(a, b, where="state"):
    assert type(a) is type(b), where
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            assert_same_state(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_state(x, y, f"{where}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b), where
    else:
        assert a == b, where


@pytest.mark.parametrize("budget", [None, 1000.0])
def test_process_refits_equal_sync_refits_and_close_stops_the_child(budget):
    a = wrap(Line(), spec(), refit_every=2, refit_budget=budget, seed=3)
    play(a, [0.5, -0.5, 0.25, 1.0, 0.0, 0.5, 0.5])  # 3 episodes, 1 refit
    b = wrap(Line(first=4), spec(), refit_every=2, refit_budget=budget, seed=99, refit="process")
    b.load_state_dict(a.state_dict())  # the child's loop becomes a's too
    acts = [0.1 * k for k in range(20)]
    ra, rb = play(a, acts, seed=5), play_waiting(b, acts, seed=5)
    # 1 pending + 8 more episodes: 4 refits (a budget of 1,000 rows a step pays for each: an
    # episode earns 2,000–3,000 rows, a fit of 2 gradient steps costs 3,000 + 2 · ~610)
    assert a.online.refits == b.online.refits == 5
    assert a.online.component.spent == b.online.component.spent
    assert (a.online.component.spent == 0) == (budget is None)
    assert [r for _, r, _ in ra] == [r for _, r, _ in rb]  # the fits are sync's, bit for bit
    np.testing.assert_array_equal(a.online.weights, b.online.weights)
    np.testing.assert_array_equal(a.online.j_hat, b.online.j_hat)
    assert a.online.last_fit == b.online.last_fit
    assert_same_state(a.state_dict(), b.state_dict())  # the parent's mirror of the child
    worker = b.online.server
    b.close()
    assert not worker.alive and worker.process.exitcode == 0
    with pytest.raises(metricwrap.RunError, match=r"process was stopped \(the env was closed\)"):
        play(b, [0.5] * 3)  # the next episode end looks for the child


def test_process_refit_switches_the_reward_as_one_object_at_an_episode_end():
    sync = wrap(Line(), spec(), refit_every=2, refit_budget=None)
    env = wrap(Line(), spec(), refit_every=2, refit_budget=None, refit="process")
    online = env.online
    probe = (np.array([[1.0, 7.0]], np.float32), np.array([[0.3]], np.float32))
    old = (online.vector_rewards(*probe).copy(), online.weights.copy(), online.j_hat.copy())
    net = [p.clone() for p in online.learner.net.parameters()]
    play(sync, [0.5] * 5)  # episodes of 2 and 3 steps: the 2nd ends at step 5, a refit point
    assert sync.online.refits == 1
    out = iter(steps(env, [0.5] * 7))
    for _ in range(5):
        next(out)
    assert online.server.pending and online.server._conn.poll(60)  # the fit is back ...
    _, r, info = next(out)  # ... but mid-episode the step keeps the old reward, whole
    assert online.refits == 0 and online.episodes == 2
    np.testing.assert_array_equal(online.vector_rewards(*probe), old[0])
    np.testing.assert_array_equal(online.weights, old[1])
    np.testing.assert_array_equal(online.j_hat, old[2])
    assert r == float(info["vector_reward"] @ old[1])
    assert all(torch.equal(p, q) for p, q in zip(online.learner.net.parameters(), net))
    next(out)  # the 3rd episode ends: the fit is taken in, reward, w and Ĵ together
    assert online.refits == 1 and online.episodes == 3
    np.testing.assert_array_equal(online.vector_rewards(*probe), sync.online.vector_rewards(*probe))
    np.testing.assert_array_equal(online.weights, sync.online.weights)
    np.testing.assert_array_equal(online.j_hat, sync.online.j_hat)
    assert not np.array_equal(online.vector_rewards(*probe), old[0])
    env.close()


def test_a_killed_reward_fit_process_raises_a_clear_error():
    import os
    import signal

    env = wrap(Line(), spec(), refit_every=2, refit_budget=None, refit="process")
    process = env.online.server.process
    os.kill(process.pid, signal.SIGKILL)
    process.join(30)
    with pytest.raises(metricwrap.RunError, match=r"stopped unexpectedly \(exit code -9\)"):
        play(env, [0.5] * 2)  # the first episode end looks for the child
    env.close()  # nothing left to stop: no error


# ---- every ν component reaches the user: exact terms beside r_ψ (D′ = D) ----------------------

EXACT = SPEC.replace("decompose: learned", "decompose: auto").replace(
    'aggregator: "total + tagged"', 'aggregator: "total * tagged / 100"'
)  # both components decompose: r_t = (env reward, info.tag), ρ̂ = ρ, nothing learned
MIXED = (
    SPEC.replace("decompose: learned", "decompose: auto")
    .replace('tagged: "sum(info.tag)"', 'peak: "max(info.tag)"')
    .replace('"total + tagged"', '"total + peak"')
)  # total exact, peak (a max) learned by r_ψ


def known_learned(online):
    """r_ψ(s, a) = 0.5·(W1[0]·[s, a] + B1[0]) + 0.5·(W2[0]·[s, a] + B2[0]): one learned output."""
    set_linear(online.learner.net, W1[:1], B1[:1])
    set_linear(online.learner.target, W2[:1], B2[:1])
    online.refresh()


def test_the_readme_pendulum_example_returns_both_components():
    env = wrap(gym.make("Pendulum-v1"), "specs/pendulum_hybrid.yaml", vector=True)
    assert env.reward_space.shape == (2,)
    assert env.online.exact.index == [0] and env.online.learner.dim == 1  # height exact
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        action = env.action_space.sample()
        prev = obs
        obs, r, _, _, info = env.step(action)
        # height = mean((1 + obs[0]) / 2) over Pendulum's 200 steps: r_t = (1 + cos θ_t) / 400
        assert r[0] == pytest.approx((1 + prev[0]) / 2 / 200, rel=1e-6)
        learned = env.online.vector_rewards(prev[None], action[None])[0, 0]
        assert r[1] == pytest.approx(learned, rel=1e-5)  # frugal (a square root) from r_ψ
    scalar = wrap(gym.make("Pendulum-v1"), "specs/pendulum_hybrid.yaml")
    assert scalar.online.dim == 2 and scalar.online.weights.tolist() == [0.5, 0.5]


@pytest.mark.parametrize("vector", [False, True])
def test_an_all_exact_spec_gives_the_exact_terms_and_the_chain_rule_of_rho(vector):
    env = wrap(Line(), load_spec_text(EXACT, "exact.yaml"), vector=vector, refit_every=2)
    online = env.online
    assert online.learner is None and online.dim == 2
    got = play(env, [0.5] * 6)  # episodes of 2 and 3 steps, then one step of the third
    for k, (prev, r, info) in enumerate(got):
        exact = [10.0 * prev[0] + 0.5, prev[0] + 1 + 100]  # (env reward, info.tag after the step)
        np.testing.assert_array_equal(info["vector_reward"], np.float32(exact))
        w = [0.5, 0.5] if k < 5 else [254.5 / 100, 21.25 / 100]  # refitted at the 5th step
        scalar = np.float32(exact) @ np.float32(w)
        if vector:
            np.testing.assert_array_equal(r, info["vector_reward"])
        else:
            assert r == pytest.approx(float(scalar), rel=1e-6)
    # ν0 = (0.5 + 10.5, 101 + 102), ν1 = (0.5 + 10.5 + 20.5, 101 + 102 + 103); ρ = total·tagged/100
    # w = ∇ρ(mean ν) = (mean tagged, mean total) / 100 with mean ν = (21.25, 254.5)
    np.testing.assert_allclose(online.j_hat, [21.25, 254.5])
    np.testing.assert_allclose(online.weights, [2.545, 0.2125], rtol=1e-6)
    assert online.refits == 1 and online.last_fit is None


@pytest.mark.parametrize("vector", [False, True])
def test_a_mixed_spec_puts_the_exact_and_learned_components_in_nus_order(vector):
    env = wrap(Line(), load_spec_text(MIXED, "mixed.yaml"), vector=vector, refit_every=100)
    known_learned(env.online)
    assert env.online.exact.index == [0] and env.online.learner.dim == 1
    if vector:
        assert env.reward_space.shape == (2,)
    for prev, r, info in play(env, [0.5, -0.25, 1.0, 0.0]):
        act = info["env_reward"] - 10.0 * prev[0]
        learned = expected_vector(prev, [act])[0]
        expected = np.float32([info["env_reward"], learned])
        np.testing.assert_allclose(info["vector_reward"], expected, rtol=1e-6)
        if vector:
            np.testing.assert_array_equal(r, info["vector_reward"])
        else:
            assert r == pytest.approx(0.5 * expected[0] + 0.5 * expected[1], rel=1e-6)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("vector", [False, True])
def test_the_vector_wrapper_gives_every_component_under_both_autoreset_modes(mode, vector):
    text = MIXED.replace('total: "sum(reward)", peak: "max(info.tag)"',
                         'total: "max(reward)", peak: "sum(info.tag)"')  # fmt: skip
    envs = gym.vector.SyncVectorEnv([lambda: Line(0, 2), lambda: Line(1, 2)], autoreset_mode=mode)
    env = wrap(envs, load_spec_text(text, "mixed.yaml"), vector=vector, refit_every=100)
    known_learned(env.online)
    assert env.online.exact.index == [1]  # peak = Σ info.tag exact, total (a max) learned
    if vector:
        assert env.single_reward_space.shape == (2,) and env.reward_space.shape == (2, 2)
    obs, _ = env.reset(seed=0)
    for _ in range(12):
        act = 0.1 * obs[:, :1] - 0.02 * obs[:, 1:]
        prev = obs
        obs, r, term, trunc, info = env.step(act)
        valid = info["_vector_reward"]
        for i in np.flatnonzero(valid):
            # info.tag = t + 100 after the step (SAME_STEP: from final_info at an episode end)
            expected = [expected_vector(prev[i], act[i])[0], prev[i][0] + 1 + 100]
            np.testing.assert_allclose(info["vector_reward"][i], expected, rtol=1e-6)
            scalar = r[i] if not vector else r[i] @ env.online.weights
            assert scalar == pytest.approx(0.5 * expected[0] + 0.5 * expected[1], rel=1e-6)
        assert (info["vector_reward"][~valid] == 0).all()
    assert env.online.episodes >= 5


# ---- the true metric in the info of an episode's last step ------------------------------------


def test_each_episode_end_carries_its_nu_by_name_and_the_running_rho():
    env = wrap(Line(), load_spec_text(EXACT, "exact.yaml"), refit_every=2)
    ends = [info["metric"] for _, _, info in play(env, [0.5] * 7) if "metric" in info]
    assert [e["nu"] for e in ends] == [
        {"total": 11.0, "tagged": 203.0},
        {"total": 31.5, "tagged": 306.0},
        {"total": 11.0, "tagged": 203.0},
    ]
    # ρ(mean ν) over the n_η·k = 4 latest episodes: ρ = total · tagged / 100
    assert ends[0]["rho"] == pytest.approx(11.0 * 203 / 100)
    assert ends[1]["rho"] == pytest.approx(21.25 * 254.5 / 100)
    assert ends[2]["rho"] == pytest.approx((53.5 / 3) * (712 / 3) / 100)
    assert [e["refits"] for e in ends] == [0, 1, 1] and ends[1]["fit"] == {}
    learned = wrap(Line(), spec(), refit_every=2, refit_budget=None)
    ends = [info["metric"] for _, _, info in play(learned, [0.5] * 5) if "metric" in info]
    assert ends[0]["fit"] == {} and set(ends[1]["fit"]) >= {"reward/fit", "reward/loss"}


def test_the_vector_wrapper_reports_finished_episodes_masked_per_sub_env():
    envs = gym.vector.SyncVectorEnv([lambda: Line(0, 2), lambda: Line(1, 2)])
    env = wrap(envs, load_spec_text(EXACT, "exact.yaml"), refit_every=100)
    env.reset(seed=0)
    seen = []
    for _ in range(6):
        *_, info = env.step(np.full((2, 1), 0.5, np.float32))
        if "metric" in info:
            seen.append((info["_metric"].tolist(), info["metric"]["nu"]["total"].tolist()))
    # sub-env 0 plays 2-step episodes (ends at steps 2, 5), sub-env 1 3-step ones (step 3)
    assert seen == [([True, False], [11.0, 0.0]), ([False, True], [0.0, 31.5]),
                    ([True, False], [11.0, 0.0])]  # fmt: skip


STEP_TERMS = {  # ν components that decompose, and what their per-step terms read
    "plain": "sum(reward)",
    "info": "discounted_sum(2 * info.a - obs[1] / 3, 0.9)",
    "functions": "sum(exp(obs[0]) / (1 + abs(action[1])) - sqrt(abs(info.b)) * log(2))",
    "flags": "sum((obs[0] > 0.5) * reward - terminated + 0.5 * truncated)",
    "chain": "sum((0 < obs[2] <= 1) * power(obs[1], 2) + c * square(action[0]))",
    "mean": "mean(tanh(obs[2]) - cos(info.a) + sin(-reward)) + 3 * length()",
    "ratio": "sum(reward / info.b)",  # info.b may be 0: inf, as the walker gives
}


def random_steps(rng, rows):
    """``rows`` random transitions as batched fields ``(R, ...)`` (the walker's input)."""
    return {
        "obs": rng.normal(size=(rows, 3)),
        "action": rng.uniform(-1, 1, size=(rows, 2)),
        "reward": np.float32(rng.normal(size=rows)).astype(np.float64),
        "terminated": (rng.random(rows) < 0.3).astype(np.float64),
        "truncated": (rng.random(rows) < 0.3).astype(np.float64),
        "info.a": rng.normal(size=rows),
        "info.b": np.where(rng.random(rows) < 0.1, 0.0, rng.normal(size=rows)),
    }


def test_the_compiled_step_terms_equal_the_walker_on_random_transitions():
    from metricwrap.metrics import Metric
    from metricwrap.reward.exact import decompositions, one_step
    from metricwrap.spec import MetricSpec

    metric = Metric(MetricSpec(components=STEP_TERMS, aggregator="plain", params={"c": 0.25}))
    parts = decompositions(metric, 7)
    assert all(d.decomposes for d in parts)
    fields = random_steps(np.random.default_rng(0), 500)
    for d in parts:
        walker = d.evaluate(fields, 7)
        compiled = one_step(d, 7)
        assert compiled is not None, d.source
        for row in range(500):
            one = {k: v[row] if v.ndim == 1 else v[row].copy() for k, v in fields.items()}
            got = compiled(one)
            if np.isfinite(walker[row]):
                assert abs(got - walker[row]) <= 1e-12 * max(1.0, abs(walker[row])), d.source
            else:
                assert not np.isfinite(got)


def test_a_term_without_a_compiled_form_is_left_to_the_walker():
    from metricwrap.expr.compile import NuExpr, step_function

    nu = NuExpr("sum(ggf(obs, w) + info.tag)", {"w": [0.75, 0.25]})  # a vector inside
    assert step_function(nu.tree.body.args[0], nu.kinds, nu.scope) is None
    text = (
        SPEC.replace("decompose: learned", "decompose: auto")
        .replace('tagged: "sum(info.tag)"', 'tagged: "sum(ggf(obs, w) + info.tag)"')
        .replace("set_size: 2", "set_size: 2\n  params: {w: [0.75, 0.25]}")
    )
    env = wrap(Line(), load_spec_text(text, "walker.yaml"), vector=True, refit_every=100)
    for prev, r, info in play(env, [0.5, -0.25, 1.0]):
        ggf = np.sort(prev.astype(np.float64)) @ np.array([0.75, 0.25])
        assert r[1] == np.float32(ggf + info["tag"])  # the walker's number


@pytest.mark.parametrize("discrete", [False, True])
def test_the_wrapper_one_step_exact_rewards_are_the_batched_ones_bit_for_bit(discrete):
    from metricwrap.wrappers.step import exact_rewards, one_step_fields

    terms, params = dict(STEP_TERMS), "\n  params: {c: 0.25}"
    if discrete:  # a Discrete action; a vector reward, read by entry
        terms = {"entries": "sum(obs[0] * reward[1] - reward[0])", "plain": STEP_TERMS["info"]}
        params = ""
    text = (
        "env: {id: CartPole-v1, max_episode_steps: 7}\nmetric:" + params
        + f"\n  components: {json.dumps(terms)}\n  aggregator: plain\n"
    )  # fmt: skip
    online = wrap(
        gym.make("CartPole-v1"), load_spec_text(text, "terms.yaml"), refit_every=100
    ).online
    exact = online.exact
    assert exact is not None and exact.dim == len(terms)
    rng = np.random.default_rng(1)
    fields = random_steps(rng, 300)
    for row in range(300):
        obs = np.float32(fields["obs"][row])
        action = int(rng.integers(2)) if discrete else np.float32(fields["action"][row])
        info = {"a": fields["info.a"][row], "b": fields["info.b"][row]}
        if discrete:
            info["vector_reward"] = np.float32(rng.normal(size=2))
        step = (fields["reward"][row], bool(fields["terminated"][row]), False, info)
        one = exact.rewards_one(one_step_fields(exact, obs, action, step))
        if "ratio" not in terms or info["b"] != 0.0:
            batched = exact_rewards(exact, obs[None], np.asarray(action)[None], step)[0]
            np.testing.assert_array_equal(one, batched)
        else:  # reward / info.b is not finite: the batched path words the error
            assert one is None
            with pytest.raises(metricwrap.RunError, match="metric.components.ratio"):
                online.reward_one(obs, action, step)


def test_a_budget_pays_for_the_gradient_steps_it_counts():
    from metricwrap.reward.refit import FIT_ROWS, STEP_ROWS

    assert (FIT_ROWS, STEP_ROWS) == (3000, 600)  # the numbers worked out below
    env = wrap(Line(), spec(), refit_every=2, refit_budget=700.0)
    component = env.online.component
    play(env, [0.5] * 5)  # episodes of 2 and 3 steps: 3,500 rows earned
    # one step reads both trajectories (n = n_η = 2: drawn with probability 1), 2 + 3 rows:
    # 605 rows a step; 3,500 − 3,000 < 605 pays for none
    assert env.online.refits == 0 and component.spent == 0.0
    play(env, [0.5] * 5)  # 2 more: 7,000 earned; drawn 1 − (1 − 2/4)² = 0.75 of 10 rows
    # (7,000 − 3,000) // 607.5 = 6 steps, capped at reward.updates = 2
    assert env.online.refits == 1 and component.spent == 3000 + 2 * 607.5
    assert component.earned == 7000.0
    with pytest.raises(ValueError, match="refit_budget"):
        wrap(Line(), spec(), refit_budget=0.0)


def test_a_discrete_action_s_looked_up_row_is_the_encoder_s_bit_for_bit():
    """The one-pair path reads a Discrete action's one-hot row from rows the encoder made once:
    the reward is the one of the encoder's own encoding of that action, bit for bit, for every
    integer form an agent passes (and a float index, which the encoder casts)."""
    env = wrap(gym.make("CartPole-v1"), spec(**{"metric.components.ret": "sum(reward)"}))
    obs, _ = env.reset(seed=0)
    online = env.online
    obs = np.asarray(obs, np.float32)
    for action in (0, 1, np.int64(1), np.array(0), 1.0):
        expected = online._current.one(obs, online.encoder.encode(action))
        got, _ = online.reward_one(obs, action, (1.0, False, False, {"tag": 0.0}))
        np.testing.assert_array_equal(got, expected)


def test_the_refit_component_counts_the_gradient_steps_its_fits_made():
    env = wrap(Line(), spec(**{"reward.updates": 8}), refit_every=2, refit_budget=1000.0)
    component = env.online.component
    play(env, [0.5] * 5)  # 5,000 rows earned; (5,000 − 3,000) // 605 = 3 steps
    assert env.online.refits == 1 and component.gradient_steps == 3
    assert component.spent == 3000 + 3 * 605
    play(env, [0.5] * 5)  # 185 left + 5,000: (5,185 − 3,000) // 607.5 = 3 more
    assert env.online.refits == 2 and component.gradient_steps == 6
    assert component.spent == 3000 + 3 * 605 + 3000 + 3 * 607.5
    full = wrap(Line(), spec(), refit_every=2, refit_budget=None)
    play(full, [0.5] * 10)  # every refit point: reward.updates = 2 steps on whole trajectories
    assert full.online.refits == 2 and full.online.component.gradient_steps == 4


def test_budgeted_refits_are_the_same_given_the_seed_and_survive_a_state_round_trip(tmp_path):
    acts = [0.1 * (k % 7) - 0.3 for k in range(40)]
    a, b = (wrap(Line(), spec(), refit_every=2, refit_budget=1000.0, seed=3) for _ in range(2))
    ra, rb = play(a, acts), play(b, acts)
    assert a.online.refits == b.online.refits >= 4
    assert [r for _, r, _ in ra] == [r for _, r, _ in rb]
    other = wrap(Line(), spec(), refit_every=2, refit_budget=1000.0, seed=4)
    assert [r for _, r, _ in play(other, acts)] != [r for _, r, _ in ra]
    a.save(tmp_path / "reward.pt")
    c = wrap(Line(first=a.env.unwrapped.episode + 1), spec(), refit_every=2,
             refit_budget=1000.0, seed=99)  # fmt: skip
    c.load(tmp_path / "reward.pt")
    assert (c.online.component.earned, c.online.component.spent) == (
        a.online.component.earned,
        a.online.component.spent,
    )
    more = [0.2] * 15
    first = a.env.unwrapped.episode + 1
    a.env.unwrapped.episode = first - 1  # a continues where c starts
    assert [r for _, r, _ in play(a, more)] == [r for _, r, _ in play(c, more)]
    assert a.online.refits == c.online.refits


def test_sampled_rows_estimate_the_learned_return_without_bias():
    from metricwrap.data.replay import TrajectoryBuffer
    from metricwrap.data.trajectory import Trajectory
    from metricwrap.reward.refit import SampledRows

    buf = TrajectoryBuffer(capacity=4)
    for length in (5, 40):
        f = {"obs": np.arange(length, dtype=np.float32)[:, None],
             "action": np.zeros((length, 1), np.float32), "reward": np.zeros(length)}  # fmt: skip
        buf.add(Trajectory(f, np.zeros(1, np.float32), nu=np.zeros(1)))
    sampled = SampledRows(buf, 8, np.random.default_rng(0))
    short = sampled.gather(np.array([[0]]), 0.9)  # 5 ≤ 8 rows: every step, weight 1
    assert short.obs[:, 0].tolist() == [0, 1, 2, 3, 4]
    np.testing.assert_allclose(short.discount.numpy(), 0.9 ** np.arange(5), rtol=1e-6)
    # 40 steps in 8 blocks of 5: R̂ = Σ_j 5 · 0.9^t_j · t_j, whose mean is Σ_t 0.9^t · t
    estimates = []
    for _ in range(4000):
        batch = sampled.gather(np.array([[1]]), 0.9)
        assert len(batch.obs) == 8 and (batch.obs[:, 0].numpy() // 5).tolist() == list(range(8))
        estimates.append(float((batch.discount * batch.obs[:, 0]).sum()))
    exact = float(np.sum(0.9 ** np.arange(40) * np.arange(40)))
    assert np.mean(estimates) == pytest.approx(exact, rel=0.01)


def test_a_budgeted_refit_under_rrd_reads_every_step_of_each_trajectory(monkeypatch):
    """RRD decomposes each ν over subsequences of the whole trajectory: a budgeted fit reads
    all T rows of each trajectory it draws (it stopped on 16 sampled rows of T = 40)."""
    from metricwrap.reward import refit

    read = []
    gather = refit.SampledRows.gather

    def recorded(self, sets, gamma):
        batch = gather(self, sets, gamma)
        read.append((len(batch.obs), sum(len(self.obs[i]) for i in np.unique(sets))))
        return batch

    monkeypatch.setattr(refit.SampledRows, "gather", recorded)
    components = {"total": "sum(reward)", "tagged": "sum(obs[0])"}
    env = wrap(gym.make("Pendulum-v1", max_episode_steps=40),
               spec(**{"reward.fit_loss": "rrd", "metric.components": components}),
               refit_every=2, refit_budget=400.0)  # fmt: skip
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(8 * 40):  # 8 episodes of 40 steps
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    assert env.online.refits >= 1 and read
    assert all(rows == whole for rows, whole in read) and read[0][0] >= 80
