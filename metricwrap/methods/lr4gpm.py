"""``train.method: lr4gpm`` — LR4GPM's outer loop (Algorithm 1); ``single_reward`` is the same
loop with one learned reward component (D′ = 1).

One outer iteration:

1. reward learning on 𝔅 (optimistic sampling, diversity, target soft update) — the
   :class:`~metricwrap.reward.loop.RewardLoop` shared with the wrappers;
2. ``outer.inner_iterations`` policy iterations on rewards from the target-smoothed reward
   net, computed for a whole rollout in one batched pass;
3. the optimistic policy update: m candidates from the current policy, each updated on its own
   data (a random half-window of the last rollout, or a fresh rollout as in Algorithm 1) and
   evaluated on the **true** metric; the best is kept. With ``outer.selection_budget`` (the
   default) they race by successive halving (:mod:`.selection`) within a running allowance of
   that share of the steps; without, each plays n_η fresh trajectories, as in the paper;
4. every episode the iteration ran enters 𝔅 with its ν: the kept policy's selection episodes
   (topped up to n_E in the paper's mode), the inner loop's (``outer.rollout_trajectories``)
   and the other candidates' (``outer.candidate_episodes``) — the reward fit is regression on
   (trajectory, ν) pairs, whatever policy played them.

With ``outer.selection_reuse`` the kept policy's selection episodes, collected as rollouts
with their log-probabilities and values, open its next training batch: those steps train it as
well as choose it.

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

from ..agents.rollout import Rollout
from ..evaluation import RandomPolicy, attach_nu, collect_episodes, collect_steps
from ..reward.loop import RewardLoop
from ..seeding import RANDOM, REPLAY, REWARD_NET, SELECT, derive_seed
from ..spec import FILL_SHARE_DEFAULT
from .base import MethodBase, MethodError, checked
from .selection import Entrant, plan_race, survivors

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
        """Refuse what the backend cannot do where the spec asks for it; where the spec left a
        field at its default, take the backend's way instead (a backend that does not keep
        rollouts gets fresh candidate rollouts and collects its selection episodes anew)."""
        o = spec.outer
        if not backend.rollouts:
            for name, fallback in (("candidate_data", "fresh"), ("selection_reuse", False)):
                if name not in o.model_fields_set:
                    setattr(o, name, fallback)
        if o.candidate_data == "rollout" and not backend.rollouts:
            raise MethodError(
                ["outer", "candidate_data"],
                f"outer.candidate_data: 'rollout' needs a backend that keeps its rollouts "
                f"(the built-in ppo); agent.backend {backend.name!r} does not — use 'fresh'",
            )
        if o.selection_reuse and not backend.rollouts:
            raise MethodError(
                ["outer", "selection_reuse"],
                f"outer.selection_reuse: true needs a backend that keeps its rollouts (the "
                f"built-in ppo); agent.backend {backend.name!r} does not — set it false",
            )

    @classmethod
    def budget(cls, spec: Any, rollout: int, episode_length: float) -> tuple[int, dict]:
        o = spec.outer
        learns = _learns(spec)  # with every ν component exact: no fill, 𝔅 top-up or fit
        if not learns:
            fill = 0
        elif o.initial_steps is not None:
            fill = o.initial_steps
        elif o.initial_trajectories is not None:
            fill = round(o.initial_trajectories * episode_length)
        else:
            most = FILL_SHARE_DEFAULT * spec.train.total_steps
            fill = round(min(o.replay_capacity * episode_length, most))
        fresh = o.candidate_data == "fresh"
        train = o.inner_iterations * rollout
        candidate = o.candidates * rollout if fresh else 0
        if o.selection_budget is not None:  # the allowance: a share of train + select
            select = round(o.selection_budget / (1 - o.selection_budget) * (train + candidate))
        elif o.candidates:
            episodes = o.candidates * spec.metric.set_size
            if learns:
                episodes += max(0, o.new_trajectories - spec.metric.set_size)
            select = round(episodes * episode_length)
        else:
            select = round(o.new_trajectories * episode_length) if learns else 0
        return fill, {"train": train, "candidate": candidate, "select": select}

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
        self.last_length: float | None = None  # mean length of the policy's latest episodes
        # episodes of the candidates not kept and of their rollouts (outer.candidate_episodes)
        self._candidates_episodes: list = []
        self.reuse: Any = None  # the kept policy's selection rollout, its next batch's start
        self.reused_steps = 0  # env steps that served selection and training both

    def start(self) -> None:
        """Fill 𝔅 with trajectories of a uniformly random policy (Algorithm 1's start)."""
        if not self.loop.learns:
            return  # every ν component has its exact reward: nothing to fit, no fill
        t, o = self.trainer, self.trainer.spec.outer
        seed, policy = derive_seed(t.seed, 0, RANDOM), RandomPolicy(t.eval_runner)
        if o.initial_steps is not None:
            fill = collect_steps(policy, t.eval_runner, o.initial_steps, "random", seed)
        elif o.initial_trajectories is not None:
            fill = collect_episodes(policy, t.eval_runner, o.initial_trajectories, "random", seed)
        else:  # until 𝔅 is full or the fill holds its share of the budget
            most = max(1, round(FILL_SHARE_DEFAULT * t.spec.train.total_steps))
            fill = collect_steps(policy, t.eval_runner, most, "random", seed, o.replay_capacity)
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
            if self.reuse is not None:
                learned = t.agent.learn(t.runner, self.loop.reward, rho_hat, reuse=self.reuse)
                self.reused_steps += self.reuse.num_steps * self.reuse.num_envs
                self.reuse = None
            else:
                learned = t.agent.learn(t.runner, self.loop.reward, rho_hat)
            stats.update(checked(learned.stats, "policy update"))
            finished += learned.episodes
            self.last_rollout = learned.rollout
            # what a fresh candidate rollout costs: the batch, reused steps included
            fresh = t.counter["train"] - train_before
            ro = learned.rollout
            self.last_rollout_steps = fresh if ro is None else ro.num_steps * ro.num_envs
            train_before = t.counter["train"]
        self._note_length(finished)
        t0 = time.perf_counter()
        if o.selection_budget is not None:
            new, cand_stats = self._race(rho_hat)
        elif self._selection_cost() <= t.steps_left:
            new, cand_stats = self._optimistic_update(rho_hat)
        else:  # it would overshoot train.total_steps: keep the policy as it is
            new, cand_stats = [], {"candidates/skipped": 1.0}
        timing["time/candidates"] = time.perf_counter() - t0
        new = (finished if o.rollout_trajectories else []) + new
        if o.candidate_episodes:
            new += self._candidates_episodes
        self._candidates_episodes = []
        cand_stats["buffer/added"] = float(len(new))
        cand_stats["steps/select_reused"] = float(self.reused_steps)
        self.loop.add(new)
        return {**fit.as_dict(), **stats, **cand_stats, **timing}

    def _note_length(self, finished: list) -> None:
        """L for the race's plan: the mean length of the episodes the policy just finished;
        with none finished, at least the rollout it ran (its episodes are longer)."""
        if finished:
            self.last_length = float(np.mean([e.length for e in finished]))
        elif self.last_rollout is not None:
            self.last_length = max(self.last_length or 0.0, float(self.last_rollout.num_steps))

    def _selection_cost(self) -> int:
        """The optimistic update's estimated env steps: fresh candidate rollouts, plus the
        evaluation episodes at the longest episode length 𝔅 holds (a conservative L)."""
        t = self.trainer
        rollout = self.last_rollout_steps
        lengths = self.loop.buffer.lengths
        longest = float(lengths.max()) if len(lengths) else 0.0
        _, phases = self.budget(t.spec, rollout, longest)
        return phases["candidate"] + phases["select"]

    def allowance(self) -> float:
        """Env steps the race may still spend: s/(1 − s) of the steps spent on training and
        candidate rollouts, less those spent on selection so far (s = outer.selection_budget),
        so that over the run select / (train + candidate + select) ≤ s."""
        c, s = self.trainer.counter, self.trainer.spec.outer.selection_budget
        return s / (1 - s) * (c["train"] + c["candidate"]) - c["select"]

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

    def _play(self, agent: Any, count: int, seed: int) -> tuple[list, list, Any]:
        """``count`` fresh selection episodes of ``agent`` (ν attached), from a reset with
        ``seed``: ``(scored, extra, rollout)``. With ``outer.selection_reuse`` they are collected
        as a rollout (kept, to open the next training batch if this agent is kept); ``extra``
        holds the episodes other envs finished meanwhile (for 𝔅, not for the score: taking
        whichever episodes finish first would favour short ones)."""
        t = self.trainer
        runner, metric = t.eval_runner, t.metric
        if not t.spec.outer.selection_reuse:
            episodes = collect_episodes(agent, runner, count, "select", seed)
            return attach_nu(metric, episodes), [], None
        runner.reset(seed)
        length = self.last_length or self.episode_length() or 1000.0
        cap = max(1, min(t.steps_left, int(4 * count * length) + 1000) // runner.num_envs)
        rollout = agent.collect(runner, cap, "select", episodes=count)
        quota = -(-count // runner.num_envs)
        per_env: list[list] = [[] for _ in range(runner.num_envs)]
        for e in rollout.episodes:
            per_env[e.env].append(e)
        scored = [e[k] for k in range(quota) for e in per_env if k < len(e)][:count]
        chosen = {id(e) for e in scored}
        extra = [e for e in rollout.episodes if id(e) not in chosen]
        attach_nu(metric, rollout.episodes)
        return scored, extra, rollout

    def _keep(self, winner: Entrant, losers: list[Entrant]) -> list:
        """Make ``winner`` the policy; its selection rollouts become the next batch's start
        (episodes already counted for 𝔅 are dropped from them); returns its episodes for 𝔅 and
        keeps the losers' for ``outer.candidate_episodes``."""
        t = self.trainer
        t.agent = winner.agent
        if winner.rollouts:
            self.reuse = Rollout.concat(winner.rollouts)
            self.reuse.episodes = []
        for e in losers:
            self._candidates_episodes += e.episodes + e.extra
        return winner.episodes + winner.extra

    def _candidates(self, count: int, rho_hat: Any) -> tuple[list[Entrant], dict[str, float]]:
        """``count`` candidates cloned from the policy, each updated on its own data."""
        t = self.trainer
        entrants, timing = [], {}
        for k in range(count):
            cand = t.agent.clone(seed=derive_seed(t.seed, t.iteration, SELECT, 100 + k))
            for key, dt in self._candidate_update(cand, rho_hat).items():
                timing[key] = timing.get(key, 0.0) + dt
            entrants.append(Entrant(k, cand))
        return entrants, timing

    def _race(self, rho_hat: Any) -> tuple[list, dict]:
        """The optimistic update within ``outer.selection_budget``: successive halving over
        the candidates (:mod:`.selection`) on what the allowance holds at the current episode
        length; none when it cannot hold one episode for each of two candidates (the allowance
        then grows with the next iteration's training)."""
        t, o, metric = self.trainer, self.trainer.spec.outer, self.trainer.metric
        allowance = min(self.allowance(), float(t.steps_left))
        stats: dict[str, float] = {"selection/allowance": allowance}
        if o.candidates == 1:  # nothing to choose between: the one update is kept
            (only,), timing = self._candidates(1, rho_hat)
            t.agent = only.agent
            return [], {**stats, **timing}
        length = self.last_length or self.episode_length() or 1.0
        plan = plan_race(o.candidates, allowance, length, metric.set_size) if o.candidates else None
        if plan is None:
            return [], {**stats, "candidates/skipped": 1.0}
        entrants, timing = self._candidates(plan.candidates, rho_hat)
        t0, select_before = time.perf_counter(), t.counter["select"]
        field, first_scores, played = entrants, [], 0
        for r in range(plan.rounds):
            count = plan.episodes(r)
            if r:  # the round must fit what is left, at the lengths seen in this race
                seen = [e.length for ent in entrants for e in ent.episodes]
                spent = t.counter["select"] - select_before
                if spent + len(field) * count * float(np.mean(seen)) > allowance:
                    break
            for ent in field:
                seed = derive_seed(t.seed, t.iteration, SELECT, 1000 * (r + 1) + ent.index)
                scored, extra, rollout = self._play(ent.agent, count, seed)
                ent.episodes += scored
                ent.extra += extra
                if rollout is not None:
                    ent.rollouts.append(rollout)
            if not r:
                first_scores = [ent.score(metric) for ent in entrants]
            played = r + 1
            field = survivors(field, metric)
        winner = field[0]
        new = self._keep(winner, [e for e in entrants if e is not winner])
        timing["time/candidate_evaluation"] = time.perf_counter() - t0
        return new, {
            **stats,
            "candidates/best": winner.score(metric),
            "candidates/mean": float(np.mean(first_scores)),
            "candidates/raced": float(plan.candidates),
            "candidates/rounds": float(played),
            "candidates/selection_steps": float(t.counter["select"] - select_before),
            **timing,
        }

    def _optimistic_update(self, rho_hat: Any) -> tuple[list, dict]:
        """The paper's optimistic update: every candidate plays n_η fresh episodes, the best
        is kept, and 𝔅 gets n_E episodes of it (its evaluation episodes count towards them)."""
        t, o, metric = self.trainer, self.trainer.spec.outer, self.trainer.metric
        if o.candidates == 0:
            if not self.loop.learns:
                return [], {}  # 𝔅's n_E episodes would feed a fit there is not
            seed = derive_seed(t.seed, t.iteration, SELECT)
            scored, extra, rollout = self._play(t.agent, o.new_trajectories, seed)
            keeper = Entrant(0, t.agent, scored, extra, [rollout] if rollout is not None else [])
            return self._keep(keeper, [])[: o.new_trajectories], {}
        entrants, timing = self._candidates(o.candidates, rho_hat)
        t0 = time.perf_counter()
        for ent in entrants:
            seed = derive_seed(t.seed, t.iteration, SELECT, ent.index)
            scored, extra, rollout = self._play(ent.agent, metric.set_size, seed)
            ent.episodes, ent.extra = scored, extra
            ent.rollouts = [rollout] if rollout is not None else []
        timing["time/candidate_evaluation"] = time.perf_counter() - t0
        scores = [ent.score(metric) for ent in entrants]
        winner = entrants[int(np.argmax(scores))]  # the first of equals, as before
        more = o.new_trajectories - len(winner.episodes)
        if more > 0 and self.loop.learns:  # the top-up feeds the fit only
            seed = derive_seed(t.seed, t.iteration, SELECT, 10_000)
            scored, extra, rollout = self._play(winner.agent, more, seed)
            winner.episodes += scored
            winner.extra += extra
            if rollout is not None:
                winner.rollouts.append(rollout)
        new = self._keep(winner, [e for e in entrants if e is not winner])
        return new[: o.new_trajectories], {
            "candidates/best": max(scores),
            "candidates/mean": float(np.mean(scores)),
            **timing,
        }

    def state_dict(self) -> dict[str, Any]:
        state = self.loop.state_dict()
        state["selection"] = {
            "reused_steps": self.reused_steps,
            "last_length": self.last_length,
            "reuse": None if self.reuse is None else self.reuse.state_dict(),
        }
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.loop.load_state_dict(state)
        selection = state.get("selection", {})  # absent from checkpoints before it existed
        self.reused_steps = int(selection.get("reused_steps", 0))
        self.last_length = selection.get("last_length")
        reuse = selection.get("reuse")
        self.reuse = None if reuse is None else Rollout.from_state_dict(reuse)


class SingleReward(LR4GPM):
    """LR4GPM with one learned reward component (D′ = 1), ρ̂ learned over it."""

    name = "single_reward"
    two_timescale = False  # as the paper states the condition: for LR4GPM itself

    @classmethod
    def reward_dim(cls, spec: Any, metric: Any) -> int:
        return 1
