"""``train.method: lr4gpm`` — LR4GPM's outer loop (Algorithm 1); ``single_reward`` is the same
loop with one learned reward component (D′ = 1).

One outer iteration:

1. reward learning on 𝔅 (optimistic sampling, diversity, target soft update) — the
   :class:`~metricwrap.reward.loop.RewardLoop` shared with the wrappers;
2. ``outer.inner_iterations`` policy iterations on rewards from the target-smoothed reward
   net, computed for a whole rollout in one batched pass;
3. the optimistic policy update: m candidates from the current policy, each updated on its own
   data (a fresh rollout, or a random half-window of the last rollout) and evaluated on the
   **true** metric with n_η fresh trajectories; the best is kept;
4. n_E trajectories of the kept policy go to 𝔅 (the winner's evaluation episodes count
   towards them, so no step is spent twice), with the inner loop's finished episodes when
   ``outer.rollout_trajectories``.

Under ``reward.decompose: auto`` the ν components with a known per-step reward get it exactly
and r_ψ learns the rest (:mod:`metricwrap.reward.exact`); when every component decomposes there
is nothing to learn: no random fill, no fit, no n_E top-up of 𝔅, and ρ̂ = ρ.

It starts with 𝔅 filled by a uniformly random policy. The last iteration shrinks to fit
``train.total_steps`` (:mod:`metricwrap.budget`): a policy iteration starts only while steps
remain, and the optimistic update runs only if its estimated cost fits in what remains.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from ..evaluation import RandomPolicy, collect_episodes, collect_steps, evaluate
from ..reward.loop import RewardLoop
from ..seeding import RANDOM, REPLAY, REWARD_NET, SELECT, derive_seed
from .base import MethodBase, MethodError, checked

if TYPE_CHECKING:
    from ..train.loop import Trainer


def _learns(spec: Any) -> bool:
    """Is anything left for r_ψ to learn (``reward.decompose``, :mod:`..reward.exact`)?"""
    from ..plan import Plan

    exact = Plan.of(spec).exact
    return exact is None or exact.learns


class LR4GPM(MethodBase):
    name = "lr4gpm"
    two_timescale = True  # the reward learns while the policy does: warn on lr order

    @classmethod
    def reward_dim(cls, spec: Any, metric: Any) -> int:
        return spec.reward.dim or metric.dim

    @classmethod
    def check(cls, spec: Any, backend: Any) -> None:
        if spec.outer.candidate_data == "rollout" and not backend.rollouts:
            raise MethodError(
                ["outer", "candidate_data"],
                f"outer.candidate_data: 'rollout' needs a backend that keeps its rollouts "
                f"(the built-in ppo); agent.backend {backend.name!r} does not — use 'fresh'",
            )

    @classmethod
    def budget(cls, spec: Any, rollout: int, episode_length: float) -> tuple[int, dict]:
        o = spec.outer
        if not _learns(spec):  # every ν component exact: no fill, 𝔅 top-up or fit
            select = o.candidates * spec.metric.set_size * episode_length
            return 0, {"train": o.inner_iterations * rollout,
                       "candidate": o.candidates * rollout if o.candidate_data == "fresh" else 0,
                       "select": round(select)}  # fmt: skip
        if o.initial_steps is not None:
            fill = o.initial_steps
        else:
            fill = round((o.initial_trajectories or o.replay_capacity) * episode_length)
        fresh = o.candidate_data == "fresh"
        if o.candidates:
            episodes = o.candidates * spec.metric.set_size
            episodes += max(0, o.new_trajectories - spec.metric.set_size)
        else:
            episodes = o.new_trajectories
        return fill, {
            "train": o.inner_iterations * rollout,
            "candidate": o.candidates * rollout if fresh else 0,
            "select": round(episodes * episode_length),
        }

    def __init__(self, trainer: Trainer):
        super().__init__(trainer)
        runner, seed = trainer.runner, trainer.seed
        self.loop = RewardLoop(
            trainer.plan,
            runner.single_observation_space,
            runner.single_action_space,
            learner_seed=derive_seed(seed, REWARD_NET),
            rng_seed=derive_seed(seed, REPLAY),
            exact=trainer.plan.exact,  # reward.decompose: auto (metricwrap.reward.exact)
        )
        self.last_rollout: Any = None  # the inner loop's last rollout (candidate_data: rollout)
        self.last_rollout_steps = 0  # its env steps (a fresh candidate's rollout costs as much)
        # episodes of the candidates not kept and of their rollouts (outer.candidate_episodes)
        self._candidates_episodes: list = []

    def start(self) -> None:
        """Fill 𝔅 with trajectories of a uniformly random policy (Algorithm 1's start)."""
        if not self.loop.learns:
            return  # every ν component has its exact reward: nothing to fit, no fill
        t, o = self.trainer, self.trainer.spec.outer
        seed, policy = derive_seed(t.seed, 0, RANDOM), RandomPolicy(t.eval_runner)
        if o.initial_steps is not None:
            fill = collect_steps(policy, t.eval_runner, o.initial_steps, "random", seed)
        else:
            count = o.initial_trajectories or o.replay_capacity
            fill = collect_episodes(policy, t.eval_runner, count, "random", seed)
        self.loop.add(fill)

    def episode_length(self) -> float | None:
        lengths = self.loop.buffer.lengths
        return float(lengths.mean()) if len(lengths) else None

    def iterate(self) -> dict[str, float]:
        t, o = self.trainer, self.trainer.spec.outer
        t0 = time.perf_counter()
        fit = self.loop.fit()
        timing = {"time/reward_fit": time.perf_counter() - t0}
        rho_hat = self.loop.rho_hat_fn()
        stats: dict[str, float] = {}
        finished: list = []
        train_before = t.counter["train"]
        for _ in range(o.inner_iterations):
            if t.steps_left <= 0:
                break  # the last iteration shrinks to fit train.total_steps
            learned = t.agent.learn(t.runner, self.loop.reward, rho_hat)
            stats.update(checked(learned.stats, "policy update"))
            finished += learned.episodes
            self.last_rollout = learned.rollout
            self.last_rollout_steps = t.counter["train"] - train_before
            train_before = t.counter["train"]
        t0 = time.perf_counter()
        if self._selection_cost() <= t.steps_left:
            new, cand_stats = self._optimistic_update(rho_hat)
        else:  # it would overshoot train.total_steps: keep the policy as it is
            new, cand_stats = [], {"candidates/skipped": 1.0}
        timing["time/candidates"] = time.perf_counter() - t0
        new = (finished if o.rollout_trajectories else []) + new
        if o.candidate_episodes:
            new += self._candidates_episodes
        self._candidates_episodes = []
        cand_stats["buffer/added"] = float(len(new))
        self.loop.add(new)
        return {**fit.as_dict(), **stats, **cand_stats, **timing}

    def _selection_cost(self) -> int:
        """The optimistic update's estimated env steps: fresh candidate rollouts, plus the
        evaluation episodes at the longest episode length 𝔅 holds (a conservative L)."""
        t = self.trainer
        rollout = self.last_rollout_steps
        lengths = self.loop.buffer.lengths
        longest = float(lengths.max()) if len(lengths) else 0.0
        _, phases = self.budget(t.spec, rollout, longest)
        return phases["candidate"] + phases["select"]

    def _candidate_update(self, cand: Any, rho_hat: Any) -> dict[str, float]:
        """One candidate update: on a fresh rollout (Algorithm 1) or on a random half-window
        of the last training rollout (no extra env steps). Returns its timings."""
        t = self.trainer
        if t.spec.outer.candidate_data == "fresh":
            learned = cand.learn(t.runner, self.loop.reward, rho_hat, "candidate")
            stats = checked(learned.stats, "candidate update")
            self._candidates_episodes += learned.episodes
            return {
                f"time/candidate_{k.split('/', 1)[1]}": v
                for k, v in stats.items()
                if k.startswith("time/")
            }
        last = self.last_rollout
        half = max(1, last.num_steps // 2)
        start = int(self.loop.rng.integers(0, last.num_steps - half + 1))
        part = last.window(start, half)
        t0 = time.perf_counter()
        checked(cand.update(part, self.loop.reward.rollout(part), rho_hat), "candidate update")
        return {"time/candidate_ppo_update": time.perf_counter() - t0}

    def _optimistic_update(self, rho_hat: Any) -> tuple[list, dict]:
        t, o = self.trainer, self.trainer.spec.outer
        if o.candidates == 0:
            if not self.loop.learns:
                return [], {}  # 𝔅's n_E episodes would feed a fit there is not
            seed = derive_seed(t.seed, t.iteration, SELECT)
            return collect_episodes(t.agent, t.eval_runner, o.new_trajectories, "select", seed), {}
        best, best_eval, scores = None, None, []
        timing: dict[str, float] = {}
        for k in range(o.candidates):
            cand = t.agent.clone(seed=derive_seed(t.seed, t.iteration, SELECT, 100 + k))
            # the candidates' training episodes are not the kept policy's: not stored
            for key, dt in self._candidate_update(cand, rho_hat).items():
                timing[key] = timing.get(key, 0.0) + dt
            t0 = time.perf_counter()
            seed = derive_seed(t.seed, t.iteration, SELECT, k)
            ev = evaluate(cand, t.eval_runner, t.metric, 1, "select", seed)
            timing["time/candidate_evaluation"] = (
                timing.get("time/candidate_evaluation", 0.0) + time.perf_counter() - t0
            )
            scores.append(ev.score)
            if best_eval is None or ev.score > best_eval.score:
                if best_eval is not None:
                    self._candidates_episodes += best_eval.trajectories  # the one it beats
                best, best_eval = cand, ev
            else:
                self._candidates_episodes += ev.trajectories
        t.agent = best
        new = list(best_eval.trajectories)
        more = o.new_trajectories - len(new)
        if more > 0 and self.loop.learns:
            seed = derive_seed(t.seed, t.iteration, SELECT, 10_000)
            new += collect_episodes(t.agent, t.eval_runner, more, "select", seed)
        return new[: o.new_trajectories], {
            "candidates/best": max(scores),
            "candidates/mean": float(np.mean(scores)),
            **timing,
        }

    def state_dict(self) -> dict[str, Any]:
        return self.loop.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.loop.load_state_dict(state)


class SingleReward(LR4GPM):
    """LR4GPM with one learned reward component (D′ = 1), ρ̂ learned over it."""

    name = "single_reward"
    two_timescale = False  # as the paper states the condition: for LR4GPM itself

    @classmethod
    def reward_dim(cls, spec: Any, metric: Any) -> int:
        return 1
