"""The ``metricwrap sweep`` and ``metricwrap tune`` commands, added to the CLI by
:func:`register`. Ray and Optuna are imported only when a command runs; without the extra
the command says how to install it (one line, exit status 2)."""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.text import Text

from ..errors import SpecError, UserError

console = Console()

EXTRA_HINT = "pip install 'metricwrap[sweep]'"


def register(app: typer.Typer) -> None:
    """Add ``sweep`` and ``tune`` to the ``metricwrap`` app (imports neither Ray nor Optuna)."""
    app.command("sweep")(sweep)
    app.command("tune")(tune)


def require_extra(command: str, modules: tuple[str, ...]) -> None:
    """Exit with status 2 and one line naming the extra when Ray or Optuna is missing."""
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError:
            # printed here, not raised as a UserError: the CLI prints those as rich markup,
            # which would swallow the "[sweep]" of the hint
            Console(stderr=True).print(
                Text.assemble(
                    ("error:", "red"),
                    f" metricwrap {command} needs "
                    f"{name.split('.')[0]}, which is not installed: {EXTRA_HINT}",
                ),
                soft_wrap=True,
            )
            sys.exit(UserError.exit_code)


def _read(path: Path, what: str = "spec") -> str:
    from ..document import read_text

    return read_text(path, what)


def _grid(sets: list[str] | None) -> dict[str, list[Any]]:
    from .grid import parse_grid_override

    grid: dict[str, list[Any]] = {}
    for text in sets or []:
        key, values = parse_grid_override(text)
        if key in grid:
            raise UserError(f"--set {key} is given twice: list its values once, {key}=v1,v2,...")
        grid[key] = values
    return grid


def _validate(grid: Any, text: str, file: str) -> tuple[dict[str, Any], dict[str, str]]:
    """Every configuration's spec, loaded once by the driver, and the messages of those the
    spec rejects (reported in the summary and never scheduled); all rejected is an error."""
    from ..loader import load_spec_text
    from .grid import configurations

    rejected: dict[str, str] = {}
    resolved: dict[str, Any] = {}
    for config in configurations(grid):
        try:
            resolved[config.label] = load_spec_text(text, file, config.overrides)
        except SpecError as err:
            rejected[config.label] = str(err)
    if rejected and len(rejected) == len(configurations(grid)):
        raise UserError(next(iter(rejected.values())))
    return resolved, rejected


