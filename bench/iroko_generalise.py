"""`make run`'s policy on what it was not trained on: Iroko's other traffic patterns (fluid
env), the dumbbell, and the Linux network stack (`metricwrap/IrokoEmu-v0`) — beside AIMD and
DCTCP on each, on the run's own metric.

    .venv/bin/metricwrap train specs/iroko.yaml --out bench/runs/iroko_generalise/seed0
    .venv/bin/python -m bench.iroko_generalise            # as root for the emulation part

Every evaluation is ``metricwrap eval RUN --set env.kwargs.traffic=P`` (or ``--env
metricwrap/IrokoEmu-v0``) in code: :func:`metricwrap.evaluation.evaluate_run` with the run's
spec changed only there, and the controllers on the same envs, seeds and protocol. Fluid:
``--sets`` sets of n_η = 10 fresh episodes at evaluation seed 12345 (the spec's protocol);
emulation: ``--emu-sets`` sets (real time: 10 s an episode), with the fluid env at the same
sets beside it; ``marking``: AIMD and DCTCP at each marking threshold K on the trained traffic.
Writes ``bench/results/iroko_generalisation.md``; each part's numbers, commit and date are
kept in ``RUN/../generalise_<part>.json`` so that ``--parts`` reruns one part alone.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from bench.compare import ROOT
from bench.iroko_compare import ControllerPolicy
from bench.provenance import git_commit, machine
from metricwrap.data.collection import evaluate
from metricwrap.data.runner import EnvRunner, StepCounter
from metricwrap.envs import make_vector_env
from metricwrap.envs.iroko import AIMDController, DCTCPController
from metricwrap.errors import UserError
from metricwrap.evaluation import evaluate_run
from metricwrap.loader import load_plan

RUN = ROOT / "bench/runs/iroko_generalise/seed0"
OUT = ROOT / "bench/results/iroko_generalisation.md"
SEED = 12345  # `metricwrap eval`'s default evaluation seed
TRAINED = "stag_prob_0_2_3"
# Iroko's fat-tree traffic files (dc_gym/inputs/fat_tree), in this package's names
PATTERNS = [
    *(f"stag_prob_{v}_{e}_3" for e in (2, 5) for v in (0, 1, 2)),
    *(f"stride{k}" for k in (1, 2, 4, 8)),
    *(f"random{v}" for v in (0, 1, 2)),
    *(f"random{v}_bij" for v in (0, 1, 2)),
    *(f"random_{m}_flows" for m in (2, 3, 4)),
    "hotspot",
    "all_to_all",
]
CONTROLLERS = {"AIMD": AIMDController, "DCTCP": DCTCPController}
EMU = "metricwrap/IrokoEmu-v0"
MARKS = (0.0025, 0.005, 0.01, 0.02, 0.05)  # K as a fraction of the 400 kB queue; 0.05 default
MEASURED = ("metricwrap", "specs", "bench/iroko_generalise.py")


def env_changes(env_id: str | None, traffic: str | None) -> dict:
    changes = {} if env_id is None else {"env.id": env_id}
    return changes | ({} if traffic is None else {"env.kwargs.traffic": traffic})


def controller_score(plan, controller, sets: int) -> tuple[float, float]:
    """(metric, s.e.) of a reference controller on ``plan``'s env, metric and protocol."""
    runner = EnvRunner(make_vector_env(plan.spec.env), StepCounter(), plan.metric.info_keys)
    try:
        ev = evaluate(ControllerPolicy(controller, runner), runner, plan.metric, sets, "eval", SEED)
    finally:
        runner.envs.close()
    return ev.score, ev.stderr


def score_all(run: Path, sets: int, env_id: str | None = None, traffic: str | None = None):
    """{name: (metric, s.e.)} of the run's policy and each controller on one env."""
    changes = env_changes(env_id, traffic)
    start = time.perf_counter()
    traffic_set = env_changes(None, traffic)
    _, ev = evaluate_run(run, sets, SEED, env_id=env_id, env_overrides=traffic_set)
    row = {"policy": (ev.score, ev.stderr)}
    plan = load_plan(run / "spec.yaml", changes)  # the same spec evaluate_run scored on
    for name, controller in CONTROLLERS.items():
        row[name] = controller_score(plan, controller(), sets)
    print(
        f"{env_id or 'fluid'} {traffic or TRAINED}: "
        + ", ".join(f"{k} {v:.3f} ± {se:.3f}" for k, (v, se) in row.items())
        + f" ({time.perf_counter() - start:.0f} s)",
        flush=True,
    )
    return row


