"""Per-render overhead: a render's time against the same render frozen with ``dr.freeze``
(traced once, then replayed), for small images where the tracing dominates and for the full
scene. ``mitsdf bench`` runs it as one of its parts; alone:

    python -m mitsdf_studies.frozen
"""

import drjit as dr
import mitsuba as mi

from mitsdf.trace.tracer import TracerSettings


def _cases(tiny):
    from mitsdf_studies import many, workloads   # after a variant is set (they read mi.* types)
    full = (128, 72) if tiny else (1280, 720)
    yield "1 sphere, sdf_phong, 8x8", mi.load_dict(many.grid(1, True, 8), parallel=False), None
    yield ("1 sphere, sdf_path, 8x8",
           mi.load_dict(many.grid(1, True, 8, {"type": "sdf_path"}), parallel=False), None)
    for w, h in ((16, 9), full):
        work = workloads.full_scene_workload(w, h)
        yield f"full scene, {w}x{h}", work.scene, work.integrator(TracerSettings())


def run(runs=7, tiny=False):
    from mitsdf_studies.timing import timed
    rows = []
    for name, scene, integ in _cases(tiny):
        integ = integ or scene.integrator()
        # The integrator is an argument: what a frozen function reads must be reachable
        # from its inputs.
        frozen = dr.freeze(lambda scene, integ, seed: mi.render(scene, integrator=integ,
                                                                spp=1, seed=seed))
        seed = [0]

        def plain():
            seed[0] += 1
            dr.eval(mi.render(scene, integrator=integ, spp=1, seed=seed[0]))
            dr.sync_thread()

        def replay():
            seed[0] += 1
            dr.eval(frozen(scene, integ, mi.UInt32(seed[0])))
            dr.sync_thread()
        replay()   # the first two calls record (the second makes the seed opaque)
        rows.append({"case": name, "plain_ms": timed(plain, runs),
                     "frozen_ms": timed(replay, runs),
                     "recordings": frozen.n_recordings})
    return rows


def report(rows):
    lines = ["", "## Per-render overhead (`dr.freeze`)", "",
             "A render against the same render frozen with `dr.freeze` (traced once, then "
             "replayed); the difference is the per-render tracing on the Python side. See "
             "README, \"Frozen renders\".", "",
             "| render | plain ms | frozen ms | saved ms | recordings |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['plain_ms']:.2f} | {r['frozen_ms']:.2f} | "
                     f"{r['plain_ms'] - r['frozen_ms']:.2f} | {r['recordings']} |")
    return lines


if __name__ == "__main__":
    import mitsdf
    mi.set_variant("llvm_ad_rgb")
    mitsdf.register()
    print("\n".join(report(run())))
