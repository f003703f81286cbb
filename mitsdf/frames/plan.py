"""What an animation is made of, before anything renders: the frame list, each frame's define
values, and where each frame goes (one image, numbered images, or a video), written atomically
so that an interrupted run never leaves a truncated file, and ``--resume`` can trust what it
finds on disk."""

import os
import re
import tempfile

from mitsdf.frames.expressions import ExpressionError, format_value

IMAGE_EXTS = (".png", ".exr")
VIDEO_EXTS = (".mp4", ".gif")
VIDEO_INSTALL = "pip install 'mitsdf[video]'"
_NUMBER_FIELD = re.compile(r"%0?(\d*)d")


class FramesError(ValueError):
    """Bad frames, defines or outputs: one line, before any frame renders."""


def parse_frames(text):
    """``A:B:STEP``: the times A, A+STEP, ... below B. Refused when it gives no frame."""
    try:
        a, b, step = (float(v) for v in text.split(":"))
    except ValueError:
        raise FramesError(f"--frames must be A:B:STEP with three numbers (got {text!r})") from None
    if not step > 0:
        raise FramesError(f"--frames needs STEP > 0 (got {text!r})")
    if not b > a:
        raise FramesError(f"--frames {text} gives no frame (it needs B > A)")
    count = int((b - a) / step - 1e-9) + 1
    return [a + i * step for i in range(count)]


class Frame:
    """One frame: ``index`` (its number, ``frame`` in expressions), ``time`` (the sensor's
    shutter instant, None to keep the scene's) and ``defines`` (name -> XML text)."""

    def __init__(self, index, time, defines):
        self.index, self.time, self.defines = index, time, defines

    def __repr__(self):
        return f"Frame({self.index}, t={self.time}, {self.defines})"


def plan_frames(times, defines, integer_names=()):
    """Every frame's values, evaluated now so that a failing expression (sqrt of a negative
    at frame 40) is refused before the first frame renders.

    times: the frames' times (``[None]`` for one still at the scene's own time);
    defines: the parsed :class:`mitsdf.frames.expressions.Define` list; integer_names: the names the
    XML reads in an ``<integer>``.
    """
    frames = []
    for i, t in enumerate(times):
        values = {}
        for d in defines:
            try:
                values[d.name] = format_value(d, d.evaluate(0.0 if t is None else t, i),
                                              d.name in integer_names)
            except ExpressionError as e:
                if " at frame " in str(e):
                    raise
                raise ExpressionError(f"{e} (frame {i})") from None
        frames.append(Frame(i, t, values))
    return frames


# ---- outputs ----------------------------------------------------------------------------


def output_kind(path):
    ext = os.path.splitext(path)[1].lower()
    if ext in IMAGE_EXTS:
        return "image"
    if ext in VIDEO_EXTS:
        return "video"
    raise FramesError(f"output must end in .png, .exr, .mp4 or .gif (got {path!r})")


def frame_path(pattern, index):
    """The file of frame ``index``: ``shot_%04d.png`` -> ``shot_0007.png`` (the number is the
    file name's: a ``%d`` in a folder name stays)."""
    folder, name = os.path.split(pattern)
    return os.path.join(folder, _NUMBER_FIELD.sub(lambda m: f"{index:0{m.group(1) or 1}d}",
                                                  name, count=1))


def check_pattern(path, count):
    """Several frames need a frame number in the name (or a video); one still may have one."""
    kind = output_kind(path)
    if kind == "image" and count > 1 and not _NUMBER_FIELD.search(os.path.basename(path)):
        raise FramesError(f"{count} frames need a frame number in the output name, as "
                          f"shot_%04d{os.path.splitext(path)[1]} (got {path!r})")
    if kind == "video":
        try:
            import imageio  # noqa: F401   (the video extra; checked before any frame renders)
            if path.lower().endswith(".mp4"):
                import imageio_ffmpeg  # noqa: F401
        except ImportError as e:
            raise FramesError(f"{os.path.basename(path)} needs the video extra ({e.name} is "
                              f"missing): {VIDEO_INSTALL}") from None
    return kind


def complete_frames(path, frames):
    """The frames already on disk (``--resume``). Every file is renamed into place only once
    written, so a file that exists is complete; a video is one file, complete or absent."""
    if output_kind(path) == "video":
        return list(frames) if os.path.isfile(path) else []
    return [f for f in frames if os.path.isfile(frame_path(path, f.index))]


def atomic_path(path):
    """A fresh temporary file beside ``path`` with its extension (writers pick the format
    from it); the caller writes it, then :func:`commit` renames it over ``path``."""
    folder, name = os.path.split(os.path.abspath(path))
    stem, ext = os.path.splitext(name)
    fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=f".part{ext}", dir=folder)
    os.close(fd)
    return tmp


def commit(tmp, path):
    """Rename on the same file system: readers see the old file or the whole new one."""
    os.replace(tmp, path)


def write_atomically(path, write):
    """``write(tmp)`` then rename to ``path``; the temporary file goes if ``write`` raises."""
    tmp = atomic_path(path)
    try:
        write(tmp)
        commit(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


class VideoWriter:
    """A video written as its frames come, in frame order whatever order they finish in
    (only those ahead of the next one wait in memory), to a temporary file that
    :meth:`close` renames into place, or removes when the video is not complete.

    path: the .mp4 (H.264 through imageio-ffmpeg) or .gif (imageio's Pillow writer);
    indices: the frames' indices, in order; fps: frames per second.
    """

    def __init__(self, path, indices, fps):
        import imageio.v2 as imageio
        self.path, self.order, self.waiting = path, list(indices), {}
        self.tmp = atomic_path(path)
        if path.lower().endswith(".gif"):
            self.writer = imageio.get_writer(self.tmp, format="GIF", mode="I",
                                             duration=1000.0 / fps, loop=0)
        else:
            # H.264 (yuv420p) needs even sizes: macro_block_size 2 rescales odd ones a pixel.
            self.writer = imageio.get_writer(self.tmp, format="FFMPEG", fps=fps,
                                             codec="libx264", quality=8, macro_block_size=2,
                                             ffmpeg_log_level="error")

    def add(self, index, image):
        """Frame ``index`` (H x W x 3 uint8, sRGB)."""
        self.waiting[index] = image
        while self.order and self.order[0] in self.waiting:
            self.writer.append_data(self.waiting.pop(self.order.pop(0)))

    def close(self):
        """Commit the video if every frame came, else remove it; returns whether it was."""
        complete = not self.order
        try:
            self.writer.close()
        finally:
            if complete:
                commit(self.tmp, self.path)
            elif os.path.exists(self.tmp):
                os.remove(self.tmp)
        return complete
