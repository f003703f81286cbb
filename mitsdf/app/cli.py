"""The mitsdf command line: ``mitsdf render`` (and ``mitsdf mesh``, ``mitsdf bench``,
``mitsdf doctor``).

    mitsdf render SCENE.xml -o OUT.png|.exr|.mp4|.gif|shot_%04d.png [--spp N] [--time T]
                  [--frames A:B:STEP] [-D name=EXPR ...] [--fps 24] [--resume]
                  [--workers N | --cluster ADDRESS] [--variant llvm_ad_rgb]
                  [--quality draft|preview|final] [--bake STEP [--bake-box=x0,y0,z0,x1,y1,z1]]

A thin layer over :func:`mitsdf.render_frames` (mitsdf/frames/animation.py): arguments are checked
here, frames, expressions, outputs and workers there. Rendering goes in passes of at most
``--pass-samples`` samples (pixels x spp per pass), so a 3840x2160 image with many samples per
pixel stays within memory; the passes are averaged. ``--time T`` sets the sensor's shutter to
the instant T (ray.time = T, what animated skies read); ``--frames A:B:STEP`` renders the
times A, A+STEP, ... below B, to a video or to numbered frames (``shot_%04d.png``).
Errors are one line on stderr: 2 for bad input (before any frame renders), 1 when frames
failed (each listed), 3 for an unusable installation.
"""

import argparse
import functools
import os
import sys
import tempfile

from mitsdf.frames.animation import DEFAULT_PASS_SAMPLES, render_frames
from mitsdf.frames.cluster import ClusterError, ClusterLost
from mitsdf.frames.expressions import ExpressionError
from mitsdf.frames.plan import FramesError, output_kind, parse_frames as frames_of
from mitsdf.frames.scene_file import SceneFileError, summarise_error
from mitsdf.platform import registry


class CLIError(Exception):
    pass


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not argparse's usage block
        raise CLIError(message)


def parse_frames(text):
    try:
        return frames_of(text)
    except FramesError as e:
        raise CLIError(str(e)) from None


def parse_define(text):
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise CLIError(f"-D must be name=value (got {text!r})")
    return name, value


def build_parser():
    p = Parser(prog="mitsdf", description="SDF rendering with Mitsuba 3")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    r = sub.add_parser("render", help="render a scene to PNG or EXR, numbered frames or a video")
    r.add_argument("scene")
    r.add_argument("-o", "--output", required=True)
    r.add_argument("--spp", type=int, help="samples per pixel (default: the scene's sampler)")
    r.add_argument("--time", type=float, help="sensor time (shutter instant)")
    r.add_argument("--frames", type=parse_frames, help="A:B:STEP, times A, A+STEP, ... < B")
    r.add_argument("-D", dest="defines", action="append", default=[], type=parse_define,
                   metavar="name=EXPR", help="fill $name in the XML: a value, or an "
                   "expression of t (the frame's time) and frame (its index)")
    r.add_argument("--fps", type=float, default=24.0, help="frame rate of a video (24)")
    r.add_argument("--resume", action="store_true",
                   help="skip the frames already complete on disk")
    r.add_argument("--workers", type=int, help="render on a local Ray cluster of N workers")
    r.add_argument("--cluster", metavar="ADDRESS", help="render on the Ray cluster there")
    r.add_argument("--connect-timeout", type=float, default=30.0,
                   help="seconds to wait for --cluster ADDRESS to answer (30)")
    r.add_argument("--batch-spp", type=int,
                   help="most samples per pixel in one task (a frame's passes are spread "
                        "over the workers)")
    r.add_argument("--bake", type=float, metavar="STEP",
                   help="replace the SDF shapes by meshes of this grid step first, for "
                   "Mitsuba's own integrators (path, direct, aov, volpath, ...)")
    r.add_argument("--bake-box", type=parse_box, metavar="x0,y0,z0,x1,y1,z1",
                   help="with --bake: the region an unbounded SDF shape (a plane) is baked in; "
                        "--bake-box=-1,... when it starts with a minus")
    r.add_argument("--variant", default="llvm_ad_rgb")
    r.add_argument("--pass-samples", type=int, default=DEFAULT_PASS_SAMPLES,
                   help="most samples (pixels x spp) in one pass")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--quality", choices=("draft", "preview", "final"),
                   help="replace the mitsdf integrator's tracer settings by this preset")
    b = sub.add_parser("bench", help="the speed/accuracy study (mitsdf_studies.bench)")
    b.add_argument("--tiny", action="store_true", help="a quick run that only proves it works")
    b.add_argument("--out", required=True, metavar="DIR",
                   help="folder for README.md, results.json and pareto.png (docs/bench)")
    sub.add_parser("doctor", help="check the installation (LLVM, variants)")
    m = sub.add_parser("mesh", help="mesh a scene's SDF shapes to PLY, OBJ or STL (mitsdf.mesh)")
    m.add_argument("scene")
    m.add_argument("-o", "--output", required=True)
    grid = m.add_mutually_exclusive_group()
    grid.add_argument("--step", type=float, help="grid spacing, world units")
    grid.add_argument("--resolution", type=int,
                      help="cells along the longest side of the bounding box (128)")
    m.add_argument("--shape", metavar="ID", help="mesh only the SDF shape with this id")
    m.add_argument("--box", type=parse_box, metavar="x0,y0,z0,x1,y1,z1",
                   help="the region meshed, the solid cut to it (needed for a plane); "
                        "--box=-1,... when it starts with a minus")
    m.add_argument("-D", dest="defines", action="append", default=[], type=parse_define,
                   metavar="name=VALUE", help="fill $name in the XML")
    m.add_argument("--variant", default="llvm_ad_rgb")
    m.add_argument("--no-creases", dest="creases", action="store_false",
                   help="marching cubes instead of dual contouring (creases rounded off)")
    m.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return p


