"""``metricwrap tune``: an Optuna study (TPE) whose training runs execute on Ray.

Optuna is used directly, through ask-and-tell, with its own storage: an SQLite file
``OUT/optuna.db``. The study in that file is the record of the search — every trial's
parameters, state and value, written in a transaction when it happens — so a search stopped by
Ctrl-C or ``kill -9`` resumes by running the same command again: finished trials count toward
``--trials``, and trials left *running* are re-run with the same parameters in the same run
directories (where :func:`.ray_runner.run_trial` resumes their checkpoints). Ray only places
the runs (one task per trial × seed, retried on a crash); it holds no state of the search.

Objective of a trial: the mean over its seeds of the mean of the last ``last`` evaluations of
the spec's metric (``metrics.csv``), maximised. A new study's first trial is the spec's own
values (:func:`.space.spec_point`) where they lie in the space, so the best found is at
least the starting point on the study's seeds; TPE proposes the rest.
"""

from __future__ import annotations

import fcntl
import io
import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import UserError
from ..train.stop import StopRequest
from .grid import Trial
from .ray_runner import TrialView, cluster_cpus, run_trial
from .space import SearchSpace, spec_point
from .summary import DONE, FAILED, INTERRUPTED, TrialOutcome

STUDY = "metricwrap"


@dataclass
class SearchResult:
    outcomes: list[TrialOutcome]
    best_number: int | None = None
    best_value: float | None = None
    best_params: dict[str, Any] = field(default_factory=dict)
    best_file: Path | None = None


def trial_label(number: int) -> str:
    return f"trial{number:04d}"


def run_search(
    spec_text: str,
    spec_file: str,
    space: SearchSpace,
    *,
    trials: int,
    seeds: int,
    out: Path,
    fixed: dict[str, Any] | None = None,
    max_concurrent: int | None = None,
    cpus_per_trial: int = 1,
    max_failures: int = 2,
    last: int = 3,
    sampler_seed: int = 0,
    start_at_spec: bool = True,
    console: Any = None,
    stop: StopRequest | None = None,
) -> SearchResult:
    """Run (or continue) the study in ``out`` until it has ``trials`` finished trials; write
    ``out/best.yaml``. Needs a Ray session (:func:`.ray_runner.ray_session`).

    ``stop`` (the driver's :class:`~metricwrap.train.stop.SweepStop`): once it is asked, no
    trial is proposed, the runs in flight stop at their next checkpoint, and their trials stay
    *running* in the study — a rerun submits them again with the same parameters and run
    directories, where they resume."""
    fixed = fixed or {}
    out.mkdir(parents=True, exist_ok=True)
    with _only_search_in(out):
        return _search(
            spec_text,
            spec_file,
            space,
            trials,
            seeds,
            out,
            fixed,
            max_concurrent,
            cpus_per_trial,
            max_failures,
            last,
            sampler_seed,
            start_at_spec,
            console,
            stop,
        )


@contextmanager
def _only_search_in(out: Path) -> Iterator[None]:
    """One driver per study: trials it finds *running* are then surely left over."""
    with open(out / ".tune.lock", "w") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UserError(f"another metricwrap tune is running in {out}") from None
        yield


def _search(
    spec_text: str,
    spec_file: str,
    space: SearchSpace,
    trials: int,
    seeds: int,
    out: Path,
    fixed: dict[str, Any],
    max_concurrent: int | None,
    cpus_per_trial: int,
    max_failures: int,
    last: int,
    sampler_seed: int,
    start_at_spec: bool,
    console: Any,
    stop: StopRequest | None,
) -> SearchResult:
    import optuna
    import ray

    study = _start_study(out, space, fixed, seeds, sampler_seed)
    if start_at_spec and not study.trials:
        point, why = spec_point(space, spec_text, spec_file, fixed)
        if point is not None:
            queue_start(study, point)
        elif console is not None:
            console.print(f"the spec's own settings are not trial 0: {why}", highlight=False)

    def run_dir(number: int, seed: int) -> str:
        return str(out / trial_label(number) / f"seed{seed}")

    remote = ray.remote(num_cpus=cpus_per_trial, max_retries=max_failures, retry_exceptions=True)(
        run_trial
    )
    in_flight: dict[Any, tuple[int, int]] = {}  # ObjectRef → (trial number, seed)
    results: dict[int, list[TrialOutcome]] = {}
    crashed: dict[tuple[int, int], TrialOutcome] = {}  # outcomes no run directory holds
    view = TrialView(trials * seeds, score="objective")
    concurrency = max_concurrent or max(1, cluster_cpus() // cpus_per_trial)
    flag = None if stop is None or stop.flag is None else str(stop.flag)

    def submit(number: int, params: dict[str, Any]) -> None:
        results[number] = []
        for seed in range(seeds):
            t = Trial(trial_label(number), {**fixed, **params}, seed, run_dir(number, seed))
            in_flight[remote.remote(t, spec_text, spec_file, last, stop_flag=flag)] = (
                number,
                seed,
            )
            view.start(t.key)

    finished_states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.FAIL)
    _show_finished(study, finished_states, view, seeds, run_dir)
    # trials left running by a stopped search: same parameters, same run directories
    for frozen in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        if set(frozen.params) == set(space.params):
            submit(frozen.number, frozen.params)
        else:  # stopped between ask and its last suggest: it never ran
            study.tell(frozen.number, state=optuna.trial.TrialState.FAIL)

    def finished() -> int:
        return len(study.get_trials(deepcopy=False, states=finished_states))

    with view.live(console):
        while True:
            while (
                not (stop and stop.asked())
                and len(in_flight) < concurrency
                and finished() + len(results) < trials
            ):
                trial = study.ask()
                submit(trial.number, space.suggest(trial))
            if not in_flight:
                break
            ready, _ = ray.wait(list(in_flight), num_returns=1)
            number, seed = in_flight.pop(ready[0])
            try:
                outcome = ray.get(ready[0])
            except ray.exceptions.RayError as err:  # crashed max_failures + 1 times
                outcome = TrialOutcome(
                    trial_label(number), seed, run_dir(number, seed), FAILED, error=_last_line(err)
                )
                crashed[(number, seed)] = outcome
            view.finish((trial_label(number), seed), outcome)
            results[number].append(outcome)
            if len(results[number]) == seeds:
                outcomes = results.pop(number)
                if all(o.status != INTERRUPTED for o in outcomes):
                    _tell(study, number, outcomes)  # else it stays running, to resume
    return _result(study, seeds, run_dir, crashed, spec_text, fixed, out)


