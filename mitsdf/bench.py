"""``mitsdf bench``: the speed/accuracy study. Writes docs/bench/README.md, results.json and
plots. Benchmarks are not tests: CI runs ``--tiny`` only to prove the study still runs.

Method: every time is the median of several renders in this process after a warm-up render
(kernels compiled), ratios are taken between workloads timed in the same run. Accuracy is
measured on the primary rays through pixel centres, against float64 closed forms where one
exists (sphere, plane) and otherwise against a high-accuracy mitsdf run (noted as such).
"""

import json
import os
import platform
import statistics
import subprocess
import time

import drjit as dr
import mitsuba as mi
import numpy as np

import mitsdf
from mitsdf.extremes import sphere_clear, sphere_t
from mitsdf.numpy_rays import hits
from mitsdf.tracer import TracerSettings

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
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


def full_scene_workload(width, height):
    scene = mi.load_file(os.path.join(ROOT, "scenes", "showcase.xml"),
                         width=str(width), height=str(height), spp="1")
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
                self._ref = mitsdf_hits(self.scene, o, d, TracerSettings(**ACCURATE))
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
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -o[:, 1] / d[:, 1]
    t = np.where(t > 0, t, np.inf)
    return t, np.tile([0.0, 1.0, 0.0], (len(o), 1)), np.ones(len(o), bool)


def mitsdf_hits(scene, o, d, settings):
    t, n, _ = hits(scene, o, d, settings)
    return t, n, np.ones(len(o), bool)


# ---- measuring -------------------------------------------------------------------------------

def render(scene, integrator):
    img = mi.render(scene, integrator=integrator, seed=0, spp=1)
    dr.eval(img)
    dr.sync_thread()
    return np.array(img)


def timed(fn, runs):
    fn()                                   # warm-up: trace and compile
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def measure(work, settings, runs, reference_image):
    integ = work.integrator(settings)
    ms = timed(lambda: render(work.scene, integ), runs)
    img = render(work.scene, integ)
    steps = render(work.scene, work.integrator(settings, aovs="steps"))[:, :, -1]
    t_ref, n_ref, clear = work.reference_hits()
    o, d = work.rays
    t, n, _ = mitsdf_hits(work.scene, o, d, settings)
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


def simd_efficiency(steps, width=16):
    """Mean steps over the packet's maximum, packets of ``width`` neighbouring pixels (the
    LLVM backend's 16-wide AVX-512 lanes)."""
    flat = steps.reshape(-1)
    flat = flat[: flat.size // width * width].reshape(-1, width)
    peak = flat.max(1)
    busy = peak > 0
    return float(flat[busy].mean() / peak[busy].mean()) if busy.any() else 1.0


def sweeps(tiny, pixel_angle):
    """(group, label, overrides) of the study; --tiny keeps one point to prove the path."""
    if tiny:
        return [("max_steps", "max_steps=16", {"max_steps": 16})]
    pts = [("max_steps", f"max_steps={m}", {"max_steps": m})
           for m in ((16, 256) if tiny else (8, 16, 32, 64, 128, 256, 512))]
    pts += [("epsilon", f"relative {e:g}", {"epsilon": e})
            for e in ((1e-2, 1e-4) if tiny else (1e-2, 1e-3, 1e-4, 1e-5))]
    pts += [("epsilon", f"absolute {e:g}", {"epsilon": e, "epsilon_mode": "absolute"})
            for e in ((1e-3,) if tiny else (1e-2, 1e-3, 1e-4))]
    pts += [("epsilon", f"footprint x{f:g}", {"epsilon": f * pixel_angle})
            for f in ((1.0,) if tiny else (0.25, 1.0, 4.0))]
    pts += [("relaxation", f"w={w:g}{'' if fb else ' no fallback'}",
             {"relaxation": w, "relaxation_fallback": fb})
            for w in ((1.5,) if tiny else (1.2, 1.5, 1.8)) for fb in (True, False)]
    pts += [("normals", "AD", {"normals": "ad"})]
    pts += [("normals", f"FD h={h:g}", {"normals": "fd", "fd_step": h})
            for h in ((1e-3,) if tiny else (1e-2, 1e-3, 1e-5))]
    pts += [("newton", f"newton_steps={k}", {"newton_steps": k})
            for k in ((0,) if tiny else (0, 1, 3))]
    pts += [("lipschitz", f"L x{s:g}", {"lipschitz_scale": s})
            for s in ((0.5,) if tiny else (0.3, 0.5, 0.75, 1.5))]
    return pts


# ---- the study -------------------------------------------------------------------------------

def run(tiny=False, out="docs/bench"):
    mi.set_variant("llvm_ad_rgb")
    mitsdf.register()
    runs = 2 if tiny else 7
    res = 64 if tiny else 512
    full = (128, 72) if tiny else (1280, 720)
    graze = (96, 54) if tiny else (640, 360)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    results = {"meta": meta(tiny), "workloads": {}, "peers": {}, "targets": {}}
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
        ref_img = render(work.scene, work.integrator(TracerSettings(**ACCURATE)))
        rows = [dict(group="default", label="default", **measure(work, default, runs, ref_img))]
        for group, label, over in sweeps(tiny, angle):
            if group == "lipschitz" and work.name.startswith("sphere"):
                continue                     # an undistorted sphere has L = 1 either way
            rows.append(dict(group=group, label=label,
                             **measure(work, TracerSettings.make(None, **over), runs, ref_img)))
            progress(f"{work.name}: {label}")
        results["workloads"][work.name] = rows

    # ---- peers on the sphere workload
    results["peers"] = peers(res, runs)
    progress("peers")

    # ---- threads, and where the full scene's time goes
    results["threads"] = threads(work_full, runs)
    results["profile"] = profile(full, runs)
    progress("profile")
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    results["targets"] = targets(results)
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "results.json"), "w") as f:
        json.dump(results, f, indent=1)
    plots(results, out)
    from mitsdf.bench_report import write_report
    write_report(results, out)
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
    for kind in ("analytic", "sdf", "grid64", "grid128"):
        work = analytic if kind == "analytic" else sphere_workload(kind, res)
        integ = work.integrator(TracerSettings())
        ms = timed(lambda: render(work.scene, integ), runs)
        img = render(work.scene, integ)
        rows[kind] = {"ms": ms, "rmse_vs_analytic": float(np.sqrt(np.mean((img - ref_img) ** 2)))}
    from mitsdf.numpy_tracer import render_sphere
    np_runs = 1 if runs <= 2 else 3
    args = dict(width=res, height=res, radius=1.0, albedo=ALBEDO, ambient=0.05,
                light_dir=LIGHT["direction"], irradiance=LIGHT["irradiance"], **SPHERE_CAM)
    ms = timed(lambda: render_sphere(**args), np_runs)
    img = render_sphere(**args)
    rows["numpy"] = {"ms": ms, "rmse_vs_analytic": float(np.sqrt(np.mean((img - ref_img[:, :, :3]) ** 2)))}
    return rows


