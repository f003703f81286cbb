"""The benchmark's markdown report, written from results.json's contents."""

import os

from mitsdf_studies.cornell_alone import FORCED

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


def goal(target):
    return f"{target['op']} {target['limit']:g}"


def sphere_default(r):
    return r["workloads"]["sphere:sdf"][0]


def _kernels(rows, mine, peer):
    """What Dr.Jit's kernel history says of a ratio of frame times: the kernels' own ratio,
    and the rest of each frame (tracing in Python, launches)."""
    a, b = rows[mine], rows[peer]
    if "kernel_ms" not in a or "kernel_ms" not in b:
        return ""
    return (f" Its kernels take x{a['kernel_ms'] / b['kernel_ms']:.2f} the peer's "
            f"({a['kernel_ms']:.2f} against {b['kernel_ms']:.2f} ms, Dr.Jit's kernel history); "
            f"the rest of the frame, {a['ms'] - a['kernel_ms']:.2f} against "
            f"{b['ms'] - b['kernel_ms']:.2f} ms, is tracing in Python and launching.")


# Why an SDF shape's frame traces longer than a native one's (the sphere notes).
TRACED_IN_PYTHON = (" mitsdf's query is Python, traced on every frame; Mitsuba's shapes are "
                    "traced in C++.")


def _alone(ca):
    if not ca:
        return ""
    c = ca["ms"]
    return (f" With each scene alone in a process (\"Path tracing\" below) `sdf_path` took "
            f"x{c['sdf_path'] / c['path']:.2f} `path` with the lookup and "
            f"x{c[FORCED] / c['path']:.2f} with Mitsuba's call forced (the lookup's cost: "
            f"x{c['sdf_path'] / c[FORCED]:.2f}).")


