"""``mitsdf bench --out DIR``: the speed/accuracy study. Writes DIR/README.md, results.json
and, with matplotlib, pareto.png (docs/bench in the repository), and nothing else.
Benchmarks are not tests: CI runs ``--tiny`` only to prove the study still runs.

Method: every time is the median of several renders in this process after a warm-up render
(kernels compiled), ratios are taken between workloads timed in the same run. Accuracy is
measured on the primary rays through pixel centres, against float64 closed forms where one
exists (sphere, plane) and otherwise against a high-accuracy mitsdf run (noted as such).
"""

import dataclasses
import json
import os
import platform
import subprocess
import sys
import time

import drjit as dr
import mitsuba as mi
import numpy as np

import mitsdf
from mitsdf.trace.tracer import PRESETS, TracerSettings
from mitsdf_studies import cornell_alone, distorted_derivatives, frozen, many, warp_trade
from mitsdf_studies.gradient_cost import gradient_cost
from mitsdf_studies.peers import path_peer, peers
from mitsdf_studies.profile import profile, sphere_breakdown, threads
from mitsdf_studies.bench_report import write_report
from mitsdf_studies.timing import progress, render, timed
from mitsdf_studies.workloads import (ACCURATE, T, full_scene_workload, grazing_workload,
                                      sphere_workload)
from mitsdf_studies.rays import hits_and_steps



# ---- measuring -------------------------------------------------------------------------------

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
    results["cornell_alone"] = cornell_alone.run(64 if tiny else 256, 4 if tiny else 16, runs)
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
    results["sphere_breakdown"] = sphere_breakdown(res, runs)
    progress("distorted derivatives")
    results["distorted"] = distorted_derivatives.run(tiny=tiny)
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


# (name, comparison, limit) of the study's targets; results["targets"] holds each one's
# measured value, and the report says which are met.
TARGETS = [
    ("sphere time / analytic", "<=", 1.0),
    ("sphere time / analytic, sdf_phong's default (soft) shadows", "<=", 1.0),
    ("sdfgrid64 time / sphere", ">=", 8.0),
    ("sdfgrid64 error / sphere", ">=", 100.0),
    ("numpy time / sphere", ">=", 100.0),
    ("sdf_path Cornell time / path", "<=", 1.0),
    ("full scene ms", "<=", 150.0),
    ("first frame s", "<=", 3.0),
    ("kernels recompiled by edits", "==", 0),
    ("gradient render / primal (512^2 sphere)", "<=", 4.0),
    ("N=64 first frame s", "<=", 3.0),
    ("N=256 first frame s", "<=", 3.0),
    ("N=64 time / analytic", "<=", 1.5),
    ("N=256 time / analytic", "<=", 1.5),
    ("warp gradient / plain gradient, cheapest setting within 2% error", "<=", 4.0),
    ("warp error at the default settings", "<=", 0.02),
    ("warp gradient / plain gradient at the default settings", "<=", 4.0),
    ("distorted sphere derivatives (beta, alpha, radius), largest error vs FD", "<=", 0.03),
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
    values["sphere time / analytic, sdf_phong's default (soft) shadows"] = (
        p["sdf_soft"]["ms"] / p["analytic_soft"]["ms"])
    cost, _ = warp_trade.cost_at_error(r["warp"])
    if "interleaved" in r["warp"]:
        cost = r["warp"]["interleaved"]["ratio"]
    if cost is not None:
        values["warp gradient / plain gradient, cheapest setting within 2% error"] = cost
    default = [row for row in r["warp"]["rows"] if row.get("default")]
    if default:
        # Interleaved, as the cheapest setting's (warp_trade times the default row so whenever
        # it has one). Until 2a94998 the table's row: beside the default's renders the plain
        # ones ran twice as slow, 19.4 against 9.2 ms forward; the cause was np.linalg.inv in
        # each shape edit, whose LAPACK threads stalled right after the warp's kernels (see
        # mitsdf.platform.kernel_data.inverse).
        values["warp gradient / plain gradient at the default settings"] = (
            r["warp"]["interleaved_default"]["ratio"])
        values["warp error at the default settings"] = default[0]["rel_error"]
    values["distorted sphere derivatives (beta, alpha, radius), largest error vs FD"] = max(
        row["rel_error"] for row in r["distorted"]["rows"].values())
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
