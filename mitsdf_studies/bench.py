"""``mitsdf bench --out DIR``: the speed/accuracy study. Writes DIR/README.md, results.json
and, with matplotlib, pareto.png (docs/bench in the repository), and nothing else.
Benchmarks are not tests: CI runs ``--tiny`` only to prove the study still runs.

Method: every time is the median of several renders in this process after a warm-up render
(kernels compiled), ratios are taken between workloads timed in the same run. Accuracy is
measured on the primary rays through pixel centres, against float64 closed forms where one
exists (sphere, plane) and otherwise against a high-accuracy mitsdf run (noted as such).
"""

import dataclasses
import functools
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from importlib.resources import as_file, files

import drjit as dr
import mitsuba as mi
import numpy as np

import mitsdf
from mitsdf.tracer import PRESETS, TracerSettings
from mitsdf_studies import frozen, many, warp_trade
from mitsdf_studies.bench_report import write_report
from mitsdf_studies.rays import hits_and_steps
from mitsdf_studies.reference import plane_t, sphere_clear, sphere_t

# The full scene is the gallery's showcase, shipped with this package (scenes/showcase.xml and
# the stage it includes): the study runs from any install and any working directory.
SCENES = files("mitsdf_studies") / "scenes"
ACCURATE = dict(epsilon=1e-6, max_steps=4096, newton_steps=3)
SPHERE_CAM = dict(origin=[0, 0.4, -4.0], target=[0, 0, 0], fov=40.0)
LIGHT = dict(direction=[-0.4, -1.0, 0.6], irradiance=3.0)
ALBEDO = [0.7, 0.3, 0.2]


# ---- workloads ---------------------------------------------------------------------------------

def T():
    return mi.ScalarTransform4f()


def sensor(width, height, origin, target, fov):
    return {"type": "perspective", "fov": fov,
            "to_world": T().look_at(origin=origin, target=target, up=[0, 1, 0]),
            "sampler": {"type": "independent", "sample_count": 1},
            "film": {"type": "hdrfilm", "width": width, "height": height,
                     "rfilter": {"type": "box"}}}


def sphere_grid(n):
    """Mitsuba's sdfgrid of the unit sphere: values at the corners of an n^3 grid on [0,1]^3
    mapped to [-1.25, 1.25]^3, in the grid's own units."""
    x = np.arange(n) / (n - 1)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    sdf = np.sqrt((X - 0.5) ** 2 + (Y - 0.5) ** 2 + (Z - 0.5) ** 2) - 0.4
    return mi.TensorXf(np.ascontiguousarray(sdf.transpose(2, 1, 0))[..., None].astype(np.float32))


def sphere_workload(kind, res):
    shape = {"sdf": {"type": "sdf_sphere"}, "analytic": {"type": "sphere"}}.get(kind)
    if shape is None:
        n = int(kind[4:])
        shape = {"type": "sdfgrid", "grid": sphere_grid(n),
                 "to_world": T().scale(2.5).translate([-0.5, -0.5, -0.5])}
    shape["bsdf"] = {"type": "diffuse", "reflectance": {"type": "rgb", "value": ALBEDO}}
    scene = mi.load_dict({"type": "scene", "sensor": sensor(res, res, **SPHERE_CAM),
                          "sun": {"type": "directional", "direction": LIGHT["direction"],
                                  "irradiance": {"type": "rgb", "value": LIGHT["irradiance"]}},
                          "s": shape})
    return Workload(f"sphere:{kind}", scene, dict(shadows="none"), reference="sphere")


def showcase_xml():
    return (SCENES / "showcase.xml").read_text()


def load_showcase(xml, width, height):
    """The showcase's XML text (or a variant of it), its include resolved in the package."""
    with as_file(SCENES) as scenes:
        stage = os.path.join(scenes, "include", "stage.xml")
        return mi.load_string(xml.replace('"include/stage.xml"', f'"{stage}"'),
                              width=str(width), height=str(height), spp="1")