def fluid_part(run: Path, sets: int) -> dict:
    rows = {p: score_all(run, sets, traffic=p) for p in [TRAINED, *PATTERNS] if p != TRAINED}
    rows = {TRAINED: score_all(run, sets), **rows}
    try:  # the dumbbell has 4 hosts: other spaces, refused as `metricwrap eval` refuses them
        dumbbell = {"env.kwargs.topology": "dumbbell", "env.kwargs.traffic": "incast"}
        evaluate_run(run, 1, SEED, env_overrides=dumbbell)
        dumbbell = "evaluated (unexpected: the spaces matched)"
    except UserError as err:
        dumbbell = str(err).replace(f"{ROOT}/", "")
    return {"sets": sets, "rows": rows, "dumbbell": dumbbell}


def emu_part(run: Path, sets: int) -> dict:
    from metricwrap.envs.iroko_emu import missing

    absent = missing()
    if absent:
        return {"sets": sets, "unavailable": "; ".join(absent)}
    load = os.getloadavg()[0]
    rows = {"fluid": score_all(run, sets), "emulation": score_all(run, sets, env_id=EMU)}
    return {"sets": sets, "rows": rows, "load": [load, os.getloadavg()[0]]}


def marking_part(run: Path, sets: int) -> dict:
    """AIMD and DCTCP at each marking threshold K on the trained traffic (fluid env)."""
    plan = load_plan(run / "spec.yaml")
    rows = {}
    for mark in MARKS:
        rows[str(mark)] = {
            name: controller_score(plan, controller(mark_fraction=mark), sets)
            for name, controller in CONTROLLERS.items()
        }
        print(f"K = {mark}: {rows[str(mark)]}", flush=True)
    return {"sets": sets, "rows": rows}


def cell(value: tuple[float, float]) -> str:
    return f"{value[0]:.3f} ± {value[1]:.3f}"


