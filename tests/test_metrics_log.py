"""metrics.csv: every key a method or backend returns becomes a column; resume keeps the header."""

from __future__ import annotations

import csv

from metricwrap.train.rundir import MetricsLog


def read(path):
    with open(path) as fh:
        return list(csv.reader(fh))


def test_a_new_key_extends_the_header_and_pads_earlier_rows(tmp_path):
    path = tmp_path / "metrics.csv"
    log = MetricsLog(path, ["iteration", "metric"])
    log.append({"iteration": 0, "metric": 1.5})
    log.append({"iteration": 1, "metric": 2.0, "toy/new": 7})
    log.append({"iteration": 2, "toy/other": 0.25})
    assert read(path) == [
        ["iteration", "metric", "toy/new", "toy/other"],
        ["0", "1.5", "", ""],
        ["1", "2.0", "7", ""],
        ["2", "", "", "0.25"],
    ]


def test_resume_reads_the_header_back_and_truncates(tmp_path):
    path = tmp_path / "metrics.csv"
    log = MetricsLog(path, ["iteration", "metric"])
    for k in range(3):
        log.append({"iteration": k, "metric": float(k), "extra": k * 10})
    with open(path, "a") as fh:
        fh.write("3,3.0,3")  # a torn last line (killed mid-write)
    resumed = MetricsLog(path, ["iteration", "metric"])
    assert resumed.columns == ["iteration", "metric", "extra"]
    resumed.truncate_after(1)
    resumed.append({"iteration": 2, "metric": 9.0, "extra": 1, "late": 4})
    assert read(path) == [
        ["iteration", "metric", "extra", "late"],
        ["0", "0.0", "0", ""],
        ["1", "1.0", "10", ""],
        ["2", "9.0", "1", "4"],
    ]
