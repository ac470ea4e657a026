"""Scoring a policy on the true metric: ``metricwrap eval RUN`` for our runs, and
:func:`score_policy` for a policy trained anywhere else (SB3, a CleanRL-style loop)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from .errors import UserError
from .loader import load_spec
from .metrics import Metric
from .spec import Spec
from .train import checkpoint
from .train.evaluate import Evaluation, evaluate
from .train.loop import Trainer
from .trajectory import EpisodeRecorder


def score_policy(
    spec: Spec, act: Callable[[np.ndarray], Any], episodes: int = 10, seed: int = 1000
) -> float:
    """ρ(mean ν) of ``act(obs) -> action`` over ``episodes`` fresh episodes of the spec's env
    (one env; episode k is reset with ``seed + k``), recorded and scored as metricwrap does.

    Example:
        >>> from metricwrap.loader import load_spec_text
        >>> spec = load_spec_text('env: {id: CartPole-v1}\\nmetric: {catalog: standard_rl}')
        >>> score_policy(spec, lambda obs: 0, episodes=2, seed=0) > 0
        True
    """
    metric = Metric(spec.metric)
    env = gym.make(spec.env.id, **spec.env.kwargs)
    env.action_space.seed(seed)
    rec = EpisodeRecorder(1, metric.info_keys, gym.vector.AutoresetMode.NEXT_STEP)
    nus = []
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=seed + k)
            rec.start(obs[None])
            done: list = []
            while not done:
                a = act(obs)
                obs, r, term, trunc, info = env.step(a)
                done = rec.add(
                    np.asarray(a)[None],
                    obs[None],
                    [r],
                    [term],
                    [trunc],
                    {key: [value] for key, value in info.items()},
                )
            nus.append(metric.nu(done[0].fields))
    finally:
        env.close()
    return metric.score(np.stack(nus))


def evaluate_run(run: str | Path, sets: int = 5, seed: int = 12345) -> tuple[Trainer, Evaluation]:
    """Load RUN's spec and final policy (or last checkpoint) and evaluate it on fresh episodes."""
    run = Path(run)
    spec_file = run / "spec.yaml"
    if not spec_file.exists():
        raise UserError(f"{run}: not a run directory (no spec.yaml)")
    spec = load_spec(spec_file)
    source = run / "policy.pt" if (run / "policy.pt").exists() else run / "checkpoint.pt"
    if not source.exists():
        raise UserError(f"{run}: no policy.pt or checkpoint.pt to evaluate")
    trainer = Trainer(spec, spec.train.seed)
    try:
        trainer.agent.load_state_dict(checkpoint.load(source)["agent"])
        return trainer, evaluate(
            trainer.agent, trainer.eval_runner, trainer.metric, sets, "eval", seed
        )
    finally:
        trainer.close()
