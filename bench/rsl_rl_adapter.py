"""The rsl-rl backend's adapter against a minimal rsl-rl adapter, per env step.

Run from the repository root:

    .venv/bin/python bench/rsl_rl_adapter.py [--repeats 3] [--iterations 3]

Writes ``bench/results/rsl_rl_adapter.md``. Three ways to run the same rsl-rl PPO iterations
(rollout + update, rsl-rl settings of specs/hopper_rsl_rl.yaml, 2048 samples per iteration) on
Hopper-v5, at ``num_envs`` 1 and 16:

- ``minimal``: a plain rsl-rl ``VecEnv`` over a Gymnasium ``SyncVectorEnv`` (SAME_STEP
  autoreset), written here with no metricwrap in the loop, the env's own reward;
- ``ppo``: ``RslRlAgent.learn`` on metricwrap's ``EnvRunner`` with the env's reward (every step
  counted, episodes recorded, observations checked) — the ``ppo`` method's path;
- ``lr4gpm``: the same with a learned reward (D' = 1, the spec's reward net) scalarised by the
  chain rule per vector step, and Ĵ from the rollout's finished episodes — LR4GPM's inner loop.

Each repeat runs the three back to back (interleaved), so the paired ratios compare like with
like on a shared machine; the table gives medians.
"""

from __future__ import annotations

import argparse
import datetime
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402 (after the sys.path insert)
import numpy as np  # noqa: E402
import torch  # noqa: E402

from bench.provenance import git_commit, machine  # noqa: E402
from metricwrap.data.runner import EnvRunner, StepCounter  # noqa: E402
from metricwrap.envs import make_vector_env  # noqa: E402
from metricwrap.loader import load_spec, resolve  # noqa: E402
from metricwrap.reward.loop import RewardLoop  # noqa: E402
from metricwrap.reward.source import EnvReward  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "rsl_rl_adapter.md"
SAMPLES = 2048  # per iteration: num_envs × num_steps_per_env


def minimal_vec_env(env_id: str, n: int):
    """rsl-rl's VecEnv over a Gymnasium vector env, nothing else."""
    from rsl_rl.env import VecEnv
    from tensordict import TensorDict

    class Minimal(VecEnv):
        def __init__(self) -> None:
            self.envs = gym.vector.SyncVectorEnv(
                [lambda: gym.make(env_id)] * n, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
            )
            self.num_envs, self.device, self.cfg = n, "cpu", {}
            self.num_actions = self.envs.single_action_space.shape[0]
            self.max_episode_length = 1000
            self.episode_length_buf = torch.zeros(n, dtype=torch.long)
            self.low = self.envs.single_action_space.low
            self.high = self.envs.single_action_space.high
            obs, _ = self.envs.reset(seed=0)
            self.obs = torch.as_tensor(obs, dtype=torch.float32)

        def get_observations(self):
            return TensorDict({"policy": self.obs}, batch_size=[n])

        def step(self, actions):
            a = np.clip(actions.numpy(), self.low, self.high)
            obs, r, term, trunc, _ = self.envs.step(a)
            self.obs = torch.as_tensor(obs, dtype=torch.float32)
            dones = torch.as_tensor(term | trunc)
            self.episode_length_buf += 1
            self.episode_length_buf[dones] = 0
            extras = {"time_outs": torch.as_tensor(trunc)}
            return self.get_observations(), torch.as_tensor(r, dtype=torch.float32), dones, extras

    return Minimal()


def minimal_iterations(agent, env, iterations: int) -> float:
    """The same loop body as RslRlAgent._iteration, on the minimal env; seconds per env step."""
    import contextlib
    import io

    from rsl_rl.runners import OnPolicyRunner

    with contextlib.redirect_stdout(io.StringIO()):
        runner = OnPolicyRunner(env, agent._train_cfg(), log_dir=None, device="cpu")
    alg, steps = runner.alg, agent.config.num_steps_per_env
    obs = env.get_observations()
    t0 = time.perf_counter()
    for _ in range(iterations):
        alg.train_mode()
        with torch.inference_mode():
            for _ in range(steps):
                actions = alg.act(obs)
                obs, rewards, dones, extras = env.step(actions)
                alg.process_env_step(obs, rewards, dones, extras)
            alg.compute_returns(obs)
        alg.update()
    return (time.perf_counter() - t0) / (iterations * steps * env.num_envs)