def write(run: Path, parts: dict[str, dict | None], command: str) -> None:
    fluid, emu, marking = parts["fluid"], parts["emu"], parts["marking"]
    log = (run / "log.txt").read_text().splitlines() if (run / "log.txt").exists() else []
    code = next((line.partition("code: ")[2] for line in log if "code: " in line), "unknown")
    lines = [
        "# Iroko: `make run`'s policy on traffic, topologies and a network it was not trained on",
        "",
        f"- command: `{command}` (as root), after `.venv/bin/metricwrap train specs/iroko.yaml "
        f"--out {run.relative_to(ROOT)}`",
        "- measured (each part: commit, date): "
        + "; ".join(f"{k} at {v['commit']}, {v['date']}" for k, v in parts.items() if v),
        f"- the run trained with {code}",
        f"- machine: {machine()} (2 cores shared with other jobs)",
        "",
        "The policy: `make run` (`specs/iroko.yaml`, 200k env steps, seed 0: one actor shared by "
        f"the 16 hosts, trained on fat-tree `{TRAINED}` traffic), its final `policy.pt`. Each "
        "row is the run's spec with only the named env setting changed (`metricwrap eval RUN "
        "--set env.kwargs.traffic=P`, `--env metricwrap/IrokoEmu-v0`), scored on the run's "
        "metric, log(Mbit/s) − log(ms), as the mean ± s.e. over sets of n_η = 10 fresh "
        f"episodes at evaluation seed {SEED}; AIMD and DCTCP "
        "(`metricwrap.envs.iroko.reference`, their defaults: marking at 5 % of the queue, "
        "additive increase 0.02, from 0.1) on the same envs, seeds and protocol.",
        "",
    ]
    if fluid is not None:
        lines += [
            f"## Fat-tree traffic patterns (fluid env, {fluid['sets']} sets of 10 episodes)",
            "",
            "| traffic | policy | AIMD | DCTCP | policy − AIMD | policy − DCTCP |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        wins = {"AIMD": 0, "DCTCP": 0}
        held_out = 0
        for traffic, row in fluid["rows"].items():
            label = f"**{traffic}** (trained on)" if traffic == TRAINED else traffic
            gaps = {k: row["policy"][0] - row[k][0] for k in CONTROLLERS}
            if traffic != TRAINED:
                held_out += 1
                for k, g in gaps.items():
                    wins[k] += g >= 0
            lines.append(
                f"| {label} | {cell(row['policy'])} | {cell(row['AIMD'])} | "
                f"{cell(row['DCTCP'])} | {gaps['AIMD']:+.3f} | {gaps['DCTCP']:+.3f} |"
            )
        lines += [
            "",
            f"- held-out patterns where the policy ≥ AIMD: {wins['AIMD']} of {held_out}; "
            f"≥ DCTCP: {wins['DCTCP']} of {held_out}",
            f"- the dumbbell (`--set env.kwargs.topology=dumbbell --set "
            f"env.kwargs.traffic=incast`) is refused, its spaces are not the run's: "
            f"`{fluid['dumbbell']}`",
            "",
        ]
    if emu is not None:
        lines += [f"## The Linux network stack (`{EMU}`, {emu['sets']} sets of 10 episodes)", ""]
        if "unavailable" in emu:
            lines += [f"Not run: the emulation is unavailable here ({emu['unavailable']}).", ""]
        else:
            rows = emu["rows"]
            lines += [
                "| controller | fluid env | kernel stack | kernel − fluid |",
                "|---|---:|---:|---:|",
            ]
            for name in ("policy", *CONTROLLERS):
                f, e = rows["fluid"][name], rows["emulation"][name]
                lines.append(f"| {name} | {cell(f)} | {cell(e)} | {e[0] - f[0]:+.3f} |")
            lines += [
                "",
                f"- traffic `{TRAINED}`, the same flows and paths in both envs (`ecmp: fluid`); "
                f"load average {emu['load'][0]:.1f} at the start, {emu['load'][1]:.1f} at the "
                "end (2 cores): the senders compete with other jobs for the CPU",
                "",
            ]
    if marking is not None:
        lines += [
            f"## The references' marking threshold K (fluid env, `{TRAINED}`, "
            f"{marking['sets']} sets of 10 episodes)",
            "",
            "A port marks while its backlog exceeds K (a fraction of the 400 kB queue; 0.05 is "
            "both controllers' default, as in the tables above).",
            "",
            "| K | AIMD | DCTCP |",
            "|---:|---:|---:|",
        ]
        for mark, row in marking["rows"].items():
            lines.append(
                f"| {float(mark):g} ({float(mark) * 400:g} kB) | {cell(row['AIMD'])} | "
                f"{cell(row['DCTCP'])} |"
            )
        lines.append("")
    OUT.write_text("\n".join(lines))
    print(f"wrote {OUT}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--run", type=Path, default=RUN)
    ap.add_argument("--sets", type=int, default=5, help="fluid: sets of n_η episodes")
    ap.add_argument("--emu-sets", type=int, default=2, help="emulation: sets (10 s an episode)")
    ap.add_argument(
        "--parts",
        default="fluid,emu,marking",
        help="which to measure; the others are read from their kept numbers ('' : none)",
    )
    args = ap.parse_args()
    run = args.run.resolve()
    parts = {}
    jobs = {
        "fluid": lambda: fluid_part(run, args.sets),
        "emu": lambda: emu_part(run, args.emu_sets),
        "marking": lambda: marking_part(run, args.sets),
    }
    for part, job in jobs.items():
        kept = run.parent / f"generalise_{part}.json"
        if part in args.parts.split(","):
            commit, date = git_commit(*MEASURED), time.strftime("%Y-%m-%d %H:%M %Z")
            kept.write_text(json.dumps({**job(), "commit": commit, "date": date}, indent=1))
        parts[part] = json.loads(kept.read_text()) if kept.exists() else None
    command = ".venv/bin/python -m bench.iroko_generalise"
    if args.run != RUN:
        command += f" --run {args.run}"
    command += f" --sets {args.sets}" if args.sets != 5 else ""
    command += f" --emu-sets {args.emu_sets}" if args.emu_sets != 2 else ""
    write(run, parts, command)


if __name__ == "__main__":
    main()
