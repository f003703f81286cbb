"""Time and Chamfer distance against the grid's resolution for the reconstruction notebook
(issue 28, item 3): executes ``docs/reconstruction.ipynb`` with nbclient at the sizes given
(its environment variables), reads its ``RECON_RESULT`` line and writes a Markdown table of
each stage (grid resolution, iterations, seconds, cumulative seconds, Chamfer distance in units
of the object's size). The notebook holds the reconstruction loop; this module only runs it.

    python -m mitsdf_studies.reconstruction_bench [--res 48] [--spp 4] [--grids 16,32,64]
        [--iters 40,40,30] [--views 8] [--out docs/bench/reconstruction.md] [--save-notebook]

``--save-notebook`` writes the executed notebook, outputs included, back to
``docs/reconstruction.ipynb`` (how the committed copy's outputs are made, at the defaults).
"""

import argparse
import datetime
import json
import os
import platform
import subprocess
import time

NOTEBOOK = os.path.join(os.path.dirname(__file__), os.pardir, "docs", "reconstruction.ipynb")
MARK = "RECON_RESULT"


def execute(res=48, spp=4, grids="16,32,64", iters="40,30,20", views=8, save=None,
            timeout=1800, warp=True):
    """Run the notebook at the given sizes; (its RECON_RESULT dict, wall seconds, the
    executed notebook). ``save``: a path to write the executed notebook to; ``warp`` False:
    interior derivatives only."""
    import nbformat
    from nbclient import NotebookClient
    env = {"MITSDF_RECON_RES": str(res), "MITSDF_RECON_SPP": str(spp),
           "MITSDF_RECON_GRIDS": str(grids), "MITSDF_RECON_ITERS": str(iters),
           "MITSDF_RECON_VIEWS": str(views), "MITSDF_RECON_WARP": "1" if warp else "0"}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)                  # the kernel is a child process: it inherits them
    try:
        nb = nbformat.read(NOTEBOOK, as_version=4)
        for cell in nb.cells:
            if cell.cell_type == "code":
                cell.outputs = []
        t0 = time.perf_counter()
        NotebookClient(nb, kernel_name="python3", timeout=timeout,
                       resources={"metadata": {"path": os.path.dirname(NOTEBOOK)}}).execute()
        wall = time.perf_counter() - t0
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    lines = [ln for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
             if o.get("name") == "stdout" for ln in o.get("text", "").splitlines()
             if ln.startswith(MARK)]
    if len(lines) != 1:
        raise RuntimeError(f"the notebook printed {len(lines)} {MARK} lines")
    if save:
        nbformat.write(nb, save)
    return json.loads(lines[0][len(MARK):]), wall, nb


def _commit():
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, cwd=os.path.dirname(NOTEBOOK)).stdout.strip()
    except OSError:
        return "?"


def report(r, wall, command, load=None):
    load = load or '%.1f, %.1f, %.1f' % os.getloadavg()
    rows = ["| grid | iterations | stage s | cumulative s | Chamfer / size |",
            "|---|---|---|---|---|",
            f"| start (sphere, {r['grids'][0]}^3) | 0 | - | - | {r['start_chamfer']:.4f} |"]
    total = 0.0
    for s in r["stages"]:
        total += s["seconds"]
        rows.append(f"| {s['grid']}^3 | {s['iterations']} | {s['seconds']:.0f} | {total:.0f} | "
                    f"{s['chamfer']:.4f} |")
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return "\n".join([
        "# Reconstruction: time and Chamfer distance against the grid's resolution",
        "",
        f"Produced by `{command}` at commit `{_commit()}` on {when} ({platform.machine()}, "
        f"{os.cpu_count()} cores, shared; mitsuba llvm_ad_rgb). The notebook "
        "`docs/reconstruction.ipynb` at these sizes: a superquadric mesh (p = 4, half-axes "
        "0.75, 0.5, 0.4, tilted) rendered by Mitsuba's `path` from "
        f"{r['views']} views at {r['res']}x{r['res']} (the targets at {16 * r['spp']} spp), "
        "recovered from a sphere as an `sdf_grid` by `sdf_path` with `warp` (`warp_grid` 0.5, "
        f"8 points), {r['spp']} spp per view and iteration, Adam on the grid's data, "
        "`mitsdf.resample` between the stages and `mitsdf.redistance` every 5 steps.",
        "",
        "Chamfer distance: the symmetric mean of the nearest-neighbour distances between "
        "30,000 points sampled by area on the true mesh and on the grid's mesh "
        "(`mitsdf.mesh.mesh` at 96 cells), in units of the object's size, the longest side of "
        f"the true mesh's bounding box ({r['size']:.3f}). Its floor here (the true shape's own "
        "implicit function sampled on the grid, redistanced and meshed the same way) is about "
        "0.007 at 16^3 and 0.004 at 32^3 and 64^3 (the point sampling's share).",
        "",
        "Seconds are the stage's own: resampling, loading the scene and the iterations, not "
        "the Chamfer measurement (the first stage includes compiling the kernels unless "
        "Dr.Jit's kernel cache has them); the whole notebook, targets, measurements and "
        f"figures included, took {wall:.0f} s of wall time. The machine's 2 cores are shared "
        "with other work: the times vary with its load (a load average of "
        f"{load}).",
        "",
        *rows, ""])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=48)
    ap.add_argument("--spp", type=int, default=4)
    ap.add_argument("--grids", default="16,32,64")
    ap.add_argument("--iters", default="40,30,20")
    ap.add_argument("--views", type=int, default=8)
    ap.add_argument("--out", default=None, help="the Markdown file to write (else stdout)")
    ap.add_argument("--save-notebook", action="store_true",
                    help="write the executed notebook back to docs/reconstruction.ipynb")
    args = ap.parse_args()
    r, wall, _ = execute(args.res, args.spp, args.grids, args.iters, args.views,
                         save=NOTEBOOK if args.save_notebook else None)
    command = ("python -m mitsdf_studies.reconstruction_bench "
               f"--res {args.res} --spp {args.spp} --grids {args.grids} --iters {args.iters} "
               f"--views {args.views}" + (f" --out {args.out}" if args.out else "")
               + (" --save-notebook" if args.save_notebook else ""))
    text = report(r, wall, command)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
    print(text)


if __name__ == "__main__":
    main()
