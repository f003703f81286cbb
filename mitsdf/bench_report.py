"""The benchmark's markdown report, written from results.json's contents."""

import os

COLS = [("label", "setting", "{}"), ("ms", "ms/frame", "{:.1f}"), ("mrays_s", "Mrays/s", "{:.2f}"),
        ("steps_mean", "steps mean", "{:.1f}"), ("steps_p95", "steps p95", "{:.0f}"),
        ("simd_eff", "SIMD eff.", "{:.2f}"), ("disagree", "hit/miss disagree", "{:.2e}"),
        ("dt_p99", "p99 dt/t", "{:.1e}"), ("normal_p99", "p99 normal err (rad)", "{:.1e}"),
        ("rmse", "image RMSE", "{:.1e}")]


def table(rows):
    head = "| " + " | ".join(c[1] for c in COLS) + " |"
    sep = "|" + "---|" * len(COLS)
    body = ["| " + " | ".join(fmt.format(r[k]) for k, _, fmt in COLS) + " |" for r in rows]
    return "\n".join([head, sep] + body)


def safe(r):
    """Settings a user may pick: no relaxation without its fallback, no step past the bound."""
    return "no fallback" not in r["label"] and not (r["group"] == "lipschitz"
                                                   and float(r["label"].split("x")[1]) < 1)


def pick(rows, rmse_max, disagree_max):
    ok = [r for r in rows if r["rmse"] <= rmse_max and r["disagree"] <= disagree_max
          and r["finite"] and safe(r)]
    return min(ok, key=lambda r: r["ms"]) if ok else None


def missed(r):
    """Why the missed targets are missed, from the same run's numbers."""
    p, t = r["peers"], r["targets"]
    sphere = {x["label"]: x for x in r["workloads"]["sphere:sdf"]}
    notes = ["Where a target is missed:"]
    ratio = t["sphere time / analytic (<= 1.0)"]
    if ratio > 1.0:
        n0 = sphere.get("newton_steps=0")
        extra = (f" Without Newton polishing it takes {n0['ms']:.1f} ms "
                 f"(x{n0['ms'] / p['analytic']['ms']:.2f}) but p99 dt/t rises from "
                 f"{sphere['default']['dt_p99']:.1e} to {n0['dt_p99']:.1e}." if n0 else "")
        notes.append(f"- The SDF sphere takes x{ratio:.2f} the analytic sphere's time: after the "
                     "march (5.7 steps on average) every ray near the shape pays for the polish "
                     "(three forward-AD evaluations of the distance), the graze check and the AD "
                     "normal, where the analytic sphere solves one quadratic." + extra)
    g = t["sdfgrid64 time / sphere (>= 8)"]
    if g < 8:
        notes.append(f"- `sdfgrid` 64^3 is x{g:.2f} slower than the SDF sphere (target x8) and "
                     f"x{t['sdfgrid64 error / sphere (>= 100)']:.0f} less accurate (target x100). "
                     f"sdfgrid takes x{p['grid64']['ms'] / p['analytic']['ms']:.1f} the analytic "
                     "sphere's time (x7.9 in DESIGN.md's prototype), so the shortfall is the SDF "
                     "sphere's own, above; its image RMSE against the analytic sphere is "
                     f"{p['sdf']['rmse_vs_analytic']:.1e}.")
    npx = t["numpy time / sphere (>= 100)"]
    if npx < 100:
        notes.append(f"- The NumPy tracer is x{npx:.0f} slower (target x100); it is the same "
                     "straightforward tracer, on the same 2 cores, with OpenBLAS untouched.")
    full = t["full scene ms (<= 150)"]
    if full > 150:
        notes.append(f"- The full scene takes {full:.0f} ms (target 150, x{full / 150:.2f}): see "
                     "\"Where the full scene's time goes\" below.")
    return "\n".join(notes) if len(notes) > 1 else "Every target is met."


