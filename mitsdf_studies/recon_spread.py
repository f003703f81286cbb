"""The spread of the reconstruction notebook's result from run to run, warp on and off, at the
size its test runs (tests/test_reconstruction_notebook.py). The gradients' atomic sums round
differently in each run and Adam's steps carry that on, so one run is a draw: the test's bound
on the final Chamfer distance has to sit between the two distributions this prints.

    python -m mitsdf_studies.recon_spread [--runs 17] [--off-runs 3] [--res 24] [--spp 8]
        [--iters 20]
"""

import argparse

import numpy as np

from mitsdf_studies.reconstruction_bench import execute


def spread(runs, warp, **size):
    finals, start = [], None
    for i in range(runs):
        r, wall, _ = execute(grids="16", views=8, warp=warp, timeout=600, **size)
        start = r["start_chamfer"]
        finals.append(r["final_chamfer"])
        print(f"  warp {'on ' if warp else 'off'} run {i + 1}/{runs}: final {finals[-1]:.4f}"
              f" ({finals[-1] / start:.3f} of the start), {wall:.0f} s", flush=True)
    return start, np.array(finals)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=17)
    ap.add_argument("--off-runs", type=int, default=3)
    ap.add_argument("--res", type=int, default=24)
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--iters", type=int, default=20)
    a = ap.parse_args(argv)
    size = {"res": a.res, "spp": a.spp, "iters": str(a.iters)}
    for warp, runs in ((True, a.runs), (False, a.off_runs)):
        start, f = spread(runs, warp, **size)
        print(f"warp {'on' if warp else 'off'}: start {start:.4f}; final {f.min():.4f}-{f.max():.4f}"
              f" in {runs} runs, mean {f.mean():.4f}, sd {f.std(ddof=1) if runs > 1 else 0:.4f};"
              f" as fractions of the start {f.min() / start:.3f}-{f.max() / start:.3f}")


if __name__ == "__main__":
    main()