def sweep(
    spec: Path = typer.Argument(..., help="the YAML spec"),
    seeds: int = typer.Option(3, min=1, help="seeds per configuration (0 … N−1)"),
    set: list[str] | None = typer.Option(
        None, "--set", help="key.path=v1,v2,...: one grid axis (repeat for a product)"
    ),
    address: str | None = typer.Option(
        None, help="join a Ray cluster (HOST:6379 or 'auto'); default: Ray on this machine"
    ),
    max_concurrent: int | None = typer.Option(
        None, min=1, help="trials at once (default: the cluster's cores)"
    ),
    num_cpus: int | None = typer.Option(None, min=1, help="cores of a local Ray (default: all)"),
    out: Path | None = typer.Option(None, help="sweep folder (default: sweeps/<spec>)"),
    resume: bool = typer.Option(
        False, help="continue the sweep in OUT: finished trials are kept, interrupted ones resume"
    ),
    max_failures: int = typer.Option(2, min=0, help="retries of a crashed trial"),
    last: int = typer.Option(3, min=1, help="evaluations averaged for the objective"),
):
    """Run SPEC over a grid of --set values × seeds on Ray Tune; summarise per configuration."""
    require_extra("sweep", ("ray.tune",))
    from ..train.rundir import resolved as resolved_doc
    from ..train.stop import SweepStop
    from .grid import expand_grid
    from .ray_runner import STOP_FLAG, ray_session, run_sweep
    from .summary import FAILED, INTERRUPTED, TrialOutcome

    text = _read(spec)
    # absolute: Ray Tune runs each trial in its own working directory
    out = (out or Path("sweeps") / spec.stem).resolve()
    grid = _grid(set)
    trials = expand_grid(grid, range(seeds), out)
    if not resume and any((Path(t.run_dir) / "metrics.csv").exists() for t in trials):
        raise UserError(
            f"{out} already holds trials of a sweep: pass --resume to continue it, "
            f"or choose another --out"
        )
    resolved, rejected = _validate(grid, text, str(spec))
    threads = next(reversed(resolved.values())).train.torch_threads if resolved else 1
    if resume:
        _check_same_trials(trials, resolved)
    runnable = [t for t in trials if t.label not in rejected]
    console.print(
        f"sweep: {len(trials)} trials ({len(trials) // seeds} configurations × "
        f"{seeds} seeds) → {out}",
        highlight=False,
    )
    # after ray.init, whose own SIGTERM handler would exit the driver at once
    with ray_session(address, num_cpus), SweepStop(out / STOP_FLAG) as stop:
        ran = {
            o.run_dir: o
            for o in run_sweep(
                runnable,
                text,
                str(spec),
                out,
                max_concurrent=max_concurrent,
                cpus_per_trial=threads,
                max_failures=max_failures,
                last=last,
                console=console,
                expected={label: resolved_doc(s, 0) for label, s in resolved.items()},
            )
        }
    outcomes = [
        ran.get(t.run_dir)
        or TrialOutcome(t.label, t.seed, t.run_dir, FAILED, t.overrides, error=rejected[t.label])
        for t in trials
    ]
    _report(outcomes, out, "sweep", last)
    unfinished = sum(o.status == INTERRUPTED for o in outcomes)
    if unfinished:
        why = f"stopped by {stop.name}: " if stop.signum else ""
        console.print(
            f"{why}{unfinished} trials did not finish, each at its last checkpoint: run the "
            "same command with --resume to continue them",
            highlight=False,
        )
        sys.exit(128 + (stop.signum or 2))  # as an interrupted command: 130, 143


def _check_same_trials(trials: list[Any], resolved: dict[str, Any]) -> None:
    """Refuse to resume into trials that finished under other settings: another ``--set
    train.total_steps=...``, an edited spec file, or a metricwrap whose defaults differ —
    keeping them would mix two experiments in one summary. The finished run's resolved
    ``spec.yaml`` is compared key by key with this sweep's resolved spec of its configuration
    (``resolved``, by label; rejected configurations are absent), every key but ``train.seed``
    (each trial's own) and ``train.out``, so an explicit default matches its omission. A key the
    finished run lacks (it ran before the field existed) reads as what the code did before it
    (:data:`~metricwrap.train.rundir.ABSENT_MEANS`), else as a difference: a sweep once mixed
    seeds with and without the reward fit so, when ``reward.decompose`` arrived defaulting to
    ``auto``."""
    from ..train.rundir import changed_settings, recorded_spec
    from ..train.rundir import resolved as resolved_doc
    from .summary import TrialOutcome

    def show(value: Any) -> str:
        return "(absent)" if value is None else json.dumps(value, default=str)

    for t in trials:
        previous = TrialOutcome.load(t.run_dir)
        ran = Path(t.run_dir) / "spec.yaml"
        if previous is None or not ran.exists() or t.label not in resolved:
            continue
        changed = changed_settings(
            recorded_spec(ran.parent), resolved_doc(resolved[t.label], t.seed)
        )
        if changed:
            keys = ", ".join(k for k, _, _ in changed[:6]) + (", ..." if len(changed) > 6 else "")
            first = "; ".join(f"{k}: {show(a)} → {show(b)}" for k, a, b in changed[:3])
            raise UserError(
                f"{t.run_dir} was run with --set {_show_overrides(previous.overrides)}; this "
                f"sweep asks for {_show_overrides(t.overrides)} ({keys} differ: {first}): "
                f"resume with the same settings, or choose another --out"
            )