def full_scene_workload(width, height):
    scene = load_showcase(showcase_xml(), width, height)
    return Workload("full scene", scene, dict(shadows="soft", shadow_k=8.0, fog_density=2e-4,
                                              ambient=[0.08, 0.08, 0.1]), reference="accurate")


def grazing_workload(width, height, distorted=True):
    plane = {"type": "sdf_plane", "offset": 0.0}
    if distorted:
        plane.update(distort_alpha=6.0, distort_beta=0.05, distort_axes="y")
    pitch = np.radians(5.5)
    cam = dict(origin=[0, 1.0, 0], target=[0, 1.0 - np.tan(pitch) * 10, 10], fov=60.0)
    scene = mi.load_dict({"type": "scene", "sensor": sensor(width, height, **cam),
                          "sun": {"type": "directional", "direction": LIGHT["direction"],
                                  "irradiance": {"type": "rgb", "value": LIGHT["irradiance"]}},
                          "floor": plane})
    name = "grazing plane (distorted)" if distorted else "grazing plane"
    return Workload(name, scene, dict(shadows="none"),
                    reference="accurate" if distorted else "plane")


class Workload:
    def __init__(self, name, scene, look, reference):
        self.name, self.scene, self.look, self.reference = name, scene, look, reference
        self.rays = primary_rays(scene)
        self._ref = None

    def integrator(self, settings, aovs=""):
        props = {"type": "sdf_phong", "aovs": aovs}
        for k, v in self.look.items():
            props[k] = {"type": "rgb", "value": v} if k == "ambient" else v
        if "ambient" not in self.look:
            props["ambient"] = {"type": "rgb", "value": 0.05}
        props.update({k: v for k, v in vars(settings).items()})
        return mi.load_dict(props)

    def reference_hits(self):
        if self._ref is None:
            o, d = self.rays
            if self.reference == "sphere":
                self._ref = sphere_hits(o, d)
            elif self.reference == "plane":
                self._ref = plane_hits(o, d)
            else:
                self._ref = accurate_hits(self.scene, o, d, TracerSettings(**ACCURATE))
        return self._ref


def primary_rays(scene):
    """Rays through pixel centres, as float64 arrays."""
    s = scene.sensors()[0]
    w, h = (int(v) for v in s.film().crop_size())
    idx = dr.arange(mi.UInt32, w * h)
    pos = mi.Vector2f(mi.Float(idx % w) + 0.5, mi.Float(idx // w) + 0.5) / mi.Vector2f(w, h)
    ray, _ = s.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5))
    o = np.stack([np.array(c, np.float64) for c in (ray.o.x, ray.o.y, ray.o.z)], 1)
    d = np.stack([np.array(c, np.float64) for c in (ray.d.x, ray.d.y, ray.d.z)], 1)
    return o, d / np.linalg.norm(d, axis=1, keepdims=True)


def sphere_hits(o, d):
    """The unit sphere's float64 closed form (the extremes study's), its normals and the rays
    whose closest approach is clear of the surface."""
    t = sphere_t(o, d, np.zeros(3), 1.0)
    n = o + np.nan_to_num(t, posinf=0)[:, None] * d
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    return t, n, sphere_clear(o, d, np.zeros(3), 1.0)


def plane_hits(o, d):
    t = plane_t(o, d, [0.0, 1.0, 0.0], 0.0)
    return t, np.tile([0.0, 1.0, 0.0], (len(o), 1)), np.ones(len(o), bool)


def accurate_hits(scene, o, d, settings):
    """mitsdf itself at high-accuracy settings: a convergence reference, every ray counted."""
    t, n, _ = hits_and_steps(scene, o, d, settings)
    return t, n, np.ones(len(o), bool)


# ---- measuring -------------------------------------------------------------------------------

def render(scene, integrator):
    img = mi.render(scene, integrator=integrator, seed=0, spp=1)
    dr.eval(img)
    dr.sync_thread()
    return np.array(img)


def timed(fn, runs):
    """Median ms of ``runs`` calls of ``fn`` after one warm-up call (trace and compile)."""
    return timed_together({"fn": fn}, runs)["fn"]