def missed(r):
    """Why the missed targets are missed, from the same run's numbers."""
    p, t, m = r["peers"], r["targets"], r["meta"]
    sphere = {x["label"]: x for x in r["workloads"]["sphere:sdf"]}
    newton = m["defaults"]["newton_steps"]
    notes = []
    traced = p["sdf_traced"]["ms"] / p["analytic"]["ms"]
    if not t["sphere time / analytic"]["met"]:
        ratio = t["sphere time / analytic"]["value"]
        notes.append(f"- The SDF sphere takes x{ratio:.2f} the analytic sphere's time in its "
                     "closed form (one float64 quadratic, as Mitsuba's sphere solves, plus "
                     "mitsdf's own normal and uv)." + _kernels(p, "sdf", "analytic")
                     + TRACED_IN_PYTHON)
    n0 = sphere.get("newton_steps=0")
    extra = (f" Without Newton polishing it takes {n0['ms']:.1f} ms "
             f"(x{n0['ms'] / p['analytic']['ms']:.2f}) but p99 dt/t rises from "
             f"{sphere['default']['dt_p99']:.1e} to {n0['dt_p99']:.1e}." if n0 else "")
    notes.append(f"- For the tracer itself: sphere-traced (`closed_form` false), the SDF "
                 f"sphere takes x{traced:.2f} the analytic sphere's time: after the march "
                 f"({sphere['default']['steps_mean']:.1f} steps on average) every ray near the "
                 f"shape pays for the polish ({newton} Newton iterations, each a forward-AD "
                 "evaluation of the distance), the graze check and the AD normal." + extra)
    g, e = t["sdfgrid64 time / sphere"], t["sdfgrid64 error / sphere"]
    if not (g["met"] and e["met"]):
        notes.append(f"- `sdfgrid` 64^3 is x{g['value']:.2f} slower than the SDF sphere (target "
                     f"{goal(g)}) and x{e['value']:.0f} less accurate (target {goal(e)}). "
                     f"sdfgrid takes x{p['grid64']['ms'] / p['analytic']['ms']:.1f} the analytic "
                     "sphere's time; the SDF sphere's image RMSE against the analytic sphere is "
                     f"{p['sdf']['rmse_vs_analytic']:.1e}.")
    npx = t["numpy time / sphere"]
    if not npx["met"]:
        notes.append(f"- The NumPy tracer is x{npx['value']:.0f} slower (target {goal(npx)}); "
                     f"it is the same straightforward tracer, on the same {m['cores']} cores, "
                     "with OpenBLAS untouched.")
    full = t["full scene ms"]
    if not full["met"]:
        notes.append(f"- The full scene takes {full['value']:.0f} ms (target {goal(full)}, "
                     f"x{full['value'] / full['limit']:.2f}): see \"Where the full scene's time goes\" "
                     "below.")
    sp = t["sdf_path Cornell time / path"]
    if not sp["met"]:
        pp = r["path"]
        notes.append(f"- `sdf_path` on the Cornell box takes x{sp['value']:.2f} the time of "
                     f"Mitsuba's `path` (target {goal(sp)}). On the native box, Mitsuba's own "
                     f"Python `prb` takes x{pp['prb']['ms'] / pp['path']['ms']:.2f} and "
                     f"`sdf_path` x{pp['sdf_path native']['ms'] / pp['path']['ms']:.2f}; the SDF "
                     f"shapes add x{pp['sdf_path']['ms'] / pp['sdf_path native']['ms']:.2f} "
                     "over `sdf_path` on native shapes (see \"Path tracing\" below)."
                     + _kernels(pp, "sdf_path", "path") + _alone(r.get("cornell_alone")))
    soft = t.get("sphere time / analytic, sdf_phong's default (soft) shadows")
    sb = r.get("sphere_breakdown")
    if soft and not soft["met"] and sb:
        ms = list(sb["ms"].values())
        shadow = ms[4] - ms[1]
        native = p["analytic_soft"]["ms"] - p["analytic"]["ms"]
        notes.append(f"- Under `sdf_phong`'s default soft shadows the SDF sphere takes "
                     f"x{soft['value']:.2f} the analytic one. Its penumbra is in closed form "
                     "(`mitsdf.trace.penumbras`: the exact minimum of k h / t along the shadow ray, "
                     "one float32 evaluation, only in packets holding a lit lane) and costs "
                     f"{shadow:.1f} ms at {sb['res']}^2, where "
                     f"a native shape casts a hard shadow, one ray test ({native:.1f} ms); the "
                     "closed-form hit itself is at x{0:.2f}.".format(
                         t["sphere time / analytic"]["value"])
                     + _kernels(p, "sdf_soft", "analytic_soft") + TRACED_IN_PYTHON)
    wc = t.get("warp gradient / plain gradient, cheapest setting within 2% error")
    we = t.get("warp error at the default settings")
    wd = t.get("warp gradient / plain gradient at the default settings")
    if wd and not wd["met"]:
        notes.append(
            f"- The warp at its defaults costs x{wd['value']:.2f} the plain gradient render "
            "(target <= 4; timed interleaved): each sample evaluates the field at three film "
            "positions (the sample and, for the divergence, forward differences), each of "
            "the 16 points a distance, a gradient and a three-distance Newton step. Fewer "
            "points trade error (the table); `warp_grid` trades a bias of O(g).")
    if (wc and not wc["met"]) or (we and not we["met"]):
        wt = r["warp"]
        cost = f"x{wc['value']:.1f}" if wc else "more than x4"
        plain = next(row for row in wt["rows"] if not row["warp"])
        base = 0.5 * (plain["forward_ms"] + plain["reverse_ms"])
        cheapest = min((row for row in wt["rows"] if row["warp"]),
                       key=lambda row: row["forward_ms"] + row["reverse_ms"])
        floor = 0.5 * (cheapest["forward_ms"] + cheapest["reverse_ms"]) / base
        notes.append(
            "- The warp: at `warp_grid` 0 each sample evaluates its field at three film "
            "positions (the sample's is the field, their forward differences its divergence); "
            "at a grid spacing g, each node of a film grid once (interpolated, biased by "
            "O(g)). At each point along "
            "the ray the detached part (a distance, a gradient, three distances along the ray "
            "for the Newton step) is evaluated once and stored for the rays through the "
            "shape's box; the gradient pass adds one attached distance per point. The warp "
            f"costs {cost} the plain gradient at its cheapest setting within 2% (target <= 4). "
            f"Its cheapest row ({cheapest['points']} points, refine {cheapest['refine']}) costs "
            f"x{floor:.1f} ({100 * cheapest['rel_error']:.0f}% off). What does not grow with "
            "the points is the primal sample, the stencil's or grid's rays and the splat's "
            "derivative (one launch, `mitsdf.diff.film_derivative`); what does is the points' "
            "distances and gradients (Dr.Jit's kernel history). The errors are against the mean "
            f"of {len(wt.get('seeds', [1]))} seeds' finite differences at {wt['fd_spp']} spp; "
            "one seed's warp derivative scatters by about 1% at 16 spp, so rows within 1% of "
            "the 2% line are not told apart here.")
    gr = t.get("gradient render / primal (512^2 sphere)")
    g = r.get("gradient", {})
    if gr and not gr["met"] and "gradient_kernel_ms" in g:
        notes.append(f"- The gradient render takes x{gr['value']:.2f} its primal "
                     f"({g['gradient_ms']:.1f} against {g['primal_ms']:.1f} ms, target "
                     f"{goal(gr)}). Its kernels take {g['gradient_kernel_ms']:.1f} ms against "
                     f"the primal's {g['primal_kernel_ms']:.1f} (x"
                     f"{g['gradient_kernel_ms'] / g['primal_kernel_ms']:.2f}: the primal image, "
                     "then the reverse pass through the film and the shading); the rest, "
                     f"{g['gradient_ms'] - g['gradient_kernel_ms']:.1f} against "
                     f"{g['primal_ms'] - g['primal_kernel_ms']:.1f} ms, is tracing and the AD "
                     "traversal in Python, a cost per frame that a smaller primal does not "
                     "shrink.")
    first = t["first frame s"]
    if not first["met"]:
        notes.append(f"- The first frame takes {first['value']:.2f} s (target {goal(first)}): "
                     "see \"Compilation\" below.")
    if not t["kernels recompiled by edits"]["met"]:
        notes.append("- Some edits recompile kernels: see \"Compilation\" below.")
    return "\n".join(["Where a target is missed:"] + notes) if notes else "Every target is met."


