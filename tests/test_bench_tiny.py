"""The benchmark is not a timed test: this only proves `mitsdf bench --tiny` still runs and
writes its report."""

import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test01_bench_tiny_writes_the_report(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mitsdf.cli", "bench", "--tiny", "--out",
                        str(tmp_path)], capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    report = (tmp_path / "README.md").read_text()
    assert "## Targets" in report and "## Peers" in report and "## Sweeps" in report
    results = json.loads((tmp_path / "results.json").read_text())
    for rows in results["workloads"].values():
        assert all(row["finite"] for row in rows)
    assert set(results["peers"]) == {"analytic", "sdf", "grid64", "grid128", "numpy"}
