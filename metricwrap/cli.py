"""The ``metricwrap`` command: check | train | eval | plot | schema.

A user's mistake (a :class:`~metricwrap.errors.UserError`) prints one line and exits with
status 2, without a traceback; a bug of ours keeps its traceback.
"""

from __future__ import annotations

import errno
import json
import re
import sys
import warnings
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from .errors import UserError

ANSI = re.compile(r"\x1b\[[0-9;]*m")  # colour and style codes

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Train RL agents from a declared global performance metric (LR4GPM).",
)
console = Console()
err_console = Console(stderr=True)


def _overrides(sets: list[str] | None) -> dict:
    from .loader import parse_override

    return dict(parse_override(s) for s in sets or [])


def _load(path: Path, sets: list[str] | None = None, extra: dict | None = None):
    """The resolved plan of the spec at ``path`` with ``--set`` and ``extra`` applied."""
    from .loader import load_plan

    return load_plan(path, {**_overrides(sets), **(extra or {})})


@app.command()
def check(
    spec: Path = typer.Argument(..., help="the YAML spec"),
    episodes: int = typer.Option(3, help="random-policy episodes to evaluate"),
    seed: int | None = typer.Option(None, help="seed (default: train.seed)"),
    set: list[str] | None = typer.Option(None, "--set", help="override key.path=value"),
):
    """Validate SPEC, print its curvature certificate and ν, ρ on random-policy episodes."""
    from .check import run_check

    loaded = _load(spec, set)
    _print_resolved(loaded)
    _print_code(loaded.spec)
    report = run_check(loaded, episodes=episodes, seed=seed)
    m = report.metric
    console.rule("[bold]metric")
    console.print(f"ν components (D = {m.dim}):", highlight=False)
    for name, comp in m.components.items():
        console.print(f"  {name} = {comp.source}", highlight=False)
    console.print(f"ρ = {m.aggregator.source}", highlight=False)
    console.print(f"curvature of ρ: {report.certificate.describe()}", highlight=False)
    table = Table(
        title=f"uniformly random policy, {len(report.trajectories)} episodes "
        f"({report.env_steps} env steps)"
    )
    table.add_column("episode")
    table.add_column("steps", justify="right")
    for name in m.names:
        table.add_column(name, justify="right")
    for i, (t, nu) in enumerate(zip(report.trajectories, report.nus)):
        table.add_row(str(i), str(t.length), *[f"{v:.6g}" for v in nu])
    table.add_row("mean", "", *[f"{v:.6g}" for v in report.nus.mean(0)], end_section=True)
    console.print(table)
    console.print(f"ρ(mean ν) = {report.rho:.6g}", highlight=False)
    from .budget import estimate
    from .check import describe_reward, metric_warnings

    shaping = loaded.spec.reward.shaping if loaded.reward.shaping is not None else None
    for line in metric_warnings(m, report.nus, shaping):
        console.print(f"warning: {line}", highlight=False, markup=False)
    console.rule("[bold]reward")
    lengths = [t.length for t in report.trajectories]
    for line in describe_reward(loaded, lengths, report.nus):
        console.print(line, highlight=False, markup=False)

    console.rule("[bold]budget")
    for line in estimate(loaded, sum(lengths) / len(lengths)).lines():
        console.print(line, highlight=False, markup=False)


def _print_code(spec) -> None:
    """The trust rule's report: every module whose code this spec runs (metricwrap.trust)."""
    from .trust import report

    lines = report(spec)
    if not lines:
        console.print("this spec runs no code of its own (expressions only)", highlight=False)
        return
    console.print("this spec runs code from:", highlight=False)
    for line in lines:
        console.print(f"  {line}", highlight=False, markup=False)


def _print_resolved(plan) -> None:
    from ruamel.yaml import YAML

    from .check import resolved_config

    y = YAML()
    y.default_flow_style = None
    console.rule(f"[bold]{plan.source.file}[/] (resolved)")
    y.dump(resolved_config(plan.spec), sys.stdout)


@app.command()
def train(
    spec: Path = typer.Argument(..., help="the YAML spec"),
    seed: int | None = typer.Option(None, help="seed (default: train.seed)"),
    steps: int | None = typer.Option(None, help="total env steps (train.total_steps)"),
    out: Path | None = typer.Option(None, help="the run directory"),
    resume: Path | None = typer.Option(None, help="continue this run directory"),
    set: list[str] | None = typer.Option(None, "--set", help="override key.path=value"),
    progress: bool = typer.Option(True, help="live progress display"),
):
    """Train per SPEC; writes a run directory (metrics.csv, TensorBoard, checkpoints, policy)."""
    from .train import train as run_training

    extra = {"train.total_steps": steps} if steps else {}
    if resume is not None:
        loaded = _resume_spec(spec, resume, set, extra)
        run_dir = resume
    else:
        loaded = _load(spec, set, extra)
        run_dir = out
    result = run_training(
        loaded,
        seed=seed if resume is None else loaded.spec.train.seed,
        run_dir=run_dir,
        resume=resume is not None,
        progress=progress,
    )
    console.print(f"run directory: {result.run_dir}", highlight=False)
    console.print(
        f"final metric: {result.final_metric}   env steps: {result.env_steps} "
        f"(+ {result.eval_steps} evaluation steps)",
        highlight=False,
    )
    if result.best:
        console.print(
            f"best metric: {result.best['metric']} at iteration {result.best['iteration']} "
            f"({result.best['env_steps']} env steps; best.pt, metricwrap eval --best)",
            highlight=False,
        )


