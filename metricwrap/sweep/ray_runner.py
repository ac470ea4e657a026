"""Run trials on Ray: one trial is one :func:`metricwrap.train.train` in its own run directory.

- :func:`run_trial` is the unit of work, on whichever node Ray places it. It is idempotent: a
  run directory whose ``outcome.json`` says *done* is not trained again, and one with a
  ``checkpoint.pt`` resumes from it, so a retried trial (a crash, a lost node) or a resumed
  sweep continues where the run stopped. A lock on the run directory keeps a straggler of a
  killed sweep and its replacement from writing the same files. A stop flag (the driver's
  :class:`~metricwrap.train.stop.SweepStop`) ends it at its next checkpoint, *interrupted*.
- :func:`run_sweep` executes a list of trials with Ray Tune (a function trainable, one grid
  entry per trial, retries by ``FailureConfig``) and shows a live view of the trials.
- :func:`ray_session` starts Ray locally or joins a cluster by address.

Ray is imported inside the functions: it is the optional extra ``metricwrap[sweep]``.
"""

from __future__ import annotations

import fcntl
import json
import logging
import math
import os
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import Any

from ..errors import SpecError, UserError
from ..train import checkpoint
from ..train.stop import Stopped
from .grid import Trial
from .summary import DONE, FAILED, INTERRUPTED, TrialOutcome, objective_of, read_evaluations

LOCK_FILE = ".sweep.lock"
STOP_FLAG = ".stop"  # in the sweep's folder: written by the driver on SIGINT / SIGTERM


