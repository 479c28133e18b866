"""`scripts/device-check.sh` on the CPU (DEVICE=cpu, the smoke sizes): every step passes and writes its
numbers and logs to the folder given (issue 13; on a GPU the same script runs the paper sizes)."""

import csv
import os
import subprocess
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "device-check.sh"


def test_device_check_runs_on_cpu(tmp_path):
    proc = subprocess.run(
        ["bash", str(SCRIPT), str(tmp_path / "out")],
        cwd=SCRIPT.parents[1],
        env={**os.environ, "DEVICE": "cpu"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, (proc.stdout[-3000:], proc.stderr[-2000:])
    out = tmp_path / "out"
    with open(out / "summary.tsv") as f:
        steps = list(csv.DictReader(f, delimiter="\t"))
    assert [s["step"] for s in steps] == ["smoke-mvt", "methods-smoke", "perf-cpu"]
    assert all(s["status"] == "ok" for s in steps)
    assert all((out / "logs" / f"{s['step']}.log").is_file() for s in steps)
    perf = (out / "perf.csv").read_text()
    assert "MVT++ train step" in perf and "frames/s" in perf