def parse_box(text):
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 6:
        raise CLIError(f"--box must be six numbers x0,y0,z0,x1,y1,z1 (got {text!r})")
    return v[:3], v[3:]


def mesh_command(args):
    """``mitsdf mesh``: every argument checked before the scene loads; the scene's integrator
    does not matter (a mesh is no render), so the scene is loaded without that check."""
    import os
    from mitsdf.frames.scene_file import refuse_instanced_sdf
    if os.path.splitext(args.output)[1].lower() not in (".ply", ".obj", ".stl"):
        raise CLIError(f"cannot write {args.output!r}: the extension must be .ply, .obj or .stl")
    if args.step is not None and not args.step > 0:
        raise CLIError(f"--step must be > 0 (got {args.step:g})")
    if args.resolution is not None and args.resolution < 2:
        raise CLIError(f"--resolution must be >= 2 (got {args.resolution})")
    check_output(args.output)
    if not os.path.isfile(args.scene):
        raise CLIError(f"{args.scene}: no such file")
    import xml.etree.ElementTree as ET
    try:
        refuse_instanced_sdf(ET.parse(args.scene).getroot(), args.scene)
    except ET.ParseError as e:
        raise CLIError(f"{args.scene}:{e.position[0]}:{e.position[1]}: malformed XML") from None
    registry.register(args.variant)
    import mitsuba as mi
    import mitsdf.mesh
    try:
        scene = mi.load_file(args.scene, **dict(args.defines))
    except Exception as e:
        raise SceneFileError(summarise_error(e)) from None
    progress = None if args.quiet else _mesh_progress()
    try:
        v, f, n = mitsdf.mesh.mesh(scene, step=args.step, resolution=args.resolution,
                                   shape_id=args.shape, box=args.box, progress=progress,
                                   normals=True, creases=args.creases)
    except ValueError as e:
        raise CLIError(str(e)) from None
    finally:
        if progress is not None:
            progress.done()
    uv = mitsdf.mesh.uv(scene, v, shape_id=args.shape, box=args.box)
    mitsdf.mesh.write(args.output, v, f, n, uv)
    if not args.quiet:
        sys.stderr.write(f"mitsdf mesh: {len(v)} vertices, {len(f)} triangles\n")
    print(args.output)
    return 0


def _mesh_progress():
    """progress(fraction, stage) on stderr once the mesh has taken a second: a bar redrawn in
    place on a terminal, otherwise one line per finished stage."""
    import time
    start = time.monotonic()
    tty = sys.stderr.isatty()
    shown = [False]

    def progress(fraction, stage):
        if time.monotonic() - start < 1.0 or (not tty and fraction < 1.0):
            return
        bar = "#" * int(30 * fraction)
        sys.stderr.write(f"{chr(13) if tty else ''}mitsdf mesh: {stage:8s} [{bar:30s}] "
                         f"{100 * fraction:3.0f}%{'' if tty else chr(10)}")
        sys.stderr.flush()
        shown[0] = tty

    def done():
        if shown[0]:
            sys.stderr.write("\n")

    progress.done = done
    return progress


def check_output(path):
    """Refuse an output that cannot be written now, not after a long render: its folder must
    exist and take a new file (a probe file, so read-only mounts and root count too)."""
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise CLIError(f"cannot write output {path!r}: it is a directory")
    if not os.path.isdir(folder):
        raise CLIError(f"cannot write output {path!r}: folder {folder!r} does not exist")
    try:
        tempfile.TemporaryFile(dir=folder).close()
    except OSError as e:
        raise CLIError(f"cannot write output {path!r}: {e.strerror} in {folder!r}") from None
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise CLIError(f"cannot write output {path!r}: the file is read-only")


