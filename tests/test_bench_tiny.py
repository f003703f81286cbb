"""The benchmark is not a timed test: this only proves `mitsdf bench --tiny --out DIR` still
runs, in process, and writes its report and results there (and nothing else)."""

import json
from importlib.resources import files
from pathlib import Path

from mitsdf.app.cli import main
from mitsdf_studies.bench import TARGETS

REPO = Path(__file__).resolve().parent.parent


def test01_bench_tiny_writes_the_report(tmp_path, monkeypatch):
    out = tmp_path / "out"
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)          # outputs go where told, not to the working directory
    assert main(["bench", "--tiny", "--out", str(out)]) == 0
    assert not any(work.iterdir())
    report = (out / "README.md").read_text()
    for heading in ("# mitsdf: speed against accuracy", "## Targets", "## Peers",
                    "## Compilation", "## Threads", "## Where the full scene's time goes",
                    "## Presets", "## Many shapes", "## Path tracing", "## Gradients", "## Sweeps", "## Reading"):
        assert heading in report
    results = json.loads((out / "results.json").read_text())
    assert set(results) >= {"meta", "compile", "workloads", "peers", "threads", "profile",
                            "targets", "many", "path", "gradient"}
    assert results["meta"]["tiny"] is True
    assert set(results["workloads"]) == {"sphere:sdf", "full scene", "grazing plane (distorted)"}
    for rows in results["workloads"].values():
        assert rows[0]["label"] == "default" and all(row["finite"] for row in rows)
    assert set(results["peers"]) == {"analytic", "sdf", "sdf_traced", "analytic_soft",
                                     "sdf_soft", "grid64", "grid128", "numpy"}
    assert {"sphere_breakdown", "distorted", "warp"} <= set(results)
    # A tiny run has no 64 or 256 shapes: those targets are left out, the others all there,
    # in order; the warp's cost at 2% error exists only where a tiny setting reaches 2%.
    names = [name for name, _, _ in TARGETS]
    optional = {"warp gradient / plain gradient, cheapest setting within 2% error"}
    got = list(results["targets"])
    assert got == [n for n in names if n in got]
    assert {n for n in names if not n.startswith(("N=64", "N=256"))} - optional <= set(got)
    assert all(set(t) == {"op", "limit", "value", "met"} for t in results["targets"].values())
    assert sorted(p.name for p in out.iterdir()) == sorted(["README.md", "results.json"]
                                                          + results["plots"])


def test02_the_bench_scene_is_the_showcase():
    """The bench ships its own copy of the showcase (it must run from any install): it is the
    gallery's scene, byte for byte."""
    shipped = files("mitsdf_studies") / "scenes"
    for name in ("showcase.xml", "include/stage.xml"):
        assert (shipped / name).read_text() == (REPO / "scenes" / name).read_text(), name