def run_trial(
    trial: Trial,
    spec_text: str,
    spec_file: str,
    last: int = 3,
    expected: dict[str, Any] | None = None,
    stop_flag: str | None = None,
) -> TrialOutcome:
    """Train one trial here, resuming from its run directory; a user error (the spec rejects
    an override, a :class:`RunError`) is returned as a failed outcome, anything else raises
    (a bug or a crash: the caller retries).

    ``expected`` is the driver's resolution of the trial's configuration (JSON data): the
    trial resolves the spec again where it runs, and one that resolves otherwise — metricwrap
    upgraded or edited under a running sweep, another version on a node — fails before it
    trains, so that no sweep mixes two versions' defaults in one summary.

    ``stop_flag``: the driver's stop file; where it exists the trial does not start, and
    where it appears the run stops at its next checkpoint — both *interrupted*, to resume."""
    import torch

    from ..loader import load_plan_text
    from ..train import train
    from ..train.rundir import changed_settings, resolved

    run_dir = Path(trial.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    with _exclusive(run_dir):
        previous = TrialOutcome.load(run_dir)
        if previous is not None and previous.status == DONE:
            return previous
        interrupted = TrialOutcome(
            trial.label, trial.seed, trial.run_dir, INTERRUPTED, trial.overrides, error="stopped"
        )
        if stop_flag is not None and Path(stop_flag).exists():
            return interrupted  # the sweep is stopping: start nothing new

        def failed(err: Exception) -> TrialOutcome:
            outcome = TrialOutcome(
                trial.label, trial.seed, trial.run_dir, FAILED, trial.overrides, error=str(err)
            )
            outcome.save()
            return outcome

        try:
            with warnings.catch_warnings():  # the driver showed the spec's warnings once
                warnings.simplefilter("ignore")
                plan = load_plan_text(spec_text, spec_file, trial.overrides)
        except SpecError as err:
            return failed(err)
        now = resolved(plan.spec, trial.seed)
        drift = [] if expected is None else changed_settings(expected, now)
        if drift:
            shown = "; ".join(f"{k}: {a!r} → {b!r}" for k, a, b in drift[:3])
            return failed(
                UserError(
                    f"{spec_file} resolves here otherwise than when the sweep started "
                    f"({shown}): metricwrap changed under the running sweep; rerun the sweep "
                    f"(with --resume) so that every trial runs one version"
                )
            )
        torch.set_num_threads(plan.spec.train.torch_threads)  # 1 by default: one core per trial
        resume = checkpoint.exists(run_dir / "checkpoint.pt")  # or its .prev copy
        try:
            result = train(
                plan,
                seed=trial.seed,
                run_dir=run_dir,
                resume=resume,
                progress=False,
                stop_flag=stop_flag,
            )
        except Stopped:  # at a checkpoint, as the driver asked
            return interrupted
        except UserError as err:  # a RunError, or a refused resume / a locked directory
            return failed(err)
        outcome = TrialOutcome(
            trial.label,
            trial.seed,
            trial.run_dir,
            DONE,
            trial.overrides,
            final=result.final_metric,
            objective=objective_of(read_evaluations(run_dir), last),
            env_steps=result.env_steps,
        )
        outcome.save()
        return outcome


@contextmanager
def _exclusive(run_dir: Path) -> Iterator[None]:
    """An advisory lock on the run directory, released by the kernel when its holder dies
    (so a trial of a killed sweep that Ray has not reaped yet finishes dying first)."""
    with open(run_dir / LOCK_FILE, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[None]:
    """Join the cluster at ``address`` ("auto" or HOST:PORT), or start Ray on this machine
    with ``num_cpus`` (default: all cores) and stop it at the end. A session already
    initialised by the caller is used as it is."""
    import ray

    if ray.is_initialized():
        yield
        return
    quiet: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False}
    if address:
        ray.init(address=address, **quiet)
    else:
        ray.init(num_cpus=num_cpus or os.cpu_count() or 1, include_dashboard=False, **quiet)
    try:
        yield
    finally:
        ray.shutdown()


def cluster_cpus() -> int:
    import ray

    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def _tune_trainable(
    config: dict[str, Any],
    spec_text: str,
    spec_file: str,
    last: int,
    expected: dict[str, dict[str, Any]] | None = None,
    stop_flag: str | None = None,
) -> None:
    from ray import tune

    trial = Trial(**config["trial"])
    outcome = run_trial(
        trial,
        spec_text,
        spec_file,
        last,
        expected=(expected or {}).get(trial.label),
        stop_flag=stop_flag,
    )
    tune.report(
        {
            "status": outcome.status,
            "metric": math.nan if outcome.final is None else outcome.final,
            "outcome_json": json.dumps(asdict(outcome)),
        }
    )


def run_sweep(
    trials: list[Trial],
    spec_text: str,
    spec_file: str,
    out: Path,
    *,
    max_concurrent: int | None = None,
    cpus_per_trial: int = 1,
    max_failures: int = 2,
    last: int = 3,
    console: Any = None,
    expected: dict[str, dict[str, Any]] | None = None,
) -> list[TrialOutcome]:
    """Run every trial not already done (per its ``outcome.json``) with Ray Tune; return
    the outcomes of all of them, in order. Needs a Ray session (:func:`ray_session`).
    ``expected``: the driver's resolved spec of each configuration, by label (see
    :func:`run_trial`). SIGINT is left to the caller (Tune's own handler would kill the
    trials' workers): its :class:`~metricwrap.train.stop.SweepStop` writes the stop flag,
    ``OUT/.stop``, that every trial reads."""
    from ray import tune

    outcomes: dict[tuple[str, int], TrialOutcome] = {}
    for t in trials:
        previous = TrialOutcome.load(t.run_dir)
        if previous is not None and previous.status == DONE:
            outcomes[t.key] = previous
    pending = [t for t in trials if t.key not in outcomes]
    view = TrialView(len(trials), outcomes)
    if pending:
        concurrency = max_concurrent or max(1, cluster_cpus() // cpus_per_trial)
        trainable = tune.with_resources(
            tune.with_parameters(
                _tune_trainable,
                spec_text=spec_text,
                spec_file=spec_file,
                last=last,
                expected=expected,
                stop_flag=str(Path(out).resolve() / STOP_FLAG),
            ),
            {"cpu": cpus_per_trial},
        )
        os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # our view replaces Tune's reporter
        os.environ["TUNE_DISABLE_SIGINT_HANDLER"] = "1"  # the driver's SweepStop handles it
        tuner = tune.Tuner(
            trainable,
            param_space={"trial": tune.grid_search([asdict(t) for t in pending])},
            tune_config=tune.TuneConfig(
                max_concurrent_trials=concurrency,
                num_samples=1,
                trial_name_creator=_trial_name,
                trial_dirname_creator=_trial_name,
            ),
            run_config=tune.RunConfig(
                name=time.strftime("sweep-%Y%m%d-%H%M%S"),
                storage_path=str(Path(out).resolve() / "ray"),
                verbose=0,
                failure_config=tune.FailureConfig(max_failures=max_failures),
                callbacks=[_view_callback(view)],
            ),
        )
        with view.live(console):
            results = tuner.fit()
        for result in results:
            if not result.config:  # a trial an interrupted run never started
                continue
            t = Trial(**result.config["trial"])
            reported = (result.metrics or {}).get("outcome_json")
            if reported:
                outcomes[t.key] = TrialOutcome(**json.loads(reported))
            elif result.error is not None:
                outcomes[t.key] = TrialOutcome(
                    t.label, t.seed, t.run_dir, FAILED, t.overrides, error=_last_line(result.error)
                )
    return [
        outcomes.get(t.key)
        or TrialOutcome(t.label, t.seed, t.run_dir, INTERRUPTED, t.overrides, error="interrupted")
        for t in trials
    ]


def _trial_name(trial: Any) -> str:
    """Tune's name for a trial (and its folder under ``OUT/ray``): ours, not the config's."""
    t = trial.config["trial"]
    return f"{t['label']}-seed{t['seed']}-{trial.trial_id}"[-200:]


def _last_line(error: BaseException) -> str:
    lines = [ln for ln in str(error).strip().splitlines() if ln.strip()]
    return lines[-1] if lines else type(error).__name__


class TrialView:
    """Live counts of trials pending / running / done / failed and the best metric so far."""

    def __init__(
        self,
        total: int,
        finished: dict[tuple[str, int], TrialOutcome] | None = None,
        score: str = "final",
    ):
        self.total, self.score = total, score  # "final" or "objective" (TrialOutcome fields)
        self.state: dict[tuple[str, int], str] = {}
        self.best: tuple[float, str] | None = None
        self.retries = 0
        self.started = time.monotonic()
        for key, outcome in (finished or {}).items():
            self.finish(key, outcome)

    def start(self, key: tuple[str, int]) -> None:
        self.state[key] = "running"

    def finish(self, key: tuple[str, int], outcome: TrialOutcome) -> None:
        if outcome.status == INTERRUPTED:  # stopped at a checkpoint: pending a --resume
            self.state.pop(key, None)
            return
        self.state[key] = "done" if outcome.status == DONE else "failed"
        value = getattr(outcome, self.score)
        if value is not None and (self.best is None or value > self.best[0]):
            self.best = (value, f"{outcome.label} seed{outcome.seed}")

    def fail(self, key: tuple[str, int]) -> None:
        self.state[key] = "failed"

    def counts(self) -> dict[str, int]:
        counts = dict.fromkeys(["running", "done", "failed"], 0)
        for s in self.state.values():
            counts[s] += 1
        counts["pending"] = max(0, self.total - sum(counts.values()))
        return counts

    def __rich__(self) -> Any:
        from rich.console import Group
        from rich.text import Text

        c = self.counts()
        retries = f"  retries {self.retries}" if self.retries else ""
        best = "-" if self.best is None else f"{self.best[0]:.4g} ({self.best[1]})"
        what = "metric" if self.score == "final" else "objective"
        return Group(
            Text.from_markup(
                f"[bold]{self.total} trials[/]  running {c['running']}  "
                f"[green]done {c['done']}[/]  [red]failed {c['failed']}[/]  "
                f"pending {c['pending']}{retries}  "
                f"{time.monotonic() - self.started:,.0f} s"
            ),
            Text(f"best {what} so far: {best}", no_wrap=True, overflow="ellipsis"),
        )

    @contextmanager
    def live(self, console: Any) -> Iterator[None]:
        from rich.live import Live

        if console is None:
            yield
            return
        with Live(self, console=console, refresh_per_second=2, transient=False):
            yield
        console.print()


def _view_callback(view: TrialView) -> Any:
    from ray import tune

    def key(trial: Any) -> tuple[str, int]:
        return trial.config["trial"]["label"], trial.config["trial"]["seed"]

    class ViewCallback(tune.Callback):
        def on_trial_start(self, iteration, trials, trial, **info):
            view.start(key(trial))

        def on_trial_result(self, iteration, trials, trial, result, **info):
            if result.get("outcome_json"):
                view.finish(key(trial), TrialOutcome(**json.loads(result["outcome_json"])))

        def on_trial_recover(self, iteration, trials, trial, **info):
            view.retries += 1

        def on_trial_error(self, iteration, trials, trial, **info):
            view.fail(key(trial))

    return ViewCallback()
