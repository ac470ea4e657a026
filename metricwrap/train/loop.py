"""The trainer: LR4GPM's outer loop (Algorithm 1) and the baselines, through one function.

``train(spec, seed, run_dir)`` is a plain function of (spec, seed, run directory) so that a sweep
engine can call it. One outer iteration of ``lr4gpm`` (and ``single_reward``, D' = 1):

1. reward learning on 𝔅 (optimistic sampling, diversity, target soft update);
2. ``outer.inner_iterations`` PPO iterations on rewards from the target-smoothed reward net,
   computed for a whole rollout in one batched pass;
3. the optimistic policy update: m candidates from the current policy, each updated on its own
   data and evaluated on the **true** metric with n_η fresh trajectories; the best is kept;
4. n_E trajectories of the kept policy go to 𝔅 (the winner's evaluation episodes count
   towards them, so no step is spent twice).

``ppo`` trains on the env's own (or an engineered) reward; ``reinforce`` follows the exact
gradient of ρ(E[ν]) with whole-episode weights ∇ρ(ν̄)·(ν(η) − ν̄).

Every sub-env is reset with a seed derived from (seed, iteration) at the start of every outer
iteration, so a run resumed from a checkpoint continues exactly as the uninterrupted run would.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from ..agents import registry
from ..envs import make_vector_env
from ..errors import RunError
from ..expr import StepExpr
from ..metrics import Metric
from ..replay import TrajectoryBuffer
from ..reward import RewardLearner
from ..runner import EnvRunner, StepCounter
from ..spec import PolynomialAggregator, Spec
from .evaluate import RandomPolicy, attach_nu, collect_episodes, evaluate


def derive_seed(seed: int, *keys: int) -> int:
    """A 31-bit seed derived from ``seed`` and integer keys (iteration, purpose, ...)."""
    return int(np.random.SeedSequence([seed, *keys]).generate_state(1)[0] & 0x7FFFFFFF)


_RESET, _EVAL, _SELECT, _RANDOM = 1, 2, 3, 4


class Trainer:
    """Holds every piece of training state; :meth:`state_dict` is the whole checkpoint."""

    def __init__(self, spec: Spec, seed: int):
        self.spec, self.seed = spec, seed
        self.method = spec.train.method
        self.metric = Metric(spec.metric)
        self.counter = StepCounter()
        keys = self.metric.info_keys
        engineered = None
        if self.method == "ppo" and spec.train.engineered_reward:
            engineered = StepExpr(spec.train.engineered_reward, self.metric.params)
        self.runner = EnvRunner(make_vector_env(spec.env), self.counter, keys, engineered)
        self.eval_runner = EnvRunner(make_vector_env(spec.env), self.counter, keys)
        obs_space, act_space = self.runner.single_observation_space, self.runner.single_action_space
        if len(obs_space.shape) != 1:
            raise RunError(
                f"env.id: observations of shape {obs_space.shape} are not supported "
                "(flatten them with gymnasium.wrappers.FlattenObservation)"
            )
        self.obs_dim = obs_space.shape[0]
        self.discrete = not act_space.shape
        self.act_dim = int(act_space.n) if self.discrete else act_space.shape[0]
        backend = registry.get(spec.agent.backend)
        self.reward_dim = self._reward_dim()
        self.agent = backend.create(
            obs_space, act_space, self.reward_dim, spec.agent.params, derive_seed(seed, 0)
        )
        self.gamma = float(getattr(self.agent.config, "gamma", 0.99))
        self.reward: RewardLearner | None = None
        if self.method in ("lr4gpm", "single_reward"):
            reward_spec = spec.reward
            if self.reward_dim != self.metric.dim and reward_spec.aggregator.family == "known_form":
                # one scalar reward cannot feed the declared ρ of D > 1 components: learn ρ̂
                reward_spec = reward_spec.model_copy(update={"aggregator": PolynomialAggregator()})
            self.reward = RewardLearner(
                self.obs_dim,
                self.act_dim,
                self.metric,
                reward_spec,
                self.gamma,
                dim=self.reward_dim,
                seed=derive_seed(seed, 5),
            )
        self.buffer = TrajectoryBuffer(spec.outer.replay_capacity)
        self.rng = np.random.default_rng(derive_seed(seed, 6))
        self.iteration = 0
        self.next_eval = 0
        self.wall = 0.0
        self.last_eval: dict[str, float] = {}

    def _reward_dim(self) -> int:
        if self.method in ("ppo", "reinforce", "single_reward"):
            return 1
        return self.spec.reward.dim or self.metric.dim

    # ---- one outer iteration -----------------------------------------------------------

    def iterate(self) -> dict[str, float]:
        """One outer iteration; returns the row for metrics.csv (without the evaluation)."""
        self.iteration += 1
        self.runner.reset(derive_seed(self.seed, self.iteration, _RESET))
        if self.method == "ppo":
            return self._ppo_iteration()
        if self.method == "reinforce":
            return self._reinforce_iteration()
        return self._lr4gpm_iteration()

    def _ppo_iteration(self) -> dict[str, float]:
        stats = self.agent.learn(self.runner, None, _identity)
        self.runner.pop_finished()
        return _checked(stats, "PPO update")

    def _reinforce_iteration(self) -> dict[str, float]:
        start = self.runner.recorder.steps
        rollout = self.agent.collect(self.runner, phase="train")
        trajs = attach_nu(self.metric, self.runner.pop_finished())
        if len(trajs) < 2:
            return {"reinforce/episodes": float(len(trajs))}
        nus = np.stack([t.nu for t in trajs])
        nu_bar = torch.tensor(nus.mean(0), requires_grad=True)
        self.metric.rho_torch(nu_bar).backward()
        # ∇_θ ρ(E[ν]) = ∇ρ(J) · E[ν(η) ∇_θ log π(η)];  baseline ν̄ lowers the variance
        w_episode = (torch.as_tensor(nus) - nu_bar.detach()) @ nu_bar.grad
        w_episode = w_episode / (w_episode.std() + 1e-8)
        weights = torch.zeros(rollout.num_steps, rollout.num_envs)
        for t, w in zip(trajs, w_episode.tolist()):
            end = t.end_step - start
            weights[end - t.length + 1 : end + 1, t.env] = w
        flat = rollout.num_steps * rollout.num_envs
        stats = self.agent.policy_gradient_update(
            rollout.obs.reshape(flat, -1),
            rollout.actions.reshape(flat, *rollout.actions.shape[2:]),
            weights.reshape(flat),
        )
        stats["reinforce/episodes"] = float(len(trajs))
        return _checked(stats, "REINFORCE update")

    def _lr4gpm_iteration(self) -> dict[str, float]:
        assert self.reward is not None
        o = self.spec.outer
        t0 = time.perf_counter()
        fit = self.reward.fit(self.buffer, self.rng, o.batch_sets, o.extra_sets)
        timing = {"time/reward_fit": time.perf_counter() - t0}
        rho_hat = self.reward.rho_hat_fn()
        stats: dict[str, float] = {}
        for _ in range(o.inner_iterations):
            stats.update(
                _checked(
                    self.agent.learn(self.runner, self.reward.rewards, rho_hat), "policy update"
                )
            )
        finished = self.runner.pop_finished()
        from_rollouts = finished if o.rollout_trajectories else []
        t0 = time.perf_counter()
        new, cand_stats = self._optimistic_update(rho_hat)
        timing["time/candidates"] = time.perf_counter() - t0
        new = attach_nu(self.metric, from_rollouts) + new
        cand_stats["buffer/added"] = float(len(new))
        self._store(new)
        return {**fit.as_dict(), **stats, **cand_stats, **timing}

    def _candidate_update(self, cand: Any, rho_hat: Callable) -> dict[str, float]:
        """One candidate update: on a fresh rollout (Algorithm 1) or on a random half-window
        of the last training rollout (no extra env steps). Returns its timings."""
        if self.spec.outer.candidate_data == "fresh":
            stats = _checked(
                cand.learn(self.runner, self.reward.rewards, rho_hat, "candidate"),
                "candidate update",
            )
            return {
                f"time/candidate_{k.split('/', 1)[1]}": v
                for k, v in stats.items()
                if k.startswith("time/")
            }
        last = getattr(self.agent, "last_rollout", None)
        if last is None:
            raise RunError(
                f"outer.candidate_data: 'rollout' needs a backend that keeps its last "
                f"rollout (the built-in ppo); {self.spec.agent.backend} does not"
            )
        half = max(1, last.num_steps // 2)
        start = int(self.rng.integers(0, last.num_steps - half + 1))
        part = last.window(start, half)
        t0 = time.perf_counter()
        _checked(
            cand.update(part, self.reward.rewards(part.obs, part.env_actions), rho_hat),
            "candidate update",
        )
        return {"time/candidate_ppo_update": time.perf_counter() - t0}

    def _optimistic_update(self, rho_hat: Callable) -> tuple[list, dict]:
        o = self.spec.outer
        if o.candidates == 0:
            seed = derive_seed(self.seed, self.iteration, _SELECT)
            return attach_nu(
                self.metric,
                collect_episodes(self.agent, self.eval_runner, o.new_trajectories, "select", seed),
            ), {}
        best, best_eval, scores = None, None, []
        timing: dict[str, float] = {}
        for k in range(o.candidates):
            cand = self.agent.clone(seed=derive_seed(self.seed, self.iteration, _SELECT, 100 + k))
            for key, dt in self._candidate_update(cand, rho_hat).items():
                timing[key] = timing.get(key, 0.0) + dt
            self.runner.pop_finished()  # candidates' training episodes are not the kept policy's
            t0 = time.perf_counter()
            ev = evaluate(
                cand,
                self.eval_runner,
                self.metric,
                1,
                "select",
                derive_seed(self.seed, self.iteration, _SELECT, k),
            )
            timing["time/candidate_evaluation"] = (
                timing.get("time/candidate_evaluation", 0.0) + time.perf_counter() - t0
            )
            scores.append(ev.score)
            if best_eval is None or ev.score > best_eval.score:
                best, best_eval = cand, ev
        self.agent = best
        new = list(best_eval.trajectories)
        more = o.new_trajectories - len(new)
        if more > 0:
            new += attach_nu(
                self.metric,
                collect_episodes(
                    self.agent,
                    self.eval_runner,
                    more,
                    "select",
                    derive_seed(self.seed, self.iteration, _SELECT, 10_000),
                ),
            )
        return new[: o.new_trajectories], {
            "candidates/best": max(scores),
            "candidates/mean": float(np.mean(scores)),
            **timing,
        }

    # ---- the start, evaluation, state ----------------------------------------------------

    def fill_buffer(self) -> None:
        """Fill 𝔅 with trajectories of a uniformly random policy (Algorithm 1's start)."""
        if self.reward is None:
            return
        count = self.spec.outer.initial_trajectories or self.spec.outer.replay_capacity
        trajs = attach_nu(
            self.metric,
            collect_episodes(
                RandomPolicy(self.eval_runner),
                self.eval_runner,
                count,
                "random",
                derive_seed(self.seed, 0, _RANDOM),
            ),
        )
        self._store(trajs)

    def _store(self, trajs: list) -> None:
        """Add trajectories to 𝔅 and fold them into the reward net's input statistics; a
        Discrete action is stored one-hot, as the reward net sees it in rollouts."""
        for t in trajs:
            if self.discrete and t.action.ndim == 1:
                t.fields["action"] = np.eye(self.act_dim, dtype=np.float32)[t.action.astype(int)]
            self.buffer.add(t)
        self.reward.observe(
            torch.cat([torch.as_tensor(t.obs) for t in trajs]),
            torch.cat([torch.as_tensor(t.action).reshape(t.length, -1) for t in trajs]),
        )

    def evaluate(self) -> dict[str, float]:
        ev = evaluate(
            self.agent,
            self.eval_runner,
            self.metric,
            self.spec.train.eval_sets,
            "eval",
            derive_seed(self.seed, self.iteration, _EVAL),
        )
        row = {"metric": ev.score, "metric_se": ev.stderr}
        row.update({f"nu/{n}": float(v) for n, v in zip(self.metric.names, ev.nu_mean)})
        self.last_eval = row
        return row

    def state_dict(self) -> dict:
        state = {
            "iteration": self.iteration,
            "next_eval": self.next_eval,
            "wall": self.wall,
            "counter": dict(self.counter),
            "rng": self.rng.bit_generator.state,
            "agent": self.agent.state_dict(),
            "buffer": self.buffer.state_dict(),
            "last_eval": self.last_eval,
            "method": self.method,
            "seed": self.seed,
        }
        if self.reward is not None:
            state["reward"] = self.reward.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        self.iteration, self.next_eval = state["iteration"], state["next_eval"]
        self.wall = state["wall"]
        self.counter.clear()
        self.counter.update(state["counter"])
        self.rng.bit_generator.state = state["rng"]
        self.agent.load_state_dict(state["agent"])
        self.buffer.load_state_dict(state["buffer"])
        self.last_eval = dict(state["last_eval"])
        if self.reward is not None:
            self.reward.load_state_dict(state["reward"])

    def close(self) -> None:
        self.runner.envs.close()
        self.eval_runner.envs.close()


def _identity(v: torch.Tensor) -> torch.Tensor:
    return v[..., 0]


def _checked(stats: dict[str, float], what: str) -> dict[str, float]:
    bad = {k: v for k, v in stats.items() if isinstance(v, float) and not math.isfinite(v)}
    if bad:
        raise RunError(f"the {what} diverged ({', '.join(f'{k}={v}' for k, v in bad.items())})")
    return stats
