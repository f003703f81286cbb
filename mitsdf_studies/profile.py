"""Where a frame's time goes: the full scene by part (shadows off, hard, soft; without each
shape), one sphere by stage (film, hit, march, polish, shadow) with the marcher against the
machine's arithmetic peak, and frame time against Dr.Jit's thread count."""

import functools
import re

import drjit as dr
import mitsuba as mi

from mitsdf.trace.tracer import TracerSettings
from mitsdf_studies.rays import to_mi_ray
from mitsdf_studies.timing import render, timed, timed_together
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


def sphere_breakdown(res, runs):
    """Where one SDF sphere's frame goes (``sdf_phong``, ``res``^2, 1 spp): the same frame
    with parts added one at a time, timed interleaved, and the marcher against the machine's
    arithmetic peak."""
    from mitsdf_studies.workloads import sphere_workload
    empty = sphere_workload("sdf", res)
    empty.scene = mi.load_dict({"type": "scene", "sensor": empty.scene.sensors()[0],
                                "sun": empty.scene.emitters()[0]})
    none, soft = sphere_workload("sdf", res), sphere_workload("sdf", res, "soft")
    cases = {
        "film, camera rays and sun only (no shape)": (empty, {}),
        "closed-form hit, normal and shading": (none, {}),
        "marched hit (no polish), normal and shading": (none, dict(closed_form=False,
                                                                   newton_steps=0)),
        "marched and polished (2 Newton steps)": (none, dict(closed_form=False)),
        "closed form + soft shadows (the default)": (soft, {}),
    }
    fns = {k: functools.partial(render, w.scene, w.integrator(TracerSettings(**s)))
           for k, (w, s) in cases.items()}
    times = timed_together(fns, runs)
    out = {"ms": times, "res": res}
    # The march alone (a preliminary intersection of the primary rays), its steps, and a
    # peak: a loop of dependent FMAs over as many lanes, in the same backend.
    o, d = none.rays
    ray = to_mi_ray(o, d)
    import mitsdf
    from mitsdf.trace.query import intersect_with_stats
    traced = TracerSettings(closed_form=False, newton_steps=0)

    def march():
        dr.eval(mitsdf.ray_intersect_preliminary(none.scene, ray, settings=traced).t)
        dr.sync_thread()
    _, steps = intersect_with_stats(none.scene, ray, settings=traced)
    total_steps = float(dr.sum(steps)[0])
    n = dr.width(ray.o)
    chain = 256

    def body(i, x):
        for _ in range(4):
            x = dr.fma(x, 0.999, 1e-3)
        return i + 1, x

    def peak():
        _, x = dr.while_loop((mi.UInt32(0), dr.arange(mi.Float, n) * 1e-9),
                             lambda i, x: i < chain, body)
        dr.eval(x)
        dr.sync_thread()
    t = timed_together({"march": march, "peak": peak}, runs)
    out.update(march_ms=t["march"], steps=total_steps, rays=n,
               steps_per_s=total_steps / (t["march"] * 1e-3),
               fma_per_s=4 * chain * n / (t["peak"] * 1e-3))
    return out