def ours(spec, n: int, iterations: int, learned: bool) -> float:
    plan = resolve(spec)
    # the info fields the metric reads, as the trainer records them (none for standard_rl)
    runner = EnvRunner(make_vector_env(spec.env, num_envs=n), StepCounter(), plan.metric.info_keys)
    runner.reset(0)
    training = plan.training
    agent = training.backend.create(
        runner.single_observation_space, runner.single_action_space, 1, training.agent_config, 0
    )
    reward, rho_hat = EnvReward(), (lambda v: v[..., 0])
    if learned:
        loop = RewardLoop(plan.reward, runner.single_observation_space, runner.single_action_space)
        reward = loop.reward
    t0 = time.perf_counter()
    for _ in range(iterations):
        agent.learn(runner, reward, rho_hat)
    dt = time.perf_counter() - t0
    runner.envs.close()
    return dt / runner.counter["train"]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--iterations", type=int, default=3)
    args = p.parse_args()
    torch.set_num_threads(1)
    started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# rsl-rl backend adapter vs a minimal rsl-rl adapter (Hopper-v5)",
        "",
        f"- command: `.venv/bin/python bench/rsl_rl_adapter.py --repeats {args.repeats} "
        f"--iterations {args.iterations}`",
        f"- commit: {git_commit('agents', 'metricwrap/data', 'metricwrap/reward')}",
        f"- date: {started}",
        f"- machine: {machine()}",
        f"- {SAMPLES} samples per iteration, {args.iterations} iterations per measurement, "
        f"{args.repeats} interleaved repeats; torch threads 1",
        "",
        "| num_envs | minimal µs/step | ppo µs/step | lr4gpm µs/step | minimal / ppo "
        "(speed ratio, target ≥ 0.9) | lr4gpm / ppo (time ratio, target ≤ 1.3) |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for n in (1, 16):
        spec = load_spec(
            ROOT / "specs/hopper_rsl_rl.yaml",
            {"env.num_envs": n, "agent.params.num_steps_per_env": SAMPLES // n},
        )
        agent = resolve(spec).backend.create(
            gym.spaces.Box(-1, 1, (11,)), gym.spaces.Box(-1, 1, (3,)), 1, resolve(spec).agent_config
        )
        mins, ppos, lrs = [], [], []
        for _ in range(args.repeats):
            mins.append(minimal_iterations(agent, minimal_vec_env("Hopper-v5", n), args.iterations))
            ppos.append(ours(spec, n, args.iterations, learned=False))
            lrs.append(ours(spec, n, args.iterations, learned=True))
        speed = statistics.median(m / p for m, p in zip(mins, ppos))
        slow = statistics.median(lr / p for lr, p in zip(lrs, ppos))
        lines.append(
            f"| {n} | {statistics.median(mins) * 1e6:.0f} | {statistics.median(ppos) * 1e6:.0f} "
            f"| {statistics.median(lrs) * 1e6:.0f} | {speed:.3f} | {slow:.3f} |"
        )
        print(lines[-1], flush=True)
    lines += [
        "",
        "minimal / ppo is the speed of metricwrap's adapter relative to the minimal one (time",
        "of the minimal per step over ours). lr4gpm / ppo is the inner loop's time per env step",
        "with the learned reward over the env's reward: the reward per vector step in numpy on",
        "weights copied once per fit, and Ĵ from the rollout's finished episodes in one batched",
        "pass at its end. The outer loop's own costs (reward fit, candidates) are in",
        "bench/results/rsl_rl_vs_ppo.md.",
    ]
    RESULTS.write_text("\n".join(lines) + "\n")
    print(f"wrote {RESULTS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