def threads(work, runs):
    out = {}
    integ = work.integrator(TracerSettings())
    before = dr.thread_count()
    for n in (1, 2):
        dr.set_thread_count(n)
        out[str(n)] = timed(lambda: render(work.scene, integ), runs)
    dr.set_thread_count(before)
    return out


def profile(size, runs):
    """The full scene's time by part: the same frame with shadows off, hard and soft, and
    without each SDF shape (shadows off)."""
    import re
    text = open(os.path.join(ROOT, "scenes", "showcase.xml")).read()
    stage = os.path.join(ROOT, "scenes", "include", "stage.xml")
    ids = re.findall(r'<shape type="sdf_[a-z]+" id="([a-z]+)">', text)
    out = {}

    def frame(xml, shadows):
        scene = mi.load_string(xml.replace("include/stage.xml", stage), width=str(size[0]),
                               height=str(size[1]), spp="1")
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


def targets(r):
    p = r["peers"]
    full = r["workloads"]["full scene"][0]
    sphere = r["workloads"]["sphere:sdf"][0]
    g64 = p["grid64"]
    edits = r["compile"]["edits"]
    return {
        "sphere time / analytic (<= 1.0)": p["sdf"]["ms"] / p["analytic"]["ms"],
        "sdfgrid64 time / sphere (>= 8)": g64["ms"] / p["sdf"]["ms"],
        "sdfgrid64 error / sphere (>= 100)": g64["rmse_vs_analytic"] / max(p["sdf"]["rmse_vs_analytic"], 1e-12),
        "numpy time / sphere (>= 100)": p["numpy"]["ms"] / p["sdf"]["ms"],
        "full scene ms (<= 150)": full["ms"],
        "first frame s (<= 3)": r["compile"]["first_frame_ms"] / 1e3,
        "kernels recompiled by edits (0)": sum(v for v in edits.values() if v is not None),
        "sphere accuracy: disagree, p99 dt/t": [sphere["disagree"], sphere["dt_p99"]],
    }


def meta(tiny):
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                                capture_output=True, text=True).stdout.strip()
    except Exception:
        commit = "unknown"
    return {"command": "mitsdf bench" + (" --tiny" if tiny else ""), "commit": commit,
            "date": time.strftime("%Y-%m-%d %H:%M"), "tiny": tiny,
            "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
            "threads": dr.thread_count(), "llvm": ".".join(map(str, dr.detail.llvm_version())),
            "mitsuba": mi.__version__, "drjit": dr.__version__}


def progress(label):
    import sys
    sys.stderr.write(f"\rbench: {label[:70]:<70}")
    sys.stderr.flush()


def plots(results, out):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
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


def pareto(rows):
    pts = sorted(rows, key=lambda r: (r["ms"], r["rmse"]))
    front, best = [], float("inf")
    for r in pts:
        if r["rmse"] < best:
            front.append(r)
            best = r["rmse"]
    return front


def bench_command(args):
    run(tiny=args.tiny, out=args.out)
    print(os.path.join(args.out, "README.md"))
    return 0
