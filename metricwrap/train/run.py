"""``train(spec, seed, run_dir)``: one training run with its run directory, checkpoints,
progress display and resume.

A run stopped by an error of the user's data (a :class:`RunError`), Ctrl-C or ``kill -9``
leaves its last good checkpoint and a readable log; ``resume=True`` continues it.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..budget import EvalSchedule, estimate
from ..check import preflight
from ..data.runner import METHOD_PHASES
from ..errors import RunError, UserError
from ..loader import load_plan, resolve
from ..plan import Plan
from ..spec import Spec
from . import checkpoint
from .loop import Trainer
from .report import RunReport
from .rundir import MetricsLog, RunDir
from .software import describe, software
from .stop import Stopped, StopRequest

#: the columns every run has, first; after them each ν component, then every key the method and
#: backend return (new keys add columns as they appear: see MetricsLog)
BASE_COLUMNS = [
    "iteration",
    "env_steps",
    "eval_steps",
    "total_steps",
    "wall_time",
    "fps",
    "metric",
    "metric_se",
] + [f"steps/{p}" for p in METHOD_PHASES]


@dataclass
class RunResult:
    """A finished run: its directory, its last evaluation's metric, its env steps (every step
    the method used) and evaluation steps, and the final policy as ``act(obs)`` — one
    observation ``(obs_dim,)`` or a batch ``(N, obs_dim)`` → env-ready actions (sampled, as the
    evaluations sample them; ``deterministic=True`` for the mode)."""

    run_dir: Path
    final_metric: float | None
    env_steps: int
    eval_steps: int
    act: Callable[..., np.ndarray] | None = field(default=None, repr=False)
    best: dict[str, float] = field(default_factory=dict)  # best.pt's metric and iteration

    def records(self) -> list[dict[str, float | None]]:
        """metrics.csv as one dict a row, every value a number (None where a row has none)."""
        with open(self.run_dir / "metrics.csv") as fh:
            return [
                {k: float(v) if v not in ("", None) else None for k, v in row.items()}
                for row in csv.DictReader(fh)
            ]


def columns(trainer: Trainer) -> list[str]:
    return BASE_COLUMNS + [f"nu/{n}" for n in trainer.metric.names]


def train(
    spec: Spec | Plan | str | Path,
    seed: int | None = None,
    run_dir: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
    stop_flag: str | Path | None = None,
    **overrides: Any,
) -> RunResult:
    """Train per ``spec`` — a spec file, its loaded plan, or a spec built in code (resolved
    here) — as ``metricwrap train`` does (also as ``metricwrap.train(...)``); a plain function
    of (spec, seed, run directory) for sweep engines. ``overrides`` set fields of a spec file,
    ``__`` for the dot: ``train__total_steps=3000`` is ``--set train.total_steps=3000``.
    ``stop_flag``: a file whose appearance stops the run as SIGTERM does (:mod:`.stop`; a
    sweep's trials, which get no signals).

    Example (a tiny run):
        >>> import tempfile, metricwrap
        >>> run = metricwrap.train("specs/tiny.yaml", run_dir=tempfile.mkdtemp(),
        ...                        progress=False, train__total_steps=600)
        >>> run.env_steps >= 600, run.records()[-1]["env_steps"] == run.env_steps
        (True, True)
        >>> run.act([0.0, 0.0, 0.0, 0.0]) in (0, 1)  # CartPole: one observation, one action
        True
    """
    plan = _plan_of(spec, overrides)
    spec = plan.spec
    seed = spec.train.seed if seed is None else seed
    torch.set_num_threads(spec.train.torch_threads)
    if not resume:  # check's validation, located in the spec, before any directory is made
        preflight(plan)
    rd = RunDir(run_dir or RunDir.default_path(spec, seed, plan.source.file))
    # lock; on resume compare the spec and load the newest good checkpoint; on a fresh
    # start write spec.yaml and run.json now, before the trainer is built (rundir.py)
    state = rd.begin(spec, seed, resume)
    if state is not None:
        seed = state["seed"]  # a resumed run keeps its own seed whatever the caller passes
    try:
        trainer = Trainer(plan, seed)
        log = MetricsLog(rd.metrics_file, columns(trainer))
    except BaseException:
        rd.close()  # releases the directory's lock
        raise
    if state is not None:
        trainer.load_state_dict(state)
        log.truncate_after(trainer.iteration)
        rd.log(f"resumed at iteration {trainer.iteration}, {trainer.counter.method} env steps")
        rd.log(f"code: {describe(software())}")
        tb = rd.tensorboard(purge_step=trainer.counter.method)
    else:
        rd.log(
            f"start: method={spec.train.method} seed={seed} total_steps={spec.train.total_steps}"
        )
        rd.log(f"code: {describe(software())}")
        tb = rd.tensorboard()
    try:
        with StopRequest(flag=stop_flag) as stop:
            _loop(trainer, rd, log, tb, progress, stop)
    except Stopped as err:
        rd.log(f"stopped: {err}")
        raise
    except RunError as err:
        last = _last_checkpoint(rd)
        rd.log(f"stopped: {err} ({last})")
        raise RunError(f"{err} — the run stopped; {last}") from None
    except KeyboardInterrupt:
        rd.log("interrupted; resume with --resume")
        raise
    finally:
        rd.close()
        trainer.close()
    checkpoint.save_atomic(trainer.policy_state(), rd.policy_file, keep_previous=False)
    final, best = trainer.last_eval.get("metric"), trainer.best
    rd.log(
        f"done: metric={final} env_steps={trainer.counter.method} "
        f"eval_steps={trainer.counter['eval']} best={best.get('metric')} (best.pt, iteration "
        f"{best.get('iteration')})"
    )
    c = trainer.counter
    return RunResult(rd.path, final, c.method, c["eval"], trainer.agent.act, dict(best))


def _plan_of(spec: Spec | Plan | str | Path, overrides: dict[str, Any]) -> Plan:
    if isinstance(spec, (str, Path)):
        return load_plan(spec, {k.replace("__", "."): v for k, v in overrides.items()})
    if overrides:
        raise TypeError(
            f"overrides ({', '.join(overrides)}) set fields of a spec file; for a spec "
            "already loaded, load it again with them (metricwrap.load_plan(path, {...}))"
        )
    return spec if isinstance(spec, Plan) else resolve(spec)  # a spec built in code


def _last_checkpoint(rd: RunDir) -> str:
    """Where a stopped run can resume from — only a checkpoint that exists and verifies."""
    try:
        state, used, _ = checkpoint.load_latest(rd.checkpoint_file)
    except RunError:
        return f"no checkpoint was written yet: start again with --out {rd.path}"
    return (
        f"its last good checkpoint is {used} (iteration {state['iteration']}; "
        f"resume with --resume {rd.path})"
    )


def _loop(
    trainer: Trainer, rd: RunDir, log: MetricsLog, tb: Any, show: bool, stop: StopRequest
) -> None:
    """The outer iterations of a run under a progress bar (on a terminal; elsewhere one line
    per evaluation, :mod:`.report`)."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    spec, console = trainer.spec, Console()
    report = RunReport(rd, console, show)
    columns_ = [
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("steps  metric {task.fields[metric]}  {task.fields[fps]} steps/s"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
    ]
    live = show and not report.plain
    with Progress(*columns_, console=console, disable=not live, transient=False) as bar:
        total = spec.train.total_steps
        task = bar.add_task(
            f"{spec.name or 'run'} {spec.train.method}",
            total=total,
            completed=min(trainer.counter.method, total),
            metric=_fmt(trainer.last_eval.get("metric")),
            fps="-",
        )

        def shown(fps: float) -> None:
            metric = _fmt(trainer.last_eval.get("metric"))
            done = min(trainer.counter.method, total)
            bar.update(task, completed=done, metric=metric, fps=f"{fps:,.0f}")

        _Loop(trainer, rd, log, tb, report, stop).run(shown)


class _Loop:
    """One run's loop: the trainer, where it writes (the run directory, metrics.csv,
    TensorBoard, the report), when it evaluates (:class:`EvalSchedule`), the stop request."""

    def __init__(
        self,
        trainer: Trainer,
        rd: RunDir,
        log: MetricsLog,
        tb: Any,
        report: RunReport,
        stop: StopRequest,
    ):
        self.trainer, self.rd, self.log, self.tb = trainer, rd, log, tb
        self.report, self.stop = report, stop
        self.schedule = EvalSchedule.of(trainer.spec)
        self.write_time = 0.0  # the last row's and checkpoint's writing (time/write)

    def run(self, shown: Any) -> None:
        t, spec = self.trainer, self.trainer.spec
        total = spec.train.total_steps
        if t.iteration == 0:
            t0 = time.perf_counter()
            t.start()
            fill = time.perf_counter() - t0
            t.wall += fill  # the random fill's steps are the run's; so is its time
            for line in estimate(t.plan, t.method.episode_length()).lines():
                self.report.say(line)
            self.evaluate({"time/random_fill": fill}, 0.0, final=False)
            t.next_eval = self.schedule.every
            self.save()
        while t.counter.method < total:
            t0, steps0 = time.perf_counter(), t.counter.total
            stats = t.iterate()
            dt = time.perf_counter() - t0
            fps = (t.counter.total - steps0) / max(dt, 1e-9)
            t.wall += dt
            done = t.counter.method >= total
            self.report.iteration(stats)
            beta = stats.get("reward/shaping")
            if beta is not None:  # LR4GPM's exploration shaping is on (reward.shaping)
                self.report.shaping_started(spec)
                if beta < 1:
                    self.report.shaping_fades(t.method.shaping.moved_at)
            if t.counter.method >= t.next_eval or done:
                self.evaluate(stats, fps, final=done)
                while t.next_eval <= t.counter.method:
                    t.next_eval += self.schedule.every
            else:
                self.row(stats, fps, evaluated=False)
            asked = self.stop.asked()
            if t.iteration % spec.train.checkpoint_every == 0 or done or asked:
                self.save()
            if asked and not done:
                raise Stopped(
                    asked,
                    f"stopped by {self.stop.name} at iteration {t.iteration} "
                    f"({t.counter.method:,} env steps), its checkpoint saved: continue "
                    f"with metricwrap train {t.plan.source.file} --resume {self.rd.path}",
                )
            shown(fps)

    def evaluate(self, stats: dict, fps: float, final: bool) -> None:
        """An evaluation on as many sets as the schedule gives (none: the row without a
        metric); a new best keeps its policy in best.pt."""
        t, c = self.trainer, self.trainer.counter
        sets = self.schedule.sets(c["eval"], c.method, t.episode_length(), final)
        if not sets:
            self.row(stats, fps, evaluated=False)
            return
        t0 = time.perf_counter()
        t.evaluate(sets)
        t.wall += time.perf_counter() - t0
        self.row({**stats, "time/eval": time.perf_counter() - t0}, fps, evaluated=True)
        self.report.evaluation(t)
        if t.note_best():  # the peak stays reachable whatever the run does after it
            best = {**t.policy_state(), "best": t.best}
            checkpoint.save_atomic(best, self.rd.best_file, keep_previous=False)

    def row(self, stats: dict, fps: float, evaluated: bool) -> None:
        """One row of metrics.csv and TensorBoard: steps by phase, the evaluation, the stats."""
        t, c = self.trainer, self.trainer.counter
        row: dict[str, Any] = {
            "iteration": t.iteration,
            "env_steps": c.method,
            "eval_steps": c["eval"],
            "total_steps": c.total,
            "wall_time": round(t.wall, 3),
            "fps": round(fps, 1),
        }
        row.update({f"steps/{p}": c[p] for p in METHOD_PHASES})
        if evaluated:
            row.update(t.last_eval)
        row.update(stats)
        if t.iteration:  # what writing the previous row and checkpoint cost (a run's growth)
            row["time/write"] = round(self.write_time, 6)
        t0 = time.perf_counter()
        self.log.append(row)
        for key, value in row.items():
            if key not in ("iteration",) and isinstance(value, (int, float)):
                self.tb.add_scalar(key, value, c.method)
        self.tb.flush()
        self.write_time = time.perf_counter() - t0

    def save(self) -> None:
        t0 = time.perf_counter()
        checkpoint.save_atomic(self.trainer.state_dict(), self.rd.checkpoint_file)
        self.write_time += time.perf_counter() - t0


def _fmt(v: Any) -> str:
    return "-" if v is None else f"{v:.4g}"


__all__ = ["RunResult", "UserError", "train"]
