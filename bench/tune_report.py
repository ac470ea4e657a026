"""The fair searches' shared pieces (bench/iroko_tune.py, bench/driving_tune.py): running
their `metricwrap tune` studies side by side, and the table of one study (every trial's searched
values, objective, final evaluation and peak, best first, and the trials stopped before their
end).

    >>> from pathlib import Path
    >>> study_table(Path("/nonexistent"), "space.yaml", "a study")
    []
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from bench.compare import ROOT, curve, env_steps
from bench.reproduce import record_start

FIXED = ("train.total_steps", "train.eval_every", "train.method")


def add_spec_trial(out: Path, point: dict) -> None:
    """Queue ``point`` (the spec's own values) in the study at ``out`` unless it has one: a study
    begun before `metricwrap tune` ran the spec first gets it as its next trial, and a new one
    where the spec leaves a searched value to a default (an env's ``omega``) gets it with that
    default."""
    from metricwrap.sweep.tune import open_study, queue_start

    out.mkdir(parents=True, exist_ok=True)
    queue_start(open_study(out), point)


def tune_command(
    spec: str, space: str, trials: int, cpus: int, out: Path, sets: tuple[str, ...]
) -> list[str]:
    """The `metricwrap tune` command of one study: ``trials`` trials, ``cpus`` at once.

    >>> " ".join(tune_command("s.yaml", "sp.yaml", 3, 1, Path("/o"), ("a=1",))[1:])
    'tune s.yaml --space sp.yaml --trials 3 --max-concurrent 1 --num-cpus 1 --out /o --set a=1'
    """
    return [
        str(ROOT / ".venv/bin/metricwrap"),
        "tune",
        spec,
        "--space",
        space,
        "--trials",
        str(trials),
        "--max-concurrent",
        str(cpus),
        "--num-cpus",
        str(cpus),
        "--out",
        str(out),
        *(a for s in sets for a in ("--set", s)),
    ]


def run_side_by_side(commands: dict[Path, list[str]]) -> None:
    """Run one `metricwrap tune` command per study folder at once (each on its share of the
    cores, so a stopped search leaves the studies with about as many trials each); provenance
    in each folder, output in its ``tune.log``."""
    procs = []
    for out, cmd in commands.items():
        record_start(out, cmd)
        with open(out / "tune.log", "a") as log:  # the child keeps its own descriptor
            procs.append(
                (out, subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT))
            )
        print(f"{out.relative_to(ROOT)}: {' '.join(cmd[1:4])} … (log: tune.log)")
    failed = [out for out, proc in procs if proc.wait() != 0]
    if failed:
        raise SystemExit(f"a search stopped with an error: see {failed[0] / 'tune.log'}")


def trials(folder: Path) -> list[dict]:
    """Every finished trial's outcome (``trial*/seed*/outcome.json``), best objective first,
    with its ``trial`` name and evaluation ``curve``."""
    rows = []
    for outcome in sorted(folder.glob("trial*/seed*/outcome.json")):
        o = json.loads(outcome.read_text())
        o["trial"] = outcome.parent.parent.name
        o["curve"] = curve(outcome.parent)
        rows.append(o)
    return sorted(rows, key=lambda o: -(o["objective"] if o["objective"] is not None else -1e9))


def stopped(folder: Path) -> list[str]:
    """Trials begun and not finished (no outcome), with the env steps each had reached."""
    out = []
    for run in sorted(folder.glob("trial*/seed*")):
        if (run / "outcome.json").exists() or not (run / "metrics.csv").exists():
            continue
        try:
            out.append(f"{run.parent.name} ({env_steps(run):,} env steps)")
        except (IndexError, KeyError, ValueError):  # stopped before its first logged iteration
            out.append(run.parent.name)
    return out


def _provenance(folder: Path) -> str:
    """' Run at <commit> (<first date>), …' from the study's ``provenance.jsonl``, or ''."""
    path = folder / "provenance.jsonl"
    if not path.exists():
        return ""
    first: dict[str, str] = {}
    for line in path.read_text().splitlines():
        if line.strip():
            entry = json.loads(line)
            first.setdefault(entry["commit"], entry["date"])
    runs = ", ".join(f"{commit} ({date})" for commit, date in first.items())
    return f" Run at {runs}: each command in `provenance.jsonl`."


def _param(name: str) -> str:
    return name.rsplit(".", 1)[-1]


def _value(v: object) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def study_table(
    folder: Path,
    space: str,
    title: str,
    fixed: tuple[str, ...] = FIXED,
    start: dict | None = None,
) -> list[str]:
    """Markdown: the study's trials (one seed each) with the values searched (every override
    not in ``fixed``), best objective first; [] where no trial has finished. The trial at
    ``start`` (the spec's own values, :func:`metricwrap.sweep.space.spec_point`) is named so."""
    rows = trials(folder)
    if not rows:
        return []
    params = [k for k in rows[0]["overrides"] if k not in fixed]
    files = "optuna.db, best.yaml" if (folder / "best.yaml").exists() else "optuna.db"
    where = folder.relative_to(ROOT) if folder.is_relative_to(ROOT) else folder
    first = rows[0]["overrides"]
    lines = [
        f"## {title}",
        "",
        f"Space `{space}`, study `{where}` ({files}); {len(rows)} trials, one seed (0) each, "
        f"{first.get('train.total_steps', 0):,} env steps, an evaluation every "
        f"{first.get('train.eval_every', 0):,}. Objective: the mean of the last 3 evaluations."
        + _provenance(folder),
        "",
        "| trial | "
        + " | ".join(_param(p) for p in params)
        + " | objective | final | peak (at steps) |",
        "|---|" + "---:|" * (len(params) + 3),
    ]
    for o in rows:
        if o["status"] != "done":
            lines.append(f"| {o['trial']} | {o['status']}: {o.get('error')} |")
            continue
        peak_step, peak = max(o["curve"], key=lambda c: c[1])
        values = " | ".join(_value(o["overrides"][p]) for p in params)
        own = start and all(o["overrides"].get(p) == v for p, v in start.items())
        name = f"{o['trial']} (the spec)" if own else o["trial"]
        lines.append(
            f"| {name} | {values} | {o['objective']:.4f} | {o['final']:.4f} "
            f"| {peak:.4f} ({peak_step:,}) |"
        )
    if gone := stopped(folder):
        lines += ["", "Stopped before they finished, not in the table: " + ", ".join(gone) + "."]
    return lines + [""]
