"""The trainer: one object holding a run's state; the method (:mod:`metricwrap.methods`) does
the work of each outer iteration.

``Trainer(plan, seed)`` builds the envs (a training and an evaluation runner, every step
counted by phase), the agent from the plan's backend and the plan's method. Every sub-env is
reset with a seed derived from (seed, iteration) at the start of every outer iteration, so a
run resumed from a checkpoint continues exactly as the uninterrupted run would.
"""

from __future__ import annotations

import numpy as np

from ..agents.protocol import policy_state
from ..data.collection import evaluate
from ..data.runner import EnvRunner, StepCounter
from ..envs import make_vector_env
from ..errors import RunError
from ..methods.base import Context
from ..plan import Plan
from ..reward.source import EngineeredReward
from ..seeding import AGENT, EVAL, RESET, derive_seed


class Trainer:
    """Holds every piece of training state; :meth:`state_dict` is the whole checkpoint."""

    def __init__(self, plan: Plan, seed: int):
        self.plan, self.spec, self.seed, self.metric = plan, plan.spec, seed, plan.metric
        self.counter = StepCounter()
        keys = self.metric.info_keys
        engineered, exact = plan.training.engineered, plan.reward.exact
        step_keys = EngineeredReward(engineered).info_keys if engineered else frozenset()
        if exact is not None:  # the exact per-step rewards' info fields
            step_keys |= exact.info_keys
        if plan.reward.shaping is not None:  # the shaping reward's (reward.shaping)
            step_keys |= EngineeredReward(plan.reward.shaping).info_keys
        self.runner = EnvRunner(make_vector_env(self.spec.env), self.counter, keys, step_keys)
        # selection plays on it too, and with outer.selection_reuse the kept policy's episodes
        # open its next batch: the exact rewards must find their info fields there as well
        self.eval_runner = EnvRunner(make_vector_env(self.spec.env), self.counter, keys, step_keys)
        obs_space = self.runner.single_observation_space
        if len(obs_space.shape) != 1:
            raise RunError(
                f"env.id: observations of shape {obs_space.shape} are not supported "
                "(flatten them with gymnasium.wrappers.FlattenObservation)"
            )
        self.agent_dim = plan.reward.dim
        self.agent = self._agent(self.agent_dim)
        training = plan.training
        self.method = training.method(
            Context(
                self.spec,
                plan.reward,
                engineered,
                self.runner,
                self.eval_runner,
                self.counter,
                seed,
            )
        )
        self.iteration, self.next_eval, self.wall = 0, 0, 0.0
        self.last_eval: dict[str, float] = {}
        self.eval_length: float | None = None  # the latest evaluation's mean episode length
        self.best: dict[str, float] = {}  # the best evaluation so far (best.pt holds its policy)

    def _agent(self, dim: int):
        """A fresh agent of the plan's backend with ``dim`` reward components."""
        training, runner = self.plan.training, self.runner
        return training.backend.create(
            runner.single_observation_space,
            runner.single_action_space,
            dim,
            training.agent_config,
            derive_seed(self.seed, AGENT),
        )

    def _fit_agent(self) -> None:
        """The agent rebuilt, untrained, where the method's start decided on another number
        of reward components (LR4GPM's shaping term, :mod:`metricwrap.reward.shaping`)."""
        dim = getattr(self.method, "agent_dim", lambda: self.agent_dim)()
        if dim != self.agent_dim:
            self.agent_dim, self.agent = dim, self._agent(dim)

    @property
    def steps_left(self) -> int:
        """Env steps the method may still use: ``train.total_steps`` minus those it used."""
        return self.spec.train.total_steps - self.counter.method

    def start(self) -> None:
        """Before the first iteration: the method's start (LR4GPM's random fill of 𝔅)."""
        self.method.start()
        self._fit_agent()

    def iterate(self) -> dict[str, float]:
        """One outer iteration; returns the method's row for metrics.csv (no evaluation)."""
        self.iteration += 1
        self.runner.reset(derive_seed(self.seed, self.iteration, RESET))
        outcome = self.method.iterate(self.agent, self.iteration)
        self.agent = outcome.agent  # the same policy, or the candidate the method kept
        return outcome.stats

    def evaluate(self, sets: int) -> dict[str, float]:
        """ρ(mean ν) over ``sets`` sets of n_η fresh episodes of the policy, for metrics.csv."""
        seed = derive_seed(self.seed, self.iteration, EVAL)
        ev = evaluate(self.agent, self.eval_runner, self.metric, sets, "eval", seed)
        row = {"metric": ev.score, "metric_se": ev.stderr}
        row.update({f"nu/{n}": float(v) for n, v in zip(self.metric.names, ev.nu_mean)})
        self.last_eval = row
        self.eval_length = float(np.mean([t.length for t in ev.trajectories]))
        return row

    def policy_state(self) -> dict:
        """What policy.pt and best.pt hold: the agent's policy (:func:`policy_state`), the
        spec, r_ψ where one is learned."""
        reward = {k: v for k, v in self.method.state_dict().items() if k == "reward"}
        return {
            "agent": policy_state(self.agent),
            "agent_dim": self.agent_dim,
            "spec": self.spec.model_dump_json(),
            **reward,
        }

    def note_best(self) -> bool:
        """Record the latest evaluation as the best (``self.best``) where it beats the best so
        far; whether it did."""
        metric = self.last_eval.get("metric")
        if metric is None or not np.isfinite(metric) or metric <= self.best.get("metric", -np.inf):
            return False
        c = self.counter
        self.best = {"metric": float(metric), "iteration": self.iteration, "env_steps": c.method}
        return True

    def episode_length(self) -> float:
        """The latest episode length seen (evaluation's, else the method's), else the env's
        stated limit, else 1,000: what the evaluation schedule plans by."""
        known = self.eval_length or self.method.episode_length()
        return float(known or self.spec.env.max_episode_steps or 1000)

    def state_dict(self) -> dict:
        return {
            "iteration": self.iteration,
            "next_eval": self.next_eval,
            "wall": self.wall,
            "counter": dict(self.counter),
            "agent": self.agent.state_dict(),
            "agent_dim": self.agent_dim,
            "last_eval": self.last_eval,
            "eval_length": self.eval_length,
            "best": self.best,
            "method": self.plan.training.method.name,
            "seed": self.seed,
            **self.method.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        if state["method"] != self.plan.training.method.name:
            raise RunError(
                f"the checkpoint is of train.method {state['method']}; the spec says "
                f"{self.plan.training.method.name}"
            )
        self.iteration, self.next_eval = state["iteration"], state["next_eval"]
        self.wall = state["wall"]
        self.counter.clear()
        self.counter.update(state["counter"])
        self.method.load_state_dict(state)
        self._fit_agent()
        self.agent.load_state_dict(state["agent"])
        self.last_eval = dict(state["last_eval"])
        self.eval_length = state.get("eval_length")  # a checkpoint without it: None
        self.best = dict(state.get("best", {}))

    def close(self) -> None:
        self.runner.envs.close()
        self.eval_runner.envs.close()
