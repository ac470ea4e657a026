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

Where every ν component is exact, one whose declared discount is not the agent's (a ``sum``
under γ < 1) or that has a constant term enters w = ∇ρ̂(Ĵ) at its mean ν over the kept policy's
latest episodes, not at the critic's estimate of another quantity
(:func:`~metricwrap.reward.chain_rule.pinned`): a budget on an undiscounted count is seen where
the count really is. Beside learned components the critic's point stands (a constant term is
added back to the return).

Where ρ is the same on every episode of the fill (a success never reached), the agent's reward
gets the env's own reward as one more component, weighted in ρ̂ until the metric moves and then
faded out (``reward.shaping``, :mod:`metricwrap.reward.shaping`).

It starts with 𝔅 filled by a uniformly random policy. The last iteration shrinks to fit
``train.total_steps`` (:mod:`metricwrap.budget`): a policy iteration starts only while steps
remain, and the optimistic update runs only if its estimated cost fits in what remains.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from ..agents.protocol import update_each
from ..agents.rollout import Rollout
from ..data.collection import (
    RandomPolicy,
    attach_nu,
    collect_episodes,
    collect_steps,
    round_robin,
)
from ..data.replay import SampledRows
from ..errors import MethodError
from ..reward.chain_rule import pinned, shifted
from ..reward.loop import RewardLoop
from ..reward.shaping import Shaping
from ..seeding import RANDOM, REPLAY, REWARD_NET, SELECT, derive_seed
from .base import Context, MethodBase, Outcome, checked
from .fill import fill_plan
from .selection import Arena, Entrant, selector

if TYPE_CHECKING:
    from ..agents.protocol import AgentBackend, Backend
    from ..metrics import Metric
    from ..reward.chain_rule import RhoHat
    from ..spec import Spec