def duration(seconds):
    return f"{seconds / 60:.0f} minutes" if seconds >= 90 else f"{seconds:.0f} s"


def write_report(r, out):
    m = r["meta"]
    acc = m["accurate"]
    at = f"at commit `{m['commit']}`" if m["commit"] else f"with mitsdf {m['mitsdf']} (installed, no commit)"
    lines = [
        "# mitsdf: speed against accuracy",
        "",
        f"Produced by `{m['command']}` {at} on {m['date']} "
        f"({m['machine']}, {m['threads']} Dr.Jit threads, LLVM {m['llvm']}, mitsuba "
        f"{m['mitsuba']}, drjit {m['drjit']}, variant llvm_ad_rgb) in {duration(m['seconds'])}. "
        "Regenerate with `mitsdf bench --out DIR`; `--tiny` is the CI smoke run and its numbers "
        "mean nothing.",
        "",
        "Times are medians of warm renders (kernels compiled) in one process, 1 spp. Accuracy "
        "is measured on the primary rays through pixel centres: against the float64 closed "
        "form for the sphere, and against a high-accuracy mitsdf run (epsilon "
        f"{acc['epsilon']:g}, {acc['max_steps']} steps, {acc['newton_steps']} Newton steps) for "
        "the full scene and the distorted plane, which therefore measures convergence, not "
        "independent correctness (the tests do that). Image RMSE is against the same scene "
        "rendered with those high-accuracy settings. SIMD efficiency is mean steps over the "
        f"maximum of {m['simd_width']} neighbouring pixels (the width of an AVX-512 packet).",
        "",
        "## Targets",
        "",
        "| target | measured | met |",
        "|---|---|---|",
    ]
    for k, v in r["targets"].items():
        lines.append(f"| {k} ({goal(v)}) | {v['value']:.3g} | {'yes' if v['met'] else 'no'} |")
    sd = sphere_default(r)
    lines += ["", "Sphere accuracy, sphere-traced at the default settings (an undistorted "
              "sphere is intersected in closed form unless `closed_form` is false): hit/miss "
              f"disagreement {sd['disagree']:.2g}, "
              f"p99 dt/t {sd['dt_p99']:.2g}.", "", missed(r)]
    p = r["peers"]
    res = m["sphere_res"]
    lines += ["", f"## Peers (one sphere, {res}x{res}, same integrator and image)", "",
              "| renderer | ms/frame | x the SDF sphere | image RMSE vs analytic |", "|---|---|---|---|"]
    for k, label in [("analytic", "Mitsuba analytic `sphere`"),
                     ("sdf", "mitsdf `sdf_sphere` (default: closed form)"),
                     ("sdf_traced", "mitsdf `sdf_sphere`, sphere-traced (`closed_form` false)"),
                     ("analytic_soft", "Mitsuba analytic `sphere`, `shadows` soft (a native "
                                       "shape's shadow is one ray test)"),
                     ("sdf_soft", "mitsdf `sdf_sphere`, `shadows` soft (sdf_phong's default: "
                                  "a closed-form penumbra; RMSE against the analytic soft row)"),
                     ("grid64", "Mitsuba `sdfgrid` 64^3"), ("grid128", "Mitsuba `sdfgrid` 128^3"),
                     ("numpy", "NumPy float32 sphere tracer")]:
        lines.append(f"| {label} | {p[k]['ms']:.1f} | {p[k]['ms'] / p['sdf']['ms']:.2f} | "
                     f"{p[k]['rmse_vs_analytic']:.2e} |")
    pp = r["path"]
    pm = pp["meta"]
    lines += ["", f"## Path tracing (Cornell box, {pm['size']}x{pm['size']}, {pm['spp']} spp, "
              f"max_depth {pm['max_depth']})", "",
              "| renderer | ms/frame | x Mitsuba's `path` |", "|---|---|---|",
              ] + [f"| {label} | {pp[k]['ms']:.1f} | {pp[k]['ms'] / pp['path']['ms']:.2f} |"
                   for k, label in (("path", "Mitsuba `path`, native spheres and cube"),
                                    ("prb", "Mitsuba `prb` (Python), native shapes"),
                                    ("sdf_path native", "mitsdf `sdf_path`, native shapes"),
                                    ("sdf_path", "mitsdf `sdf_path`, `sdf_sphere` x2 and "
                                                 "`sdf_box`"))]
    ca = r.get("cornell_alone")
    if ca:
        c = ca["ms"]
        forced = c[FORCED]
        lines += ["", f"Each scene alone in a process of its own (`mitsdf_studies/"
                  f"cornell_alone.py`, {ca['size']}^2, {ca['spp']} spp, runs interleaved): "
                  f"`path` {c['path']:.1f} ms, `sdf_path` on the SDF box {c['sdf_path']:.1f} "
                  f"(x{c['sdf_path'] / c['path']:.2f}), the same with Mitsuba's own call for "
                  f"the native interactions forced {forced:.1f} (x{forced / c['path']:.2f})."]
    g = r["gradient"]
    lines += ["", f"## Gradients ({g['res']}^2 sphere, `sdf_phong`, derivative of the image mean "
              f"with respect to `{g['param']}`)", "",
              f"Primal render {g['primal_ms']:.1f} ms; primal + reverse mode "
              f"{g['gradient_ms']:.1f} ms (x{g['gradient_ms'] / g['primal_ms']:.2f}). Peak memory "
              f"of the process: {g['peak_mb_after_primal']:.0f} MB after the primal renders, "
              f"{g['peak_mb_after_gradient']:.0f} MB after the gradient renders."]
    wt = r["warp"]
    lines += ["", f"## Warp: silhouette-derivative error against time ({wt['res']}^2, "
              f"{wt['spp']} spp, flat-shaded distorted sphere, d/d `{wt['param']}`)", "",
              f"Reference: finite differences at {wt['fd_spp']} spp, h {wt['fd_h']:g}: "
              f"{wt['fd']:.1f}; it and the derivatives are means over the seeds "
              f"{', '.join(str(x) for x in wt.get('seeds', [7]))}. Settings `warp_points`, "
              "`warp_refine` (Newton steps that move each point to its cell's closest "
              "approach), `warp_epsilon` and `warp_grid` (0: the field at every sample; g: at "
              "the nodes of a film grid of g pixels, interpolated) of the integrators "
              "(`mitsdf_studies/warp_trade.py`); the default row in bold.", "",
              "| warp | points | refine | epsilon | grid | derivative | error vs FD | "
              "forward ms | reverse ms | x plain |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    plain = next(row for row in wt["rows"] if not row["warp"])
    base = 0.5 * (plain["forward_ms"] + plain["reverse_ms"])
    for row in wt["rows"]:
        b = "**" if row.get("default") else ""
        cells = [("on" if row["warp"] else "off"), row["points"] or "-",
                 "-" if row.get("refine") is None else row["refine"],
                 row["epsilon"] if row["epsilon"] is not None else "-",
                 "-" if row.get("grid") is None else f"{row['grid']:g}",
                 f"{row['derivative']:.1f}", f"{100 * row['rel_error']:.1f}%",
                 f"{row['forward_ms']:.1f}", f"{row['reverse_ms']:.1f}",
                 f"{0.5 * (row['forward_ms'] + row['reverse_ms']) / base:.1f}"]
        lines.append("| " + " | ".join(f"{b}{c}{b}" for c in cells) + " |")
    for key, what, note in (
            ("interleaved", "The cheapest setting within 2%", "the target's value"),
            ("interleaved_default", "The default setting", "the target's value")):
        il = wt.get(key)
        if il:
            st, ms = il["setting"], il["ms"]
            lines += ["", f"{what} ({st['points']} points, refine {st['refine']}, epsilon "
                      f"{st['epsilon']:g}, grid {st['grid']:g}) timed again with the plain "
                      f"gradient renders, runs interleaved: forward {ms['warp forward']:.1f} ms "
                      f"against {ms['plain forward']:.1f}, reverse {ms['warp reverse']:.1f} "
                      f"against {ms['plain reverse']:.1f}: x{il['ratio']:.2f} ({note})."]
    dd = r.get("distorted")
    if dd:
        lines += ["", f"## Derivatives on a distorted shape ({dd['res']}^2, sdf_path depth 2, "
                  "warp, tent filter; distorted sphere alpha 6, beta 0.1 under a constant "
                  "environment)", "",
                  f"Forward mode at {dd['spp']} spp (mean of seeds 7 and 8) against central "
                  f"differences at {dd['fd_spp']} spp averaged over seeds {dd['fd_seeds']} "
                  "(`mitsdf_studies/distorted_derivatives.py`):", "",
                  "| parameter | warp | FD | FD standard error | error |", "|---|---|---|---|---|"]
        for key, row in dd["rows"].items():
            lines.append(f"| `{key}` | {row['warp']:.2f} | {row['fd']:.2f} | "
                         f"{row['fd_stderr']:.2f} | {100 * row['rel_error']:.1f}% |")
        lines += ["", "The undistorted sphere's silhouettes in the same setting, against Mitsuba's "
                  "`prb_projective` on its analytic sphere: `silhouettes.md` "
                  "(`python -m mitsdf_studies.silhouettes --out DIR`, about 2 minutes)."]
    mr = r["many"]
    lines += ["", f"## Many shapes ({mr['meta']['res']}^2, 1 spp, {mr['meta']['integrator']}; a "
              "grid of spheres on a floor, every fourth SDF sphere distorted)", "",
              "Run alone: `python -m mitsdf_studies.many --out DIR`. From "
              "`mitsdf.trace.query.BROAD_PHASE_MIN` box-bounded shapes on, SDF shapes go through the "
              "broad phase (families gathered by index, a threaded BVH over their boxes walked in Dr.Jit).", "",
              "| spheres | SDF load s | SDF first frame s | SDF ms | analytic ms | SDF / analytic |",
              "|---|---|---|---|---|---|"]
    for a, b in zip(mr["sdf"], mr["analytic"]):
        lines.append(f"| {a['n']} | {a['load_s']:.2f} | {a['first_s']:.2f} | {a['ms']:.1f} | "
                     f"{b['ms']:.1f} | {a['ms'] / b['ms']:.2f} |")
    lines += ["", "A 1-sphere scene's frame while a 256-sphere scene is loaded in the same process, "
              "and after that one is deleted. Mitsuba's calls of BSDFs and shapes go through every "
              "instance alive in the process, so its own spheres pay; mitsdf's integrators look "
              "BSDFs and emitters up among the scene's own (`mitsdf.trace.dispatch`). The targets divide "
              "the beside time by the mean of the alone and after-delete times, which bracket it:",
              "",
              "| spheres, integrator | alone ms | beside ms | after delete ms |",
              "|---|---|---|---|"]
    names = {"sdf": "SDF, sdf_phong", "sdf_path": "SDF, sdf_path",
             "sdf on a native floor": "SDF on a native rectangle, sdf_phong",
             "analytic": "analytic, sdf_phong"}
    for kind, o in mr["other_scenes"].items():
        lines.append(f"| {names.get(kind, kind)} | {o['alone_ms']:.1f} | {o['beside_256_ms']:.1f} | "
                     f"{o['after_delete_ms']:.1f} |")
    if "many.png" in (r.get("plots") or []):
        lines += ["", "![frame time against the number of shapes](many.png)"]
    if r.get("frozen"):
        from mitsdf_studies.frozen import report
        lines += report(r["frozen"])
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
    counts = sorted(t, key=int)
    times = ", ".join(f"{n} thread{'s' if n != '1' else ''} {t[n]:.1f} ms" for n in counts)
    gain = f" (gain x{t['1'] / t[counts[-1]]:.2f})" if len(counts) > 1 else ""
    lines += ["", "## Threads", "", f"Full scene: {times}{gain}.", ""]
    prof = r.get("profile", {})
    if prof:
        lines += ["## Where the full scene's time goes", "",
                  "The same frame, median ms, with parts removed:", "", "| variant | ms |", "|---|---|"]
        lines += [f"| {k} | {v:.1f} |" for k, v in prof.items()]
        soft, none = prof.get("all shapes, shadows soft"), prof.get("all shapes, shadows none")
        bare = prof.get("floor and sky only, shadows none")
        marched = [k for k in prof if k.startswith("without ") and k != "without floor, shadows none"]
        if soft and none and bare:
            lines += ["", f"Soft shadows cost {soft - none:.0f} ms; the primary march of the "
                      f"{len(marched)} marched shapes {none - bare:.0f} ms; film, sampler, sky, fog "
                      f"and the closed-form floor {bare:.0f} ms."]
            full = r["targets"]["full scene ms"]
            if not full["met"]:
                lines[-1] += (f" The {full['limit']:g} ms target is missed by "
                              f"x{soft / full['limit']:.2f}: every "
                              f"part would have to shrink by that factor.")
            lines.append("")
    sb = r.get("sphere_breakdown")
    if sb:
        ms = sb["ms"]
        lines += [f"## Where one sphere's frame goes ({sb['res']}^2, 1 spp, sdf_phong)", "",
                  "The same frame with one part added at a time, timed interleaved:", "",
                  "| frame | ms |", "|---|---|"] + [f"| {k} | {v:.2f} |" for k, v in ms.items()]
        keys = list(ms)
        film, cf, marched, polished, shadowed = (ms[k] for k in keys)
        peak = sb["fma_per_s"]
        lines += ["", f"Film, camera rays and the sun: {film:.2f} ms; the closed-form hit with "
                  f"its normal and shading: {cf - film:.2f} ms more; marching instead: "
                  f"{marched - film:.2f} ms more; the polish: {polished - marched:.2f} ms; soft "
                  f"shadows: {shadowed - cf:.2f} ms.",
                  "", f"The march alone: {sb['steps'] / sb['rays']:.1f} steps per ray, "
                  f"{sb['steps_per_s'] / 1e6:.0f} M steps/s; the machine's peak measured in "
                  f"the same backend (chains of FMAs): {peak / 1e9:.1f} G FMA/s, i.e. "
                  f"{peak / sb['steps_per_s']:.0f} FMAs per step of the peak's time. A step of "
                  "the sphere's march evaluates its distance (a norm), the relative "
                  "tolerance test, the step and the loop's bookkeeping over SIMD lanes that "
                  "end at different steps (the loop runs while any lane of a packet runs).", ""]
    lines += ["## Presets", "",
              "`quality` on `sdf_phong`, `sdf_path` and `mitsdf render --quality`: time and error "
              "on each workload (columns as in the sweeps below).", ""]
    for name, rows in r["workloads"].items():
        presets = [x for x in rows if x["group"] == "preset"]
        if presets:
            lines += [f"### {name}", "", table(presets), ""]
    lines += ["## Sweeps", ""]
    for name, rows in r["workloads"].items():
        lines += [f"### {name}", "", table(rows), ""]
    full = r["workloads"]["full scene"]
    lines += ["## Reading", ""]
    if "pareto.png" in r.get("plots", []):
        lines += ["![Pareto plot](pareto.png)", ""]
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
        unfenced = [x for x in full if "no fallback" in x["label"] and x["ms"] < final["ms"]]
        faster = (f" is faster still (`{unfenced[0]['label']}`, {unfenced[0]['ms']:.0f} ms) but"
                  if unfenced else "")
        lines.append(f"- **Final frames**: `{final['label']}` is the fastest safe setting as accurate "
                     f"as the defaults (RMSE {final['rmse']:.1e}, p99 dt/t {final['dt_p99']:.1e}, "
                     f"{final['ms']:.0f} ms){more}. Relaxation without its fallback{faster} may "
                     "step over thin features, so it is never recommended.")
    unsafe = [x for x in full if x["group"] == "lipschitz" and float(x["label"].split("x")[1]) < 1]
    if unsafe:
        worst = min(unsafe, key=lambda x: float(x["label"].split("x")[1]))
        lines.append(f"- **Distortion**: stepping past the Lipschitz bound (`{worst['label']}`) "
                     f"is {d['ms'] / worst['ms']:.1f}x faster but its p99 dt/t is "
                     f"{worst['dt_p99']:.1e} and its RMSE {worst['rmse']:.1e} (defaults "
                     f"{d['dt_p99']:.1e}, {d['rmse']:.1e}). Keep `lipschitz_scale` = 1.")
    graze = r["workloads"].get("grazing plane (distorted)")
    if graze:
        caps = sorted((x for x in graze if x["group"] == "max_steps"),
                      key=lambda x: int(x["label"].split("=")[1]))
        if caps:
            g0 = graze[0]
            enough = next((x for x in caps if x["disagree"] <= g0["disagree"]), None)
            lo = caps[0]
            text = (f"- **Extreme scenes** (the grazing rippled plane): `{lo['label']}` disagrees "
                    f"on {lo['disagree']:.1%} of the rays against {g0['disagree']:.1%} at the "
                    f"defaults (max_steps={m['defaults']['max_steps']})")
            if enough:
                text += f"; `{enough['label']}` is the smallest step cap that does as well"
            eps = [x["disagree"] for x in graze if x["group"] == "epsilon"]
            if eps:
                text += (f"; over the epsilon sweep the disagreement ranges from "
                         f"{min(eps):.1%} to {max(eps):.1%}")
            lines.append(text + ". Its grazing behaviour is in docs/extremes.md.")
    lines.append("")
    with open(os.path.join(out, "README.md"), "w") as f:
        f.write("\n".join(lines))
