"""Where a frame's time goes: the full scene by part (shadows off, hard, soft; without each
shape), and frame time against Dr.Jit's thread count."""

import re

import drjit as dr
import mitsuba as mi

from mitsdf.tracer import TracerSettings
from mitsdf_studies.timing import render, timed
from mitsdf_studies.workloads import load_showcase, showcase_xml


def threads(work, runs):
    """ms per frame with 1 thread, and with each doubling up to Dr.Jit's thread count."""
    out = {}
    integ = work.integrator(TracerSettings())
    before = dr.thread_count()
    counts = [1]
    while counts[-1] * 2 < before:
        counts.append(counts[-1] * 2)
    for n in sorted(set(counts) | {before}):
        dr.set_thread_count(n)
        out[str(n)] = timed(lambda: render(work.scene, integ), runs)
    dr.set_thread_count(before)
    return out


def profile(size, runs):
    """The full scene's time by part: the same frame with shadows off, hard and soft, and
    without each SDF shape (shadows off)."""
    text = showcase_xml()
    ids = re.findall(r'<shape type="sdf_[a-z]+" id="([a-z]+)">', text)
    out = {}

    def frame(xml, shadows):
        scene = load_showcase(xml, *size)
        integ = mi.load_dict({"type": "sdf_phong", "shadows": shadows, "fog_density": 2e-4,
                              "ambient": {"type": "rgb", "value": [0.08, 0.08, 0.1]}})
        return timed(lambda: render(scene, integ), runs)

    for shadows in ("none", "hard", "soft"):
        out[f"all shapes, shadows {shadows}"] = frame(text, shadows)
    for sid in ids:
        pruned = re.sub(r'<shape type="sdf_[a-z]+" id="%s">.*?</shape>' % sid, "", text, flags=re.S)
        out[f"without {sid}, shadows none"] = frame(pruned, "none")
    bare = text
    for sid in ids:
        if sid != "floor":
            bare = re.sub(r'<shape type="sdf_[a-z]+" id="%s">.*?</shape>' % sid, "", bare, flags=re.S)
    out["floor and sky only, shadows none"] = frame(bare, "none")
    return out