def check_render_args(args):
    """Every argument error before the variant, the scene or the render cost any time."""
    try:
        output_kind(args.output)
    except FramesError as e:
        raise CLIError(str(e)) from None
    if args.spp is not None and args.spp < 1:
        raise CLIError(f"--spp must be >= 1 (got {args.spp})")
    if args.pass_samples < 1:
        raise CLIError(f"--pass-samples must be >= 1 (got {args.pass_samples})")
    if args.time is not None and args.frames is not None:
        raise CLIError("give --time or --frames, not both")
    if args.bake is not None:
        import math
        if not (math.isfinite(args.bake) and args.bake > 0):
            raise CLIError(f"--bake must be a step > 0 (got {args.bake:g})")
    if args.bake_box is not None:
        if args.bake is None:
            raise CLIError("--bake-box needs --bake STEP")
        lo, hi = args.bake_box
        if not all(a < b for a, b in zip(lo, hi)):
            raise CLIError(f"--bake-box must have x0 < x1, y0 < y1, z0 < z1 (got {lo}, {hi})")
    check_output(args.output)


def set_quality(scene, quality):
    from mitsdf.trace.tracer import TracerSettings
    integrator = scene.integrator()
    if not hasattr(integrator, "settings"):
        raise CLIError(f"--quality needs a mitsdf integrator (sdf_phong, sdf_path); this scene "
                       f"uses {integrator.class_name()}")
    integrator.settings = TracerSettings.preset(quality)


def prepare_scene(scene, quality=None):
    """Called with every scene loaded, in this process before any frame and in each worker:
    the checks and settings of a loaded scene go here."""
    if quality is not None:
        set_quality(scene, quality)


def resume_command(argv):
    """The command that finishes a run of ``mitsdf render`` ``argv``: the same, with
    ``--resume`` (as the console script, or this Python's ``-m mitsdf.app.cli``)."""
    import shlex
    import shutil
    script = sys.argv[0]
    if os.path.basename(script) == "mitsdf":        # the console script: by name if on PATH
        found = shutil.which("mitsdf")
        same = found is not None and os.path.realpath(found) == os.path.realpath(script)
        prog = "mitsdf" if same else shlex.quote(script)
    else:
        prog = shlex.join([sys.executable, "-m", "mitsdf.app.cli"])
    argv = [str(a) for a in argv]
    return f"{prog} {shlex.join(argv + ([] if '--resume' in argv else ['--resume']))}"


def render_command(args, argv=()):
    check_render_args(args)
    registry.register(args.variant)
    times = args.frames if args.frames is not None else (
        None if args.time is None else [args.time])
    try:
        result = render_frames(
            args.scene, args.output, times, args.defines, spp=args.spp, variant=args.variant,
            workers=args.workers, cluster=args.cluster, resume=args.resume, fps=args.fps,
            pass_samples=args.pass_samples, batch_spp=args.batch_spp, quiet=args.quiet,
            prepare=functools.partial(prepare_scene, quality=args.quality),
            connect_timeout=args.connect_timeout,
            loader=_baking_loader(args.bake, args.bake_box))
    except ClusterLost as e:                # one line: what was lost, what is on disk, the fix
        for out in e.outputs:
            print(out)
        sys.stdout.flush()
        sys.stderr.write(f"mitsdf: error: {e}; to finish: {resume_command(argv)}\n")
        return 1
    for out in result.outputs:
        print(out)
    if result.failed:
        listed = ", ".join(str(i) for i in sorted(result.failed))
        sys.stderr.write(f"mitsdf: error: {len(result.failed)} of "
                         f"{len(result.failed) + len(result.rendered)} frames failed: "
                         f"{listed}\n")
        return 1
    return 0


def _baking_loader(step, box=None):
    """The scene loader of ``--bake STEP [--bake-box ...]`` (None without it: the default
    loader)."""
    if step is None:
        return None
    from mitsdf.frames.scene_file import load_scene
    return functools.partial(load_scene, bake=step, bake_box=box)


def doctor_command(args):
    import drjit as dr
    import mitsuba as mi
    print(f"mitsuba {mi.__version__}, drjit {dr.__version__}")
    mi.set_variant("llvm_ad_rgb")
    from mitsdf.platform.llvm import check_llvm
    check_llvm("llvm_ad_rgb")
    print("LLVM", ".".join(map(str, dr.detail.llvm_version())), "ok")
    return 0


def main(argv=None):
    try:
        args = build_parser().parse_args(argv)
        if args.command == "render":
            return render_command(args, sys.argv[1:] if argv is None else argv)
        if args.command == "mesh":
            return mesh_command(args)
        if args.command == "bench":
            import mitsuba as mi
            mi.set_variant("llvm_ad_rgb")
            from mitsdf_studies.bench import bench_command  # the studies: only here
            return bench_command(args)
        return doctor_command(args)
    except (CLIError, SceneFileError, FramesError, ExpressionError, ClusterError) as e:
        sys.stderr.write(f"mitsdf: error: {e}\n")
        return 2
    except ImportError as e:  # an unusable LLVM, a missing variant
        sys.stderr.write(f"mitsdf: error: {str(e).splitlines()[0]}\n")
        return 3
    except Exception as e:  # Mitsuba's load errors (a bad parameter, an unknown plugin)
        sys.stderr.write(f"mitsdf: error: {summarise_error(e)}\n")
        return 1


if __name__ == "__main__":
    sys.exit(main())
