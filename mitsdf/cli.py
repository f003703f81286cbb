"""The mitsdf command line: ``mitsdf render`` (and ``mitsdf bench``, ``mitsdf doctor``).

    mitsdf render SCENE.xml -o OUT.png|.exr [--spp N] [--time T] [--frames A:B:STEP]
                  [-D name=value ...] [--variant llvm_ad_rgb] [--quality draft|preview|final]

Rendering goes in passes of at most ``--pass-samples`` samples (pixels x spp per pass), so a
3840x2160 image with many samples per pixel stays within memory; the passes are averaged.
``--time T`` sets the sensor's shutter to the instant T (ray.time = T, what animated skies
read); ``--frames A:B:STEP`` renders the times A, A+STEP, ... below B to OUT_0000.png, ...
Errors are one line on stderr and a non-zero exit.
"""

import argparse
import os
import sys
import tempfile
import time as clock

from mitsdf.scene_file import SceneFileError, load_scene, summarise_error

DEFAULT_PASS_SAMPLES = 1 << 23


class CLIError(Exception):
    pass


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not argparse's usage block
        raise CLIError(message)


def parse_frames(text):
    try:
        a, b, step = (float(v) for v in text.split(":"))
    except ValueError:
        raise CLIError(f"--frames must be A:B:STEP with three numbers (got {text!r})") from None
    if not step > 0 or not b > a:
        raise CLIError(f"--frames needs B > A and STEP > 0 (got {text!r})")
    count = int((b - a) / step - 1e-9) + 1
    return [a + i * step for i in range(count)]


def parse_define(text):
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise CLIError(f"-D must be name=value (got {text!r})")
    return name, value


def build_parser():
    p = Parser(prog="mitsdf", description="SDF rendering with Mitsuba 3")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    r = sub.add_parser("render", help="render a scene to PNG or EXR")
    r.add_argument("scene")
    r.add_argument("-o", "--output", required=True)
    r.add_argument("--spp", type=int, help="samples per pixel (default: the scene's sampler)")
    r.add_argument("--time", type=float, help="sensor time (shutter instant)")
    r.add_argument("--frames", type=parse_frames, help="A:B:STEP, times A, A+STEP, ... < B")
    r.add_argument("-D", dest="defines", action="append", default=[], type=parse_define,
                   metavar="name=value", help="fill $name in the XML")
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
    return p


class Progress:
    """A one-line text progress bar on stderr."""

    def __init__(self, total, quiet):
        self.total, self.done, self.quiet, self.start = total, 0, quiet, clock.time()

    def step(self, label):
        self.done += 1
        if self.quiet:
            return
        frac = self.done / self.total
        elapsed = clock.time() - self.start
        eta = elapsed / frac - elapsed if frac > 0 else 0.0
        bar = "#" * int(30 * frac)
        end = "\n" if self.done == self.total else ""
        sys.stderr.write(f"\r[{bar:<30}] {self.done}/{self.total} {label}  "
                         f"{elapsed:6.1f}s  eta {eta:5.1f}s{end}")
        sys.stderr.flush()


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
    ext = os.path.splitext(args.output)[1].lower()
    if ext not in (".png", ".exr"):
        raise CLIError(f"output must end in .png or .exr (got {args.output!r})")
    if args.spp is not None and args.spp < 1:
        raise CLIError(f"--spp must be >= 1 (got {args.spp})")
    if args.pass_samples < 1:
        raise CLIError(f"--pass-samples must be >= 1 (got {args.pass_samples})")
    if args.time is not None and args.frames is not None:
        raise CLIError("give --time or --frames, not both")
    check_output(args.output)


def set_quality(scene, quality):
    from mitsdf.tracer import TracerSettings
    integrator = scene.integrator()
    if not hasattr(integrator, "settings"):
        raise CLIError(f"--quality needs a mitsdf integrator (sdf_phong, sdf_path); this scene "
                       f"uses {integrator.class_name()}")
    integrator.settings = TracerSettings.preset(quality)


def render_command(args):
    check_render_args(args)
    import mitsdf
    mitsdf.register(args.variant)
    from mitsdf.render import render_passes, split_passes, write_image

    scene = load_scene(args.scene, dict(args.defines))
    if args.quality is not None:
        set_quality(scene, args.quality)
    sensor = scene.sensors()[0]
    spp = args.spp or sensor.sampler().sample_count()
    size = sensor.film().crop_size()
    passes = split_passes(int(size[0]) * int(size[1]), spp, args.pass_samples)
    times = args.frames if args.frames is not None else [args.time]
    progress = Progress(len(times) * len(passes), args.quiet)
    outputs = []
    for i, t in enumerate(times):
        out = args.output
        if args.frames is not None:
            stem, suffix = os.path.splitext(args.output)
            out = f"{stem}_{i:04d}{suffix}"
        label = f"frame {i + 1}/{len(times)}" if len(times) > 1 else "pass"
        image = render_passes(scene, passes, time=t, on_pass=lambda: progress.step(label))
        write_image(image, sensor, out)
        outputs.append(out)
    for out in outputs:
        print(out)
    return 0


def doctor_command(args):
    import drjit as dr
    import mitsuba as mi
    print(f"mitsuba {mi.__version__}, drjit {dr.__version__}")
    mi.set_variant("llvm_ad_rgb")
    from mitsdf.llvm import check_llvm
    check_llvm("llvm_ad_rgb")
    print("LLVM", ".".join(map(str, dr.detail.llvm_version())), "ok")
    return 0


def main(argv=None):
    try:
        args = build_parser().parse_args(argv)
        if args.command == "render":
            return render_command(args)
        if args.command == "bench":
            import mitsuba as mi
            mi.set_variant("llvm_ad_rgb")
            from mitsdf_studies.bench import bench_command  # the studies: only here
            return bench_command(args)
        return doctor_command(args)
    except (CLIError, SceneFileError) as e:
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