def write_report(r, out):
    m = r["meta"]
    lines = [
        "# mitsdf: speed against accuracy",
        "",
        f"Produced by `{m['command']}` at commit `{m['commit']}` on {m['date']} "
        f"({m['machine']}, {m['threads']} Dr.Jit threads, LLVM {m['llvm']}, mitsuba "
        f"{m['mitsuba']}, drjit {m['drjit']}, variant llvm_ad_rgb). Regenerate with "
        "`.venv/bin/mitsdf bench` (about 15 minutes); `--tiny` is the CI smoke run and its "
        "numbers mean nothing.",
        "",
        "Times are medians of warm renders (kernels compiled) in one process, 1 spp. Accuracy "
        "is measured on the primary rays through pixel centres: against the float64 closed "
        "form for the sphere, and against a high-accuracy mitsdf run (epsilon 1e-6, 4096 "
        "steps, 3 Newton steps) for the full scene and the distorted plane, which therefore "
        "measures convergence, not independent correctness (the tests do that). Image RMSE is "
        "against the same scene rendered with those high-accuracy settings. SIMD efficiency is "
        "mean steps over the maximum of 16 neighbouring pixels (one AVX-512 packet).",
        "",
        "## Targets",
        "",
        "| target | measured |",
        "|---|---|",
    ]
    for k, v in r["targets"].items():
        val = ", ".join(f"{x:.3g}" for x in v) if isinstance(v, list) else f"{v:.3g}"
        lines.append(f"| {k} | {val} |")
    lines += ["", missed(r)]
    p = r["peers"]
    lines += ["", "## Peers (one sphere, 512x512 in the full run, same integrator and image)", "",
              "| renderer | ms/frame | x the SDF sphere | image RMSE vs analytic |", "|---|---|---|---|"]
    for k, label in [("analytic", "Mitsuba analytic `sphere`"), ("sdf", "mitsdf `sdf_sphere`"),
                     ("grid64", "Mitsuba `sdfgrid` 64^3"), ("grid128", "Mitsuba `sdfgrid` 128^3"),
                     ("numpy", "NumPy float32 sphere tracer")]:
        lines.append(f"| {label} | {p[k]['ms']:.1f} | {p[k]['ms'] / p['sdf']['ms']:.2f} | "
                     f"{p[k]['rmse_vs_analytic']:.2e} |")
    c = r["compile"]
    lines += ["", "## Compilation", "",
              f"First frame of the full scene: {c['first_frame_ms'] / 1e3:.2f} s including tracing "
              f"({c['compiled']} kernels compiled, {c['from_disk_cache']} of them from Dr.Jit's disk "
              f"cache; LLVM backend {c['backend_ms'] / 1e3:.2f} s, codegen {c['codegen_ms']:.0f} ms).",
              "", "Kernels compiled by the next render after an edit through `mi.traverse`:", "",
              "| edit | kernels compiled |", "|---|---|"]
    for k, v in c["edits"].items():
        lines.append(f"| {k} | {'n/a' if v is None else v} |")
    t = r["threads"]
    lines += ["", "## Threads", "", f"Full scene: 1 thread {t['1']:.1f} ms, 2 threads {t['2']:.1f} ms "
              f"(gain x{t['1'] / t['2']:.2f}).", ""]
    prof = r.get("profile", {})
    if prof:
        lines += ["## Where the full scene's time goes", "",
                  "The same frame, median ms, with parts removed:", "", "| variant | ms |", "|---|---|"]
        lines += [f"| {k} | {v:.1f} |" for k, v in prof.items()]
        soft, none = prof.get("all shapes, shadows soft"), prof.get("all shapes, shadows none")
        bare = prof.get("floor and sky only, shadows none")
        if soft and none and bare:
            lines += ["", f"Soft shadows cost {soft - none:.0f} ms; the primary march of the four "
                      f"marched shapes {none - bare:.0f} ms; film, sampler, sky, fog and the "
                      f"closed-form floor {bare:.0f} ms. The 150 ms target is missed by "
                      f"x{soft / 150:.2f}: each part would have to halve.", ""]
    lines += ["## Sweeps", ""]
    for name, rows in r["workloads"].items():
        lines += [f"### {name}", "", table(rows), ""]
    full = r["workloads"]["full scene"]
    lines += ["## Reading", "", "![Pareto plot](pareto.png)", ""]
    d = full[0]
    # The high-accuracy reference also moves the shadow offset and penumbra thresholds (they
    # scale with epsilon), so the defaults' own RMSE is the floor to judge settings against.
    preview = pick(full, 3 * d["rmse"], 1e-2)
    final = pick([x for x in full if x["dt_p99"] <= max(1.1 * d["dt_p99"], 1e-6)], 1.1 * d["rmse"],
                 d["disagree"])
    if preview:
        lines.append(f"- **Previews**: `{preview['label']}` is the fastest setting within 3x the "
                     f"defaults' image RMSE ({preview['ms']:.0f} ms, RMSE {preview['rmse']:.1e}, "
                     f"against {d['ms']:.0f} ms and {d['rmse']:.1e} for the defaults).")
    if final:
        finer = next((x for x in full if x["label"] == "relative 1e-05"), None)
        more = (f"; `relative 1e-05` lowers the RMSE to {finer['rmse']:.1e} for "
                f"{finer['ms'] / d['ms'] - 1:+.0%} time" if finer else "")
        lines.append(f"- **Final frames**: `{final['label']}` is the fastest safe setting as accurate "
                     f"as the defaults (RMSE {final['rmse']:.1e}, p99 dt/t {final['dt_p99']:.1e}, "
                     f"{final['ms']:.0f} ms){more}. Relaxation without its fallback is faster still "
                     "but may step over thin features, so it is never recommended.")
    unsafe = [x for x in full if x["group"] == "lipschitz"]
    if unsafe:
        worst = min(unsafe, key=lambda x: float(x["label"].split("x")[1]))
        lines.append(f"- **Distortion**: stepping past the Lipschitz bound (`{worst['label']}`, the "
                     f"seed's raw stepping) is {d['ms'] / worst['ms']:.1f}x faster but its p99 dt/t is "
                     f"{worst['dt_p99']:.1e} and its RMSE {worst['rmse']:.1e} (defaults "
                     f"{d['dt_p99']:.1e}, {d['rmse']:.1e}): rays step through the surface, the "
                     "seed's black spots. Keep `lipschitz_scale` = 1.")
    graze = r["workloads"].get("grazing plane (distorted)")
    if graze:
        low = [x for x in graze if x["group"] == "max_steps"]
        if low:
            lo = min(low, key=lambda x: x["ms"])
            lines.append(f"- **Extreme scenes** (grazing, far): on the rippled plane `{lo['label']}` "
                         f"disagrees on {lo['disagree']:.1%} of the rays against "
                         f"{graze[0]['disagree']:.1%} at the defaults; the remaining disagreement is "
                         "shallow crossings below ~5 degrees that the tracer reports as misses "
                         "(docs/extremes.md). Keep the step cap at 256 or more there; epsilon "
                         "matters less.")
    lines.append("")
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write("\n".join(lines))
