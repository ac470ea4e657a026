"""Does a long run grow? RSS, the run directory's size and the per-row writing cost over one
long training run, its second tenth against its last.

    .venv/bin/python -m bench.growth                      # Reacher-v5, PPO, 1M env steps
    .venv/bin/python -m bench.growth --steps 200000 --spec specs/tiny.yaml

The run is a ``metricwrap train`` subprocess (its own core, ``OMP_NUM_THREADS=1``); this
script samples the child's resident memory (``/proc/PID/status``, VmRSS) every second and
the run directory's size every ten, and reads ``time/write`` (the metrics.csv row, TensorBoard
events and checkpoint of an iteration) from metrics.csv afterwards. It writes
``bench/results/growth.md`` and ``bench/results/growth.curves.csv``; the raw run stays under
``bench/runs/growth/`` (not committed).
"""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from bench.provenance import ROOT, git_commit, machine


def rss_mib(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def dir_mib(path: Path) -> float:
    files = (p for p in path.rglob("*") if p.is_file())
    return sum(p.stat().st_size for p in files) / 2**20


def tenths(values: list[float]) -> tuple[float, float]:
    """Means of the second and the last tenth of ``values`` (the first holds the start-up:
    imports, env and network construction, the first evaluation)."""
    k = max(1, len(values) // 10)
    return sum(values[k : 2 * k]) / k, sum(values[-k:]) / k


def run(spec: str, steps: int, sets: list[str], out: Path) -> dict:
    command = [sys.executable, "-m", "metricwrap.cli", "train", spec, "--steps", str(steps),
               "--out", str(out), "--no-progress"] + [a for s in sets for a in ("--set", s)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    commit = git_commit("metricwrap", "agents", "metrics")  # the code the run runs
    t0 = time.time()
    proc = subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    samples, sizes, last_size = [], [], 0.0
    while proc.poll() is None:
        memory = rss_mib(proc.pid)
        if memory is not None:
            samples.append((time.time() - t0, memory))
        if (not sizes or time.time() - last_size > 10) and out.exists():
            sizes.append((time.time() - t0, dir_mib(out)))
            last_size = time.time()
        time.sleep(1.0)
    if proc.returncode:
        raise SystemExit(f"the run failed ({proc.returncode}): {proc.stderr.read()[-2000:]}")
    with open(out / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    return {"command": " ".join(command[1:]), "commit": commit, "wall": time.time() - t0,
            "rss": samples,
            "size": sizes + [(time.time() - t0, dir_mib(out))], "rows": rows}  # fmt: skip


def report(result: dict, spec: str, steps: int) -> str:
    rss = [m for _, m in result["rss"]]
    writes = [float(r["time/write"]) * 1e3 for r in result["rows"] if r.get("time/write")]
    (rss0, rss1), (w0, w1) = tenths(rss), tenths(writes)
    size = result["size"][-1][1]
    lines = [
        "# Does a long run grow? RSS, run-directory size, per-row writing",
        "",
        f"- command: `.venv/bin/python -m bench.growth --spec {spec} --steps {steps}` "
        f"(runs `{result['command']}`)",
        f"- commit: {result['commit']} (at the run's start)",
        f"- date: {time.strftime('%Y-%m-%d')}",
        f"- machine: {machine()}",
        f"- wall: {result['wall']:.0f} s, {len(result['rows'])} iterations (rows)",
        "",
        "| quantity | second tenth | last tenth | last / second |",
        "|---|---:|---:|---:|",
        f"| RSS (MiB) | {rss0:.1f} | {rss1:.1f} | {rss1 / rss0:.3f} |",
        f"| writing a row + checkpoint (ms) | {w0:.2f} | {w1:.2f} | {w1 / w0:.3f} |",
        "",
        f"Run directory at the end: {size:.1f} MiB (metrics.csv, log.txt, TensorBoard events, "
        "checkpoint.pt and its .prev, policy.pt, best.pt).",
        "",
        "Target: RSS and per-row writing flat within 10 % from the start of the run (its "
        "second tenth: the first holds the start-up) to its last tenth; the run directory "
        "bounded. The curves: "
        "[growth.curves.csv](growth.curves.csv) (seconds, RSS MiB).",
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--spec", default="specs/reacher.yaml")
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--set", action="append", default=["train.method=ppo"])
    args = parser.parse_args()
    out = ROOT / "bench/runs/growth" / Path(args.spec).stem
    if out.exists():
        shutil.rmtree(out)
    result = run(args.spec, args.steps, args.set, out)
    pages = ROOT / "bench/results"
    (pages / "growth.md").write_text(report(result, args.spec, args.steps))
    with open(pages / "growth.curves.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["seconds", "rss_mib"])
        every = max(1, len(result["rss"]) // 200)
        w.writerows((round(t, 1), round(m, 2)) for t, m in result["rss"][::every])
    print((pages / "growth.md").read_text())


if __name__ == "__main__":
    main()