def timed_together(fns, runs):
    """``timed`` of each of ``fns`` (name -> function), their runs interleaved, so that a
    ratio of two of them is not skewed by the machine's load drifting between them."""
    for fn in fns.values():
        fn()                               # warm-up: trace and compile
    times = {name: [] for name in fns}
    for _ in range(runs):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append((time.perf_counter() - t0) * 1e3)
    return {name: statistics.median(t) for name, t in times.items()}


def measure(work, settings, runs, reference_image):
    integ = work.integrator(settings)
    ms = timed(lambda: render(work.scene, integ), runs)
    img = render(work.scene, integ)
    steps = render(work.scene, work.integrator(settings, aovs="steps"))[:, :, -1]
    t_ref, n_ref, clear = work.reference_hits()
    o, d = work.rays
    t, n, _ = hits_and_steps(work.scene, o, d, settings)
    hit, hit_ref = np.isfinite(t), np.isfinite(t_ref)
    both = hit & hit_ref
    rel = np.abs(t[both] - t_ref[both]) / t_ref[both]
    cosang = np.clip(np.sum(n[both] * n_ref[both], 1), -1, 1)
    row = {
        "ms": ms, "mrays_s": steps.size / ms / 1e3,
        "steps_mean": float(steps.mean()), "steps_p95": float(np.percentile(steps, 95)),
        "simd_eff": simd_efficiency(steps),
        "disagree": float(np.mean((hit != hit_ref) & clear)),
        "dt_p99": float(np.percentile(rel, 99)) if rel.size else 0.0,
        "normal_p99": float(np.percentile(np.arccos(cosang), 99)) if rel.size else 0.0,
        "rmse": float(np.sqrt(np.mean((img - reference_image) ** 2))),
        "finite": bool(np.isfinite(img).all()),
    }
    return row


SIMD_WIDTH = 16