def _start_study(
    out: Path, space: SearchSpace, fixed: dict[str, Any], seeds: int, sampler_seed: int
) -> Any:
    """The study in ``out`` (new or resumed) with its TPE sampler, checked to be this search."""
    import optuna

    study = open_study(out)
    # constant_liar: runs in flight count as bad guesses, so parallel asks spread out. The
    # seed moves on by the trials already in the study, so a resumed search does not draw
    # its first proposals again.
    study.sampler = optuna.samplers.TPESampler(
        seed=sampler_seed + len(study.trials), constant_liar=True
    )
    _check_same_search(study, space, fixed, seeds, out)
    return study


def _show_finished(study: Any, states: tuple, view: TrialView, seeds: int, run_dir: Any) -> None:
    """The trials a resumed search has already finished, shown as done."""
    for frozen in study.get_trials(deepcopy=False):
        if frozen.state in states:
            for seed in range(seeds):
                view.finish(
                    (trial_label(frozen.number), seed),
                    TrialOutcome.load(run_dir(frozen.number, seed))
                    or TrialOutcome(trial_label(frozen.number), seed, "", FAILED),
                )


def open_study(out: Path) -> Any:
    """The Optuna study of the search in ``out`` (``optuna.db``), created where there is none."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna.create_study(
        study_name=STUDY,
        storage=f"sqlite:///{(out / 'optuna.db').resolve()}",
        direction="maximize",
        load_if_exists=True,
    )


def queue_start(study: Any, point: dict[str, Any]) -> None:
    """Queue ``point``, the spec's own values, as the study's next trial (marked ``origin:
    spec``), unless the study holds such a trial already."""
    if not any(t.user_attrs.get("origin") == "spec" for t in study.trials):
        study.enqueue_trial(point, user_attrs={"origin": "spec"})


def _tell(study: Any, number: int, outcomes: list[TrialOutcome]) -> None:
    import optuna

    values = [o.objective for o in outcomes]
    if all(o.status == DONE for o in outcomes) and all(v is not None for v in values):
        study.tell(number, sum(values) / len(values))  # the mean over seeds of the objective
    else:
        study.tell(number, state=optuna.trial.TrialState.FAIL)


def _check_same_search(
    study: Any, space: SearchSpace, fixed: dict[str, Any], seeds: int, out: Path
) -> None:
    """A study resumes only with the search it was started with."""
    key = json.dumps(
        {"space": space.model_dump(mode="json"), "fixed": fixed, "seeds": seeds}, sort_keys=True
    )
    previous = study.user_attrs.get("search")
    if previous is None:
        study.set_user_attr("search", key)
    elif previous != key:
        raise UserError(
            f"{out / 'optuna.db'} holds a study with another search space, --set "
            f"or --seeds: choose another --out to start a new search"
        )


def _result(
    study: Any,
    seeds: int,
    run_dir: Any,
    crashed: dict[tuple[int, int], TrialOutcome],
    spec_text: str,
    fixed: dict[str, Any],
    out: Path,
) -> SearchResult:
    import optuna

    outcomes = []
    for frozen in study.get_trials(deepcopy=False):
        for seed in range(seeds):
            outcome = crashed.get((frozen.number, seed)) or TrialOutcome.load(
                run_dir(frozen.number, seed)
            )
            if outcome is None:
                running = frozen.state.name == "RUNNING"
                outcome = TrialOutcome(
                    trial_label(frozen.number),
                    seed,
                    run_dir(frozen.number, seed),
                    INTERRUPTED if running else FAILED,
                    frozen.params,
                    error="interrupted" if running else "crashed",
                )
            outcomes.append(outcome)
    done = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if not done:
        return SearchResult(outcomes)
    best = max(done, key=lambda t: t.value)
    best_file = write_best_spec(
        spec_text,
        {**fixed, **best.params},
        out / "best.yaml",
        f"best of {len(done)} trials of {out / 'optuna.db'}: trial "
        f"{best.number}, objective {best.value:.6g}",
    )
    return SearchResult(outcomes, best.number, best.value, dict(best.params), best_file)


def write_best_spec(spec_text: str, overrides: dict[str, Any], path: Path, note: str) -> Path:
    """The spec with the best values set in place (its comments kept), ready for
    ``metricwrap train``."""
    from ..loader import apply_overrides, yaml_rt

    y = yaml_rt()
    doc = y.load(spec_text)
    apply_overrides(doc, overrides)
    doc.yaml_set_start_comment(
        f"{note}\nset by metricwrap tune: " + ", ".join(f"{k}={v!r}" for k, v in overrides.items())
    )
    buf = io.StringIO()
    y.dump(doc, buf)
    path.write_text(buf.getvalue())
    return path


def _last_line(error: BaseException) -> str:
    lines = [ln for ln in str(error).strip().splitlines() if ln.strip()]
    return lines[-1] if lines else type(error).__name__