def _resume_spec(spec: Path, run: Path, sets: list[str] | None, extra: dict):
    """The run's own spec (RUN/spec.yaml, with --set/--steps); the SPEC given must agree
    with it except for the keys a resume may change (the run keeps its own seed)."""
    from .train.rundir import check_resumable, resolved

    stored = run / "spec.yaml"
    if not stored.exists():
        raise UserError(
            f"{run} was never started (it has no spec.yaml: the run stopped before its first "
            f"step); start it again with: metricwrap train {spec} --out {run}"
        )
    loaded = _load(stored, sets, extra)
    given = _load(spec, sets, extra)
    seed = loaded.spec.train.seed
    check_resumable(resolved(loaded.spec, seed), resolved(given.spec, seed), spec, "this spec")
    return loaded


@app.command("eval")
def eval_(
    run: Path = typer.Argument(..., help="a run directory"),
    sets: int = typer.Option(5, help="sets of n_η fresh trajectories"),
    seed: int = typer.Option(12345, help="evaluation seed"),
    metric: Path | None = typer.Option(
        None, help="score on this spec's metric instead of the run's (same env)"
    ),
    best: bool = typer.Option(False, "--best", help="the policy of the run's best evaluation"),
    env: str | None = typer.Option(
        None, "--env", help="evaluate on this env id instead (same observation and action spaces)"
    ),
    set: list[str] | None = typer.Option(
        None, "--set", help="override the run's env settings, env.key.path=value"
    ),
):
    """Evaluate RUN's saved policy on the true metric (on another env with --env / --set)."""
    from .evaluation import evaluate_run

    plan, ev = evaluate_run(run, sets, seed, metric, best, env, _overrides(set))
    if env is not None or set:
        given = [f"--env {env}"] if env is not None else []
        console.print(f"on the run's env with {' '.join(given + (set or []))}", highlight=False)
    console.print(
        f"metric ρ = {ev.score:.6g} ± {ev.stderr:.3g} (s.e. over {sets} sets of "
        f"{plan.metric.set_size} trajectories)",
        highlight=False,
    )
    for name, value in zip(plan.metric.names, ev.nu_mean):
        console.print(f"  mean {name} = {value:.6g}", highlight=False)


@app.command()
def plot(
    runs: list[Path] = typer.Argument(..., help="run directories (seeds are grouped)"),
    out: Path = typer.Option(Path("curves.png"), help="the PNG to write"),
    title: str | None = typer.Option(None),
):
    """Draw learning curves (mean, standard-error and standard-deviation bands) to a PNG."""
    from .plot import plot_runs

    summary = plot_runs(list(runs), out, title)
    for label, s in summary.items():
        console.print(
            f"{label}: final {s['mean']:.4g} ± {s['se']:.3g} (n={s['n']})", highlight=False
        )
    console.print(f"wrote {out}", highlight=False)


@app.command()
def schema(out: Path | None = typer.Option(None, help="write to a file instead of stdout")):
    """Print the JSON Schema of a spec (for editor completion and validation)."""
    from .spec import Spec

    text = json.dumps(Spec.model_json_schema(), indent=2, ensure_ascii=False)
    if out:
        out.write_text(text + "\n")
    else:
        print(text)


# ---- commands contributed by optional parts (each imports its extra only when run) ----------
from .sweep.commands import register as _register_sweep  # noqa: E402 (imports no ray/optuna)

_register_sweep(app)


_DISK_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO}


def _is_usage_error(ex: BaseException) -> bool:
    """A command-line usage error (unknown option, missing argument, ...) of click or of the
    click that typer vendors: recognised by class name, so that this error path imports
    nothing an install may lack (typer ≥ 0.16 no longer depends on click)."""
    return any(c.__name__ == "ClickException" for c in type(ex).__mro__) and hasattr(ex, "show")


def main(argv: list[str] | None = None) -> None:
    """Entry point: runs the app, turning user errors into one line and exit status 2."""
    # plain text: a library's colour codes (gymnasium's logger) are no part of the message
    warnings.formatwarning = lambda msg, cat, *a, **k: f"warning: {ANSI.sub('', str(msg))}\n"
    from rich.text import Text

    try:
        code = app(args=argv, standalone_mode=False)
    except UserError as err:
        # the message is plain text: no rich markup, so "[...]" survives
        err_console.print(Text("error: ", style="red") + Text(str(err)), soft_wrap=True)
        sys.exit(err.exit_code)
    except typer.Exit as ex:
        sys.exit(ex.exit_code)
    except (typer.Abort, KeyboardInterrupt):
        err_console.print("aborted")
        sys.exit(130)
    except OSError as err:
        if err.errno not in _DISK_ERRORS:
            raise
        # the disk, not the spec: one line naming the file (checkpoints are written atomically)
        where = f"{err.filename}: " if err.filename else ""
        err_console.print(
            Text("error: ", style="red") + Text(f"{where}{err.strerror}"), soft_wrap=True
        )
        sys.exit(UserError.exit_code)
    except Exception as ex:
        if not _is_usage_error(ex):
            raise  # a bug of ours: keep the traceback
        ex.show()  # "Usage: ... Error: No such option: --bogus", or the help text
        sys.exit(UserError.exit_code)
    if isinstance(code, int) and code:
        sys.exit(code)  # typer.Exit(code) is returned, not raised, outside standalone mode


if __name__ == "__main__":
    main()
