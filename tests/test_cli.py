"""The CLI in a subprocess: a run writes its files; wrong names exit non-zero listing the valid ones."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

from loadersim.results import TIMESERIES_COLUMNS


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "loadersim.cli", *args], capture_output=True,
                          text=True, cwd=cwd)


def test_run_writes_timeseries_and_metrics(tmp_path):
    proc = _cli("run", "group2", "--controller", "pid", "--out", str(tmp_path / "out"))
    assert proc.returncode == 0, proc.stderr
    assert "max |e_d| [m]" in proc.stdout and "0.184" in proc.stdout  # the paper's PID value
    assert "3→4 in-pile rise: vehicle needs -0.06" in proc.stderr  # the structural conflict
    with open(tmp_path / "out" / "pid" / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0][:len(TIMESERIES_COLUMNS)]) == TIMESERIES_COLUMNS
    metrics = json.loads((tmp_path / "out" / "pid" / "metrics.json").read_text())
    assert metrics["controller"] == "pid" and metrics["metrics"]["constraint_violation_count"] == 0
    # one row per control step: until t5 + 1 s of settling, at T = 0.05 s
    t5 = metrics["position_times"][-1]
    assert len(rows) - 1 == round((t5 + 1.0) / 0.05 + 0.4999)


def test_wrong_scenario_and_controller_names(tmp_path):
    bad = _cli("run", "group9", cwd=tmp_path)
    assert bad.returncode != 0 and "group1, group2, group3" in bad.stderr
    bad = _cli("run", "group2", "--controller", "lqr", cwd=tmp_path)
    assert bad.returncode != 0 and "available: nmpc, pid, smc" in bad.stderr


def test_unreachable_trajectory_fails_before_running(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("[trajectory]\ns1 = 1.7\ntheta_p3_deg = 40\n")
    proc = _cli("run", str(path), "--out", str(tmp_path / "o"))
    assert proc.returncode != 0
    assert "segment 2→3 slope" in proc.stderr and "lift stroke min exceeded" in proc.stderr
    assert not (tmp_path / "o").exists()