def simd_efficiency(steps, width=SIMD_WIDTH):
    """Mean steps over the packet's maximum, packets of ``width`` neighbouring pixels (the
    width of an AVX-512 packet of the LLVM backend)."""
    flat = steps.reshape(-1)
    flat = flat[: flat.size // width * width].reshape(-1, width)
    peak = flat.max(1)
    busy = peak > 0
    return float(flat[busy].mean() / peak[busy].mean()) if busy.any() else 1.0


def sweeps(pixel_angle):
    """(group, label, overrides) of the study."""
    pts = [("max_steps", f"max_steps={m}", {"max_steps": m}) for m in (8, 16, 32, 64, 128, 256, 512)]
    pts += [("epsilon", f"relative {e:g}", {"epsilon": e}) for e in (1e-2, 1e-3, 1e-4, 1e-5)]
    pts += [("epsilon", f"absolute {e:g}", {"epsilon": e, "epsilon_mode": "absolute"})
            for e in (1e-2, 1e-3, 1e-4)]
    pts += [("epsilon", f"footprint x{f:g}", {"epsilon": f * pixel_angle}) for f in (0.25, 1.0, 4.0)]
    pts += [("relaxation", f"w={w:g}{'' if fb else ' no fallback'}",
             {"relaxation": w, "relaxation_fallback": fb})
            for w in (1.2, 1.5, 1.8) for fb in (True, False)]
    pts += [("normals", "AD", {"normals": "ad"})]
    pts += [("normals", f"FD h={h:g}", {"normals": "fd", "fd_step": h}) for h in (1e-2, 1e-3, 1e-5)]
    pts += [("newton", f"newton_steps={k}", {"newton_steps": k}) for k in (0, 1, 3)]
    pts += [("lipschitz", f"L x{s:g}", {"lipschitz_scale": s}) for s in (0.3, 0.5, 0.75, 1.5)]
    return pts + preset_points()


def preset_points():
    """The quality presets, measured like any other point (the README quotes them)."""
    return [("preset", f"quality={name}", over) for name, over in PRESETS.items()]


# --tiny: one point proves the path.
TINY_SWEEPS = [("max_steps", "max_steps=16", {"max_steps": 16})] + preset_points()[:1]


# ---- the study -------------------------------------------------------------------------------

def run(out, tiny=False):
    """The whole study; writes its report and results to the folder ``out`` only."""
    start = time.perf_counter()
    mi.set_variant("llvm_ad_rgb")
    mitsdf.register()
    runs = 2 if tiny else 7
    res = 64 if tiny else 512
    full = (128, 72) if tiny else (1280, 720)
    graze = (96, 54) if tiny else (640, 360)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    results = {"meta": meta(tiny, out, runs=runs, sphere_res=res, full=full, graze=graze),
               "workloads": {}, "peers": {}, "targets": {}}
    default = TracerSettings()

    # ---- compile time of the first frame, and recompiles on edits (full scene)
    t0 = time.perf_counter()
    work_full = full_scene_workload(*full)
    integ = work_full.integrator(default)
    dr.kernel_history()
    render(work_full.scene, integ)
    first_ms = (time.perf_counter() - t0) * 1e3
    hist = dr.kernel_history()
    results["compile"] = {
        "first_frame_ms": first_ms,
        "kernels": len([k for k in hist if k.get("type") == dr.KernelType.JIT]),
        "compiled": len(compiled_kernels(hist)),
        "from_disk_cache": sum(1 for k in compiled_kernels(hist) if k.get("cache_disk")),
        "codegen_ms": sum(k.get("codegen_time", 0.0) for k in hist),
        "backend_ms": sum(k.get("backend_time", 0.0) for k in hist),
        "edits": recompiles_on_edit(work_full, integ),
    }
    progress("compile")

    # ---- workloads and sweeps
    works = [sphere_workload("sdf", res), work_full, grazing_workload(*graze)]
    angle = pixel_angle(work_full.scene)
    for work in works:
        # The undistorted sphere is studied traced: in its default closed form no tracer
        # setting would matter (the peers below time both).
        base = {"closed_form": False} if work.name.startswith("sphere") else {}
        ref_img = render(work.scene, work.integrator(TracerSettings(**ACCURATE)))
        rows = [dict(group="default", label="default",
                     **measure(work, TracerSettings.make(default, **base), runs, ref_img))]
        for group, label, over in TINY_SWEEPS if tiny else sweeps(angle):
            if group == "lipschitz" and work.name.startswith("sphere"):
                continue                     # an undistorted sphere has L = 1 either way
            settings = TracerSettings.make(None, **{**base, **over})
            rows.append(dict(group=group, label=label,
                             **measure(work, settings, runs, ref_img)))
            progress(f"{work.name}: {label}")
        results["workloads"][work.name] = rows

    # ---- peers on the sphere workload
    results["peers"] = peers(res, runs)
    results["path"] = path_peer(64 if tiny else 256, 4 if tiny else 16, runs)
    results["gradient"] = gradient_cost(64 if tiny else 512, runs)
    results["warp"] = warp_trade.run(16 if tiny else 48, runs=runs, tiny=tiny,
                                     progress=progress)
    results["many"] = many.run((1, 16) if tiny else many.COUNTS, runs=runs,
                               res=64 if tiny else 256, progress=progress)
    results["frozen"] = frozen.run(runs, tiny)
    progress("peers")

    # ---- threads, and where the full scene's time goes
    results["threads"] = threads(work_full, runs)
    results["profile"] = profile(full, runs)
    progress("profile")
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    results["targets"] = targets(results)
    os.makedirs(out, exist_ok=True)
    results["plots"] = plots(results, out)
    if many.plot(results["many"], os.path.join(out, "many.png")):
        results["plots"] = list(results["plots"] or []) + ["many.png"]
    results["meta"]["seconds"] = time.perf_counter() - start
    with open(os.path.join(out, "results.json"), "w") as f:
        json.dump(results, f, indent=1)
    write_report(results, out)
    sys.stderr.write("\n")
    return results


def pixel_angle(scene):
    s = scene.sensors()[0]
    w = int(s.film().crop_size()[0])
    fov = float(np.array(mi.traverse(s)["x_fov"]).ravel()[0])
    return float(np.radians(fov) / w)


def compiled_kernels(history):
    """JIT kernels in a kernel history that were not found in the in-memory cache."""
    return [k for k in history if k.get("type") == dr.KernelType.JIT and not k.get("cache_hit")]


def recompiles_on_edit(work, integ):
    """Kernels compiled by a render after each edit through mi.traverse (0: no recompile)."""
    params = mi.traverse(work.scene)
    kinds = {k: type(params.properties[k][2]).__name__ for k in params.keys()}
    light = next((k for k, v in kinds.items() if v == "Emitter" and k.endswith(".to_world")), None)
    sky = next((k for k in params.keys() if k.endswith("time_offset")), None)
    edits = [("sphere radius", "sphere.radius", lambda v: v * 1.1),
             ("distort_alpha", "ellipsoid.distort_alpha", lambda v: v + 0.5),
             ("light direction", light, lambda v: mi.Transform4f(T().rotate([0, 1, 0], 10)) @ v),
             ("sky time", sky, lambda v: v + 1.0)]
    render(work.scene, integ)
    out = {}
    for label, key, change in edits:
        if key is None:
            out[label] = None
            continue
        params[key] = change(params[key])
        params.update()
        dr.kernel_history()
        render(work.scene, integ)
        out[label] = len(compiled_kernels(dr.kernel_history()))
    return out


def peers(res, runs):
    rows = {}
    analytic = sphere_workload("analytic", res)
    integ = analytic.integrator(TracerSettings())
    ref_img = render(analytic.scene, integ)
    renders = {}
    for kind in ("analytic", "sdf", "sdf_traced", "grid64", "grid128"):
        work = (analytic if kind == "analytic" else
                sphere_workload("sdf" if kind == "sdf_traced" else kind, res))
        integ = work.integrator(TracerSettings(closed_form=kind != "sdf_traced"))
        renders[kind] = functools.partial(render, work.scene, integ)
        img = renders[kind]()
        rows[kind] = {"rmse_vs_analytic": float(np.sqrt(np.mean((img - ref_img) ** 2)))}
    # The three renders of one sphere interleaved (their ratios are the targets); the grids,
    # each several times slower, on their own: interleaved with them, the sphere's renders
    # ran 40% slower (6.6 against 4.6 ms), their caches evicted.
    spheres = ("analytic", "sdf", "sdf_traced")
    times = timed_together({k: renders[k] for k in spheres}, runs)
    times.update({k: timed(renders[k], runs) for k in renders if k not in spheres})
    for kind, ms in times.items():
        rows[kind]["ms"] = ms
    from mitsdf_studies.numpy_peer import render_sphere
    np_runs = 1 if runs <= 2 else 3
    args = dict(width=res, height=res, radius=1.0, albedo=ALBEDO, ambient=0.05,
                light_dir=LIGHT["direction"], irradiance=LIGHT["irradiance"], **SPHERE_CAM)
    ms = timed(lambda: render_sphere(**args), np_runs)
    img = render_sphere(**args)
    rows["numpy"] = {"ms": ms, "rmse_vs_analytic": float(np.sqrt(np.mean((img - ref_img[:, :, :3]) ** 2)))}
    return rows


def path_peer(size, spp, runs):
    """``sdf_path`` on the Cornell box with SDF spheres and box against Mitsuba's ``path`` on
    the native one: same image size, spp, depth and seed."""
    from mitsdf_studies.cornell import cornell_box
    rows = {}
    # prb and sdf_path on the native box split the ratio into what a Python path tracer
    # costs and what the SDF shapes cost.
    for name, sdf, integrator in (("path", False, "path"), ("prb", False, "prb"),
                                  ("sdf_path native", False, "sdf_path"),
                                  ("sdf_path", True, "sdf_path")):
        scene = mi.load_dict(cornell_box(sdf, {"type": integrator, "max_depth": 5}, size=size))

        def frame():
            dr.eval(mi.render(scene, spp=spp, seed=0))
            dr.sync_thread()
        rows[name] = {"ms": timed(frame, runs)}
    rows["meta"] = {"size": size, "spp": spp, "max_depth": 5}
    return rows


def gradient_cost(res, runs):
    """A gradient render (primal + reverse mode) of the one-sphere workload against its primal
    render, through sdf_phong, and the process's peak memory after each (ru_maxrss)."""
    import resource
    work = sphere_workload("sdf", res)
    integ = work.integrator(TracerSettings())
    params = mi.traverse(work.scene)
    key = "s.radius"

    def primal():
        dr.eval(mi.render(work.scene, integrator=integ, seed=0, spp=1))
        dr.sync_thread()

    def gradient():
        dr.enable_grad(params[key])
        params.update()
        img = mi.render(work.scene, params, integrator=integ, seed=0, spp=1)
        dr.backward(dr.mean(img, axis=None))
        g = dr.grad(params[key])
        dr.eval(g)
        dr.sync_thread()
        dr.disable_grad(params[key])
        params.update()

    peak = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # noqa: E731
    primal_ms = timed(primal, runs)
    primal_peak = peak()
    gradient_ms = timed(gradient, runs)
    return {"res": res, "param": key, "primal_ms": primal_ms, "gradient_ms": gradient_ms,
            "peak_mb_after_primal": primal_peak, "peak_mb_after_gradient": peak()}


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


# (name, comparison, limit) of the study's targets; results["targets"] holds each one's
# measured value, and the report says which are met.
TARGETS = [
    ("sphere time / analytic", "<=", 1.0),
    ("sdfgrid64 time / sphere", ">=", 8.0),
    ("sdfgrid64 error / sphere", ">=", 100.0),
    ("numpy time / sphere", ">=", 100.0),
    ("sdf_path Cornell time / path", "<=", 1.5),
    ("full scene ms", "<=", 150.0),
    ("first frame s", "<=", 3.0),
    ("kernels recompiled by edits", "==", 0),
    ("gradient render / primal (512^2 sphere)", "<=", 4.0),
    ("N=64 first frame s", "<=", 3.0),
    ("N=256 first frame s", "<=", 3.0),
    ("N=64 time / analytic", "<=", 2.0),
    ("N=256 time / analytic", "<=", 2.0),
    ("N=256 growth / analytic growth (from N=1)", "<=", 1.5),
    ("1-sphere frame beside a 256-sphere scene / alone", "<=", 1.1),
    ("1-sphere sdf_path frame beside a 256-sphere scene / alone", "<=", 1.1),
    ("1-sphere frame on a native floor beside a 256-sphere scene / alone", "<=", 1.1),
]


def met(value, op, limit):
    return {"<=": value <= limit, ">=": value >= limit, "==": value == limit}[op]


def targets(r):
    p = r["peers"]
    full = r["workloads"]["full scene"][0]
    g64 = p["grid64"]
    edits = r["compile"]["edits"]
    values = {
        "sphere time / analytic": p["sdf"]["ms"] / p["analytic"]["ms"],
        "sdfgrid64 time / sphere": g64["ms"] / p["sdf"]["ms"],
        "sdfgrid64 error / sphere": g64["rmse_vs_analytic"] / max(p["sdf"]["rmse_vs_analytic"], 1e-12),
        "numpy time / sphere": p["numpy"]["ms"] / p["sdf"]["ms"],
        "sdf_path Cornell time / path": r["path"]["sdf_path"]["ms"] / r["path"]["path"]["ms"],
        "full scene ms": full["ms"],
        "first frame s": r["compile"]["first_frame_ms"] / 1e3,
        "kernels recompiled by edits": sum(v for v in edits.values() if v is not None),
    }
    values["gradient render / primal (512^2 sphere)"] = (r["gradient"]["gradient_ms"]
                                                        / r["gradient"]["primal_ms"])
    values.update(many_values(r["many"]))
    # A --tiny run has no 64 or 256 shapes: those targets are left out, not guessed.
    return {name: {"op": op, "limit": limit, "value": values[name],
                   "met": bool(met(values[name], op, limit))}
            for name, op, limit in TARGETS if name in values}


def many_values(m):
    sdf = {x["n"]: x for x in m["sdf"]}
    ana = {x["n"]: x for x in m["analytic"]}
    out = {}
    for kind, name in (("sdf", "1-sphere frame"), ("sdf_path", "1-sphere sdf_path frame"),
                       ("sdf on a native floor", "1-sphere frame on a native floor")):
        o = m["other_scenes"].get(kind)
        if o is not None:
            # Alone before and after (the other scene deleted) bracket the beside frame in
            # time: their mean cancels a load drifting linearly over the three.
            alone = 0.5 * (o["alone_ms"] + o["after_delete_ms"])
            out[f"{name} beside a 256-sphere scene / alone"] = o["beside_256_ms"] / alone
    for n in (64, 256):
        if n in sdf:
            out[f"N={n} first frame s"] = sdf[n]["first_s"]
            out[f"N={n} time / analytic"] = sdf[n]["ms"] / ana[n]["ms"]
    if 1 in sdf and 256 in sdf:
        out["N=256 growth / analytic growth (from N=1)"] = (
            (sdf[256]["ms"] / sdf[1]["ms"]) / (ana[256]["ms"] / ana[1]["ms"]))
    return out


def provenance():
    """mitsdf's version, and the commit when mitsdf is an editable install of a git checkout
    (the installer's direct_url.json, PEP 610, says where it came from)."""
    from importlib import metadata
    from urllib.parse import unquote, urlparse
    dist = metadata.distribution("mitsdf")
    commit = None
    try:
        info = json.loads(dist.read_text("direct_url.json") or "{}")
        if info.get("dir_info", {}).get("editable") and info["url"].startswith("file:"):
            src = unquote(urlparse(info["url"]).path)
            git = subprocess.run(["git", "-C", src, "describe", "--always", "--dirty"],
                                 capture_output=True, text=True, timeout=30)
            commit = git.stdout.strip() or None
    except Exception:
        commit = None
    return dist.version, commit


def meta(tiny, out, **config):
    version, commit = provenance()
    command = "mitsdf bench" + (" --tiny" if tiny else "") + f" --out {out}"
    return {"command": command, "mitsdf": version, "commit": commit,
            "date": time.strftime("%Y-%m-%d %H:%M"), "tiny": tiny,
            "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
            "cores": os.cpu_count(), "threads": dr.thread_count(),
            "llvm": ".".join(map(str, dr.detail.llvm_version())),
            "mitsuba": mi.__version__, "drjit": dr.__version__,
            "accurate": ACCURATE, "defaults": dataclasses.asdict(TracerSettings()), "simd_width": SIMD_WIDTH,
            **config}


def progress(label):
    sys.stderr.write(f"\rbench: {label[:70]:<70}")
    sys.stderr.flush()


def plots(results, out):
    """Writes out/pareto.png; the files written (none without matplotlib)."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    rows = results["workloads"]["full scene"]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    groups = sorted({r["group"] for r in rows})
    for g in groups:
        pts = [r for r in rows if r["group"] == g]
        ax.scatter([r["ms"] for r in pts], [max(r["rmse"], 1e-7) for r in pts], label=g, s=22)
    front = pareto(rows)
    ax.plot([r["ms"] for r in front], [max(r["rmse"], 1e-7) for r in front], "k--", lw=0.8,
            label="Pareto front")
    for r in front:
        ax.annotate(r["label"], (r["ms"], max(r["rmse"], 1e-7)), fontsize=6)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("ms per frame (median)")
    ax.set_ylabel("image RMSE vs high-accuracy render")
    ax.set_title("full scene, 1 spp: time against error")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "pareto.png"), dpi=110)
    plt.close(fig)
    return ["pareto.png"]


def pareto(rows):
    pts = sorted(rows, key=lambda r: (r["ms"], r["rmse"]))
    front, best = [], float("inf")
    for r in pts:
        if r["rmse"] < best:
            front.append(r)
            best = r["rmse"]
    return front


def bench_command(args):
    run(args.out, tiny=args.tiny)
    print(os.path.join(args.out, "README.md"))
    return 0
