"""The speed gaps of issue 29, each on its own workload with what its time is made of: the
frame against Mitsuba's analytic peer (medians of interleaved runs in one process) and the
same for the kernels alone (Dr.Jit's kernel history: a frame less its tracing in Python and
its launches), so that a gap is placed in the kernels or in the per-frame Python.

    python -m mitsdf_studies.speed_gaps [--runs 7] [--out docs/bench]   # speed_gaps.md

Workloads: 64 spheres on a floor (``many.grid``, every fourth SDF sphere distorted, and all
undistorted), 256x256, 1 spp, ``sdf_phong`` with each shadow mode; against Mitsuba's
analytic spheres on a rectangle through the same integrator.
"""

import argparse
import os
import sys

import mitsuba as mi

mi.set_variant("llvm_ad_rgb")
import drjit as dr  # noqa: E402

import mitsdf  # noqa: E402,F401
from mitsdf_studies import many  # noqa: E402
from mitsdf_studies.timing import kernel_ms, progress, timed_together  # noqa: E402


def sphere_grid(n, sdf, shadows, distorted):
    d = many.grid(n, sdf, integrator={"type": "sdf_phong", "shadows": shadows})
    if not distorted:
        for key, value in d.items():
            if isinstance(value, dict):
                value.pop("distort_alpha", None)
                value.pop("distort_beta", None)
    return mi.load_dict(d, parallel=False)


def frame(scene):
    dr.eval(mi.render(scene, spp=1, seed=0))
    dr.sync_thread()


def rows(runs, n=64):
    out = []
    for shadows in ("none", "hard", "soft"):
        for distorted in (True, False):
            progress(f"speed gaps: {n} spheres, shadows {shadows}, distorted {distorted}")
            sdf = sphere_grid(n, True, shadows, distorted)
            peer = sphere_grid(n, False, shadows, distorted)
            t = timed_together({"sdf": lambda: frame(sdf), "peer": lambda: frame(peer)}, runs)
            k_sdf, k_peer = kernel_ms(lambda: frame(sdf), runs), kernel_ms(lambda: frame(peer), runs)
            out.append({"shadows": shadows, "distorted": distorted, "sdf_ms": t["sdf"],
                        "peer_ms": t["peer"], "sdf_kernel_ms": k_sdf, "peer_kernel_ms": k_peer})
            del sdf, peer
    return out


def table(out, n=64):
    lines = [f"| {n} spheres, sdf_phong shadows | every fourth distorted | SDF ms | analytic ms "
             "| x | SDF kernels ms | analytic kernels ms | kernels x |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in out:
        lines.append(f"| {r['shadows']} | {'yes' if r['distorted'] else 'no'} | "
                     f"{r['sdf_ms']:.1f} | {r['peer_ms']:.1f} | {r['sdf_ms'] / r['peer_ms']:.2f} | "
                     f"{r['sdf_kernel_ms']:.1f} | {r['peer_kernel_ms']:.1f} | "
                     f"{r['sdf_kernel_ms'] / r['peer_kernel_ms']:.2f} |")
    return "\n".join(lines) + "\n"


HEAD = ("# Speed gaps: 64 spheres on a floor\n\n"
        "`python -m mitsdf_studies.speed_gaps --out docs/bench` (this machine, 2 shared cores, "
        "LLVM; 256x256, 1 spp, medians of interleaved runs; kernels: Dr.Jit's kernel history, "
        "the frame less its tracing in Python and launching). SDF spheres (`many.grid`) on an "
        "SDF floor against Mitsuba's analytic spheres on a rectangle, through `sdf_phong`.\n\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--out", help="folder for speed_gaps.md (default: print)")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    out = rows(args.runs)
    sys.stderr.write("\n")
    text = HEAD + table(out)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "speed_gaps.md"), "w") as f:
            f.write(text)
    print(text)


if __name__ == "__main__":
    main()