class LR4GPM(MethodBase):
    name = "lr4gpm"
    two_timescale = True  # the reward learns while the policy does: warn on lr order
    exact_rewards = True  # reward.decompose: auto gives decomposing components their reward
    shapes = True  # reward.shaping: the env's reward drives the policy while ρ is flat

    @classmethod
    def reward_dim(cls, spec: Spec, metric: Metric) -> int:
        return spec.reward.dim or metric.dim

    @classmethod
    def overrides(cls, spec: Spec, backend: Backend) -> dict[str, Any]:
        """The outer-loop defaults the backend states (``Backend.outer_defaults``: sac's
        ``candidates: 0``); and a backend that does not keep its rollouts gets fresh candidate
        rollouts and collects its selection episodes anew — each where the spec left the
        field at its default."""
        defaults = dict(backend.outer_defaults)
        if not backend.rollouts:
            defaults.update(candidate_data="fresh", selection_reuse=False)
        return {
            f"outer.{k}": v for k, v in defaults.items() if k not in spec.outer.model_fields_set
        }

    @classmethod
    def check(cls, spec: Spec, backend: Backend) -> None:
        """Refuse what the backend cannot do where the spec asks for it."""
        o = spec.outer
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
    def budget(
        cls, spec: Spec, rollout: int, episode_length: float, learns: bool
    ) -> tuple[int, dict, list[str]]:
        o = spec.outer
        fill, notes = 0, []
        if learns:  # every ν component exact: no fill, 𝔅 top-up or fit
            plan = fill_plan(spec)
            fill = plan.estimate(episode_length)
            if episode_length:
                notes = plan.warnings(episode_length, spec.metric.set_size)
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
        return fill, {"train": train, "candidate": candidate, "select": select}, notes

    def __init__(self, ctx: Context):
        super().__init__(ctx)
        runner, seed = ctx.runner, ctx.seed
        self.loop = RewardLoop(  # exact terms under reward.decompose: auto, r_ψ for the rest
            ctx.reward,
            runner.single_observation_space,
            runner.single_action_space,
            learner_seed=derive_seed(seed, REWARD_NET),
            rng_seed=derive_seed(seed, REPLAY),
        )
        o = ctx.spec.outer
        self.selector = selector(o, ctx.metric.set_size, self.loop.learns)
        # the inner loop's last rollout (candidate_data: rollout)
        self.last_rollout: Rollout | None = None
        self.last_rollout_steps = 0  # its env steps (a fresh candidate's rollout costs as much)
        self.last_length: float | None = None  # mean length of the policy's latest episodes
        # episodes of the candidates not kept and of their rollouts (outer.candidate_episodes)
        self._candidates_episodes: list = []
        # the kept policy's selection rollout, its next batch's start
        self.reuse: Rollout | None = None
        self.reused_steps = 0  # env steps that served selection and training both
        shaping = ctx.reward.shaping
        self.shaping = None if shaping is None else Shaping(shaping)
        # the exact components the critic cannot estimate, read at the policy's own ν (pinned)
        # where nothing is learned: beside r_ψ's returns, true values of some components meet
        # estimates of others in ∇ρ̂, and a mean-variance ρ's near-cancelling weights turn the
        # estimates' error into the policy's direction (cartpole_sharpe: 460 → 3.4 at 30k)
        exact = ctx.reward.exact
        paper = ctx.spec.agent.params.get("advantage") == "paper"  # ρ̂ of returns, not ∇ρ̂
        pin = exact is not None and not exact.learns and not paper
        self.pin_index = exact.read_at_nu if pin else []
        # ν = c + return for a component with a constant term: ρ̂ reads the return plus c
        self.offsets = None if exact is None or not exact.offsets.any() else exact.offsets
        self.pin_nu: np.ndarray | None = None  # their mean ν over the kept policy's episodes
        self.reward, self.rho_hat = self.loop.reward, self.loop.rho_hat_fn()  # this iteration's

    def agent_dim(self) -> int:
        """The agent's reward components: D′, and one more where the shaping term is on."""
        return self.ctx.reward.dim + int(self.shaping is not None and self.shaping.on)

    def start(self) -> None:
        """Fill 𝔅 with trajectories of a uniformly random policy (Algorithm 1's start)."""
        if not self.loop.learns:
            return  # every ν component has its exact reward: nothing to fit, no fill
        c = self.ctx
        runner, fill = c.eval_runner, fill_plan(c.spec)
        episodes = collect_steps(
            RandomPolicy(runner),
            runner,
            fill.target,
            "random",
            derive_seed(c.seed, 0, RANDOM),
            most_episodes=fill.most_episodes,
            least_episodes=fill.least_episodes,
            most_steps=fill.most_steps,
            give_up=c.spec.train.total_steps,
        )
        self.loop.add(episodes)
        if self.shaping is not None:
            self.shaping.decide(c.metric, self.loop.buffer.nus)

    def episode_length(self) -> float | None:
        lengths = self.loop.buffer.lengths
        return float(lengths.mean()) if len(lengths) else None

    def iterate(self, agent: AgentBackend, iteration: int) -> Outcome:
        """fit → inner → select → add: one outer iteration from ``agent``."""
        o = self.ctx.spec.outer
        t0 = time.perf_counter()
        rows = self.ctx.reward.settings.fit_rows  # None: every step of each trajectory
        sampled = rows is not None and self.loop.learner is not None  # 𝔅 stays empty if not
        fit = self.loop.fit(
            SampledRows(self.loop.buffer, rows, self.loop.rng, exact_loss=True) if sampled else None
        )
        timing = {"time/reward_fit": time.perf_counter() - t0}
        rho_hat = self._prepare()
        stats, finished = self._inner(agent, rho_hat)
        self._note_length(finished)
        t0 = time.perf_counter()
        agent, new, cand_stats = self._select(agent, iteration, rho_hat)
        timing["time/candidates"] = time.perf_counter() - t0
        own = finished + new  # the kept policy's episodes: its training and selection ones
        new = (finished if o.rollout_trajectories else []) + new
        if o.candidate_episodes:
            new += self._candidates_episodes
        self._candidates_episodes = []
        cand_stats["buffer/added"] = float(len(new))
        cand_stats["steps/select_reused"] = float(self.reused_steps)
        self.loop.add(new)
        self._pin(own)
        if self.shaping is not None and self.shaping.on:  # β fades as 𝔅's ρ moves
            per_episode = self.ctx.metric.rho(self.loop.buffer.nus)
            beta = self.shaping.observe(per_episode, self.ctx.counter.method)
            cand_stats["reward/shaping"] = beta
        return Outcome(agent, {**fit.as_dict(), **stats, **cand_stats, **timing})

    def _pin(self, episodes: list) -> None:
        """The pinned components' mean ν over ``episodes`` (kept from the last iteration that
        finished any)."""
        if self.pin_index and episodes:
            attach_nu(self.ctx.metric, episodes)
            nus = np.stack([np.asarray(t.nu, dtype=np.float64) for t in episodes])
            self.pin_nu = nus[:, self.pin_index].mean(axis=0)

    def _prepare(self) -> RhoHat:
        """This iteration's reward source and ρ̂ (``self.reward``, returned): the reward loop's
        ρ̂ with the pinned components at the policy's ν, and the shaping component and β where
        shaping is on."""
        self.reward, self.rho_hat = self.loop.reward, self.loop.rho_hat_fn()
        if self.pin_nu is not None:
            self.rho_hat = pinned(self.rho_hat, self.pin_index, torch.from_numpy(self.pin_nu))
        elif self.offsets is not None:  # beside learned ones, or before the policy's episodes
            self.rho_hat = shifted(self.rho_hat, self.offsets)
        s = self.shaping
        if s is not None and s.on:
            gamma = self.ctx.reward.gamma
            horizon = min(self.episode_length() or 1.0, 1.0 / (1.0 - gamma) if gamma < 1 else 1e9)
            self.reward = s.reward(self.loop.reward, horizon)
            self.rho_hat = s.rho(self.rho_hat)
        return self.rho_hat

    def _inner(self, agent: AgentBackend, rho_hat: RhoHat) -> tuple[dict[str, float], list]:
        """``outer.inner_iterations`` policy iterations on the target-smoothed reward, the
        kept policy's selection rollout opening the first batch where there is one; returns
        their stats and the episodes they finished."""
        c = self.ctx
        stats: dict[str, float] = {}
        finished: list = []
        train_before = c.counter["train"]
        for _ in range(c.spec.outer.inner_iterations):
            if c.steps_left <= 0:
                break  # the last iteration shrinks to fit train.total_steps
            if self.reuse is not None:
                learned = agent.learn(c.runner, self.reward, rho_hat, reuse=self.reuse)
                self.reused_steps += self.reuse.num_steps * self.reuse.num_envs
                self.reuse = None
            else:
                learned = agent.learn(c.runner, self.reward, rho_hat)
            for key, value in checked(learned.stats, "policy update").items():
                # a phase's time is the sum over the inner iterations, the rest their last
                timed = key.startswith("time/") and key in stats
                stats[key] = stats[key] + value if timed else value
            finished += learned.episodes
            self.last_rollout = learned.rollout
            # what a fresh candidate rollout costs: the batch, reused steps included
            fresh = c.counter["train"] - train_before
            ro = learned.rollout
            self.last_rollout_steps = fresh if ro is None else ro.num_steps * ro.num_envs
            train_before = c.counter["train"]
        return stats, finished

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
        rollout = self.last_rollout_steps
        lengths = self.loop.buffer.lengths
        longest = float(lengths.max()) if len(lengths) else 0.0
        _, phases, _ = self.budget(self.ctx.spec, rollout, longest, self.loop.learns)
        return phases["candidate"] + phases["select"]

    def _update_candidates(self, cands: list[AgentBackend], rho_hat: RhoHat) -> dict[str, float]:
        """The candidates' updates: each on a fresh rollout (Algorithm 1), or each on a random
        half-window of the last training rollout (no extra env steps; the backend may take
        these updates together: :func:`~metricwrap.agents.protocol.update_each`). Returns
        their timings, summed."""
        c = self.ctx
        timing: dict[str, float] = {}
        if c.spec.outer.candidate_data == "fresh":
            for cand in cands:
                learned = cand.learn(c.runner, self.reward, rho_hat, "candidate")
                stats = checked(learned.stats, "candidate update")
                self._candidates_episodes += learned.episodes
                for k, v in stats.items():
                    if k.startswith("time/"):
                        key = f"time/candidate_{k.split('/', 1)[1]}"
                        timing[key] = timing.get(key, 0.0) + v
            return timing
        last = self.last_rollout
        half = max(1, last.num_steps // 2)
        parts = []
        for _ in cands:  # each its window, drawn in the candidates' order
            start = int(self.loop.rng.integers(0, last.num_steps - half + 1))
            parts.append(last.window(start, half))
        t0 = time.perf_counter()
        rewards = [self.reward.rollout(part) for part in parts]
        for stats in update_each(cands, parts, rewards, rho_hat):
            checked(stats, "candidate update")
        return {"time/candidate_ppo_update": time.perf_counter() - t0}

    def _play(
        self, agent: AgentBackend, count: int, seed: int
    ) -> tuple[list, list, Rollout | None]:
        """``count`` fresh selection episodes of ``agent`` (ν attached), from a reset with
        ``seed``: ``(scored, extra, rollout)``. With ``outer.selection_reuse`` they are collected
        as a rollout (kept, to open the next training batch if this agent is kept); ``extra``
        holds the episodes other envs finished meanwhile (for 𝔅, not for the score: taking
        whichever episodes finish first would favour short ones)."""
        c = self.ctx
        runner, metric = c.eval_runner, c.metric
        if not c.spec.outer.selection_reuse:
            episodes = collect_episodes(agent, runner, count, "select", seed)
            return attach_nu(metric, episodes), [], None
        runner.reset(seed)
        length = self.last_length or self.episode_length() or 1000.0
        cap = max(1, min(c.steps_left, int(4 * count * length) + 1000) // runner.num_envs)
        rollout = agent.collect(runner, cap, "select", episodes=count)
        scored = round_robin(rollout.episodes, runner.num_envs, count)
        chosen = {id(e) for e in scored}
        extra = [e for e in rollout.episodes if id(e) not in chosen]
        attach_nu(metric, rollout.episodes)
        return scored, extra, rollout

    def _keep(self, winner: Entrant, losers: list[Entrant]) -> tuple[AgentBackend, list]:
        """The winner's policy and its episodes for 𝔅; its selection rollouts become the next
        batch's start (episodes already counted for 𝔅 are dropped from them); the losers'
        episodes are kept for ``outer.candidate_episodes``."""
        if winner.rollouts:
            self.reuse = Rollout.concat(winner.rollouts)
            self.reuse.episodes = []
        for e in losers:
            self._candidates_episodes += e.episodes + e.extra
        return winner.agent, winner.episodes + winner.extra

    def _candidates(
        self, agent: AgentBackend, iteration: int, count: int, rho_hat: RhoHat
    ) -> tuple[list[Entrant], dict[str, float]]:
        """``count`` candidates cloned from ``agent``, each updated on its own data."""
        seeds = [derive_seed(self.ctx.seed, iteration, SELECT, 100 + k) for k in range(count)]
        cands = [agent.clone(seed=seed) for seed in seeds]
        timing = self._update_candidates(cands, rho_hat)
        return [Entrant(k, cand) for k, cand in enumerate(cands)], timing

    def _select(
        self, agent: AgentBackend, iteration: int, rho_hat: RhoHat
    ) -> tuple[AgentBackend, list, dict]:
        """The optimistic update by the selector ``outer`` asks for (:mod:`.selection`), from
        ``agent``: (the policy kept, its episodes for 𝔅, stats)."""
        c = self.ctx

        def play(ent: Entrant, count: int, *salt: int) -> None:
            ent.add(*self._play(ent.agent, count, derive_seed(c.seed, iteration, SELECT, *salt)))

        arena = Arena(
            metric=c.metric,
            counter=c.counter,
            incumbent=agent,
            spawn=lambda count: self._candidates(agent, iteration, count, rho_hat),
            play=play,
            length=self.last_length or self.episode_length() or 1.0,
            steps_left=c.steps_left,
            affordable=lambda: self._selection_cost() <= c.steps_left,
        )
        chosen = self.selector.select(arena)
        if chosen.winner is None:
            return agent, [], chosen.stats
        kept, new = self._keep(chosen.winner, chosen.losers)
        if chosen.most_episodes is not None:
            new = new[: chosen.most_episodes]
        return kept, new, chosen.stats

    def state_dict(self) -> dict[str, Any]:
        state = self.loop.state_dict()
        state["selection"] = {
            "reused_steps": self.reused_steps,
            "last_length": self.last_length,
            "reuse": None if self.reuse is None else self.reuse.state_dict(),
        }
        if self.shaping is not None:
            state["shaping"] = self.shaping.state_dict()
        if self.pin_nu is not None:
            state["pin_nu"] = torch.from_numpy(self.pin_nu)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.loop.load_state_dict(state)
        selection = state.get("selection", {})  # absent from checkpoints before it existed
        self.reused_steps = int(selection.get("reused_steps", 0))
        self.last_length = selection.get("last_length")
        reuse = selection.get("reuse")
        self.reuse = None if reuse is None else Rollout.from_state_dict(reuse)
        if self.shaping is not None and "shaping" in state:
            self.shaping.load_state_dict(state["shaping"])
        pin = state.get("pin_nu")
        self.pin_nu = None if pin is None else np.asarray(pin, dtype=np.float64)


class SingleReward(LR4GPM):
    """LR4GPM with one learned reward component (D′ = 1), ρ̂ learned over it."""

    name = "single_reward"
    two_timescale = False  # as the paper states the condition: for LR4GPM itself
    exact_rewards = False  # one learned scalar for the whole of ρ(ν)

    @classmethod
    def reward_dim(cls, spec: Spec, metric: Metric) -> int:
        return 1
