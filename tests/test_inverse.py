"""Smoke test of scripts/inverse.py (issue 9, inverse rendering): a few Adam iterations of each
case on a tiny image, in-process; the loss falls, every parameter moves toward its target, the
values stay valid, and the CLI writes its PNGs and JSON."""

import importlib.util
import json
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load_script():
    spec = importlib.util.spec_from_file_location(
        "inverse_script", os.path.join(ROOT, "scripts", "inverse.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_inverse_cases_move_toward_targets():
    inverse = load_script()
    for case in ("silhouette", "distortion", "torus"):
        r = inverse.optimise(case, res=32, iterations=8, log=lambda *a: None)
        assert r["loss"][-1] < 0.8 * r["loss"][0], (case, r["loss"])
        for k, target in r["target"].items():
            start, final = r["start"][k], r["final"][k]
            assert abs(final - target) < abs(start - target), (case, k, start, final)
            assert final >= inverse.CASES[case]["lower"][k]
            assert len(r["trajectories"][k]) == 9


def test_inverse_cli_writes_outputs(tmp_path, capsys):
    inverse = load_script()
    assert inverse.main(["--out", str(tmp_path), "--iterations", "2", "--res", "16",
                         "--case", "all"]) == 0
    for case in ("silhouette", "distortion", "torus"):
        for suffix in ("_loss.png", "_strip.png", ".json"):
            assert (tmp_path / (case + suffix)).stat().st_size > 0
        data = json.loads((tmp_path / (case + ".json")).read_text())
        assert len(data["loss"]) == 3 and set(data["final"]) == set(data["target"])
    out = capsys.readouterr().out
    assert "relative error" in out and "tilt" in out


def test_three_views_with_overlapping_boxes_converge():
    """Issue 26's 3-view problem (mitsdf_studies.three_views): a rounded box's half extent
    and a torus' centre whose boxes overlap, sdf_path with warp, Adam. Measured at 32x32,
    4 spp, 50 iterations: errors 0.004 and 0.007 (the last ten at most 0.0057 and 0.0074);
    with the warp before the fix of overlapping boxes the half extent's ended at 0.030 (up
    to 0.054 in the last ten)."""
    import mitsdf  # noqa: F401
    from mitsdf_studies import three_views

    r = three_views.run(res=32, spp=4, iterations=50, log=lambda *a: None)
    assert r["losses"][-1] < 0.2 * r["losses"][0], r["losses"]
    for k in three_views.TRUE:
        worst = max(e[k] for e in r["errors"][-10:])
        assert worst < 0.015, (k, worst)
