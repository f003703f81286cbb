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


def pick(rows, rmse_max, disagree_max):
    ok = [r for r in rows if r["rmse"] <= rmse_max and r["disagree"] <= disagree_max and r["finite"]]
    return min(ok, key=lambda r: r["ms"]) if ok else None


def write_report(r, out):
    m = r["meta"]
    lines = [
        "# mitsdf: speed against accuracy",
        "",
        f"Produced by `{m['command']}` at commit `{m['commit']}` on {m['date']} "
        f"({m['machine']}, {m['threads']} Dr.Jit threads, LLVM {m['llvm']}, mitsuba "
        f"{m['mitsuba']}, drjit {m['drjit']}, variant llvm_ad_rgb). Regenerate with "
        "`.venv/bin/mitsdf bench` (about 10 minutes); `--tiny` is the CI smoke run and its "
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
    preview = pick(full, 2e-2, 1e-2)
    final = pick(full, 2e-3, 1e-3)
    d = full[0]
    if preview:
        lines.append(f"- **Previews**: `{preview['label']}` is the fastest setting with image RMSE "
                     f"<= 2e-2 ({preview['ms']:.0f} ms against {d['ms']:.0f} ms for the defaults).")
    if final:
        lines.append(f"- **Final frames**: `{final['label']}` is the fastest setting with RMSE <= 2e-3 "
                     f"and hit/miss disagreement <= 1e-3 ({final['ms']:.0f} ms).")
    unsafe = [x for x in full if x["group"] == "lipschitz" and x["label"] != "default"]
    if unsafe:
        worst = max(unsafe, key=lambda x: x["disagree"])
        lines.append(f"- **Distortion**: stepping past the Lipschitz bound (`{worst['label']}`) "
                     f"raises hit/miss disagreement to {worst['disagree']:.2e} (defaults "
                     f"{d['disagree']:.2e}): the seed's black spots. Keep `lipschitz_scale` = 1.")
    graze = r["workloads"].get("grazing plane (distorted)")
    if graze:
        low = [x for x in graze if x["group"] == "max_steps"]
        if low:
            lo = min(low, key=lambda x: x["ms"])
            lines.append(f"- **Extreme scenes** (grazing, far): `{lo['label']}` disagrees on "
                         f"{lo['disagree']:.2e} of the rays against {graze[0]['disagree']:.2e} at "
                         "the defaults; the step cap, not epsilon, decides them, and relaxation "
                         "with its fallback is the cheaper lever.")
    lines.append("")
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write("\n".join(lines))
