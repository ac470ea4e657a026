"""``metricwrap eval RUN``: evaluate a saved policy on the true metric."""

from __future__ import annotations

from pathlib import Path

from .errors import UserError
from .loader import load_spec
from .train import checkpoint
from .train.evaluate import Evaluation, evaluate
from .train.loop import Trainer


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