def _show_overrides(overrides: dict[str, Any]) -> str:
    return " ".join(f"{k}={v}" for k, v in overrides.items()) or "(none)"


def tune(
    spec: Path = typer.Argument(..., help="the YAML spec"),
    space: Path = typer.Option(..., help="the search-space YAML file"),
    trials: int = typer.Option(20, min=1, help="trials in the study (a rerun completes it)"),
    seeds: int = typer.Option(1, min=1, help="seeds per trial; the objective is their mean"),
    set: list[str] | None = typer.Option(None, "--set", help="fixed override key.path=value"),
    address: str | None = typer.Option(
        None, help="join a Ray cluster (HOST:6379 or 'auto'); default: Ray on this machine"
    ),
    max_concurrent: int | None = typer.Option(
        None, min=1, help="training runs at once (default: the cluster's cores)"
    ),
    num_cpus: int | None = typer.Option(None, min=1, help="cores of a local Ray (default: all)"),
    out: Path | None = typer.Option(None, help="study folder (default: tune/<spec>)"),
    max_failures: int = typer.Option(2, min=0, help="retries of a crashed run"),
    last: int = typer.Option(3, min=1, help="evaluations averaged for the objective"),
    sampler_seed: int = typer.Option(0, help="seed of Optuna's TPE sampler"),
    start_at_spec: bool = typer.Option(
        True, help="a new study's first trial is the spec's own values (where in the space)"
    ),
):
    """Search SPEC's hyperparameters over SPACE with Optuna (TPE), each run on Ray; writes the
    best configuration to OUT/best.yaml."""
    require_extra("tune", ("ray", "optuna"))
    from ..loader import load_spec_text, parse_override
    from ..train.stop import SweepStop
    from .ray_runner import STOP_FLAG, ray_session
    from .space import check_against_spec, load_space
    from .tune import run_search

    text = _read(spec)
    out = (out or Path("tune") / spec.stem).resolve()
    fixed = dict(parse_override(s) for s in set or [])
    threads = load_spec_text(text, str(spec), fixed).train.torch_threads
    search_space = load_space(space)
    check_against_spec(search_space, text, str(spec), fixed)
    with ray_session(address, num_cpus), SweepStop(out / STOP_FLAG) as stop:
        result = run_search(
            text,
            str(spec),
            search_space,
            trials=trials,
            seeds=seeds,
            out=out,
            fixed=fixed,
            max_concurrent=max_concurrent,
            cpus_per_trial=threads,
            max_failures=max_failures,
            last=last,
            sampler_seed=sampler_seed,
            start_at_spec=start_at_spec,
            console=console,
            stop=stop,
        )
    _report(result.outcomes, out, "tune", last)
    if stop.signum:
        console.print(
            f"stopped by {stop.name}: the runs in flight stopped at their last checkpoint; "
            "run the same command to continue the study",
            highlight=False,
        )
        sys.exit(128 + stop.signum)
    if result.best_file is None:
        raise UserError(f"no trial of {out} completed: see {out / 'summary.csv'} for the errors")
    over = f"{seeds} seed{'s' * (seeds > 1)}"
    console.print(
        f"best trial {result.best_number}: objective {result.best_value:.6g} "
        f"(mean of the last {last} evaluations, over {over})",
        highlight=False,
    )
    for key, value in result.best_params.items():
        console.print(f"  {key} = {value!r}", highlight=False)
    console.print(
        f"wrote {result.best_file}  (metricwrap train {result.best_file})", highlight=False
    )


def _report(outcomes: list, out: Path, title: str, last: int) -> None:
    from .summary import plot_curves, print_summary, summarize, write_summary

    rows = summarize(outcomes)
    print_summary(rows, console, title, last)
    csv_path, json_path = write_summary(rows, outcomes, out)
    curves = plot_curves(outcomes, out / "curves.png", title=f"{title}: {out}")
    console.print(
        f"wrote {csv_path}, {json_path}" + (f", {curves}" if curves else ""), highlight=False
    )
