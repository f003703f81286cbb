"""Render every scene in scenes/ to a thumbnail and write README's gallery table.

    .venv/bin/python scripts/gallery.py [--width 320] [--spp 16]

Thumbnails go to docs/gallery/NAME.png, the showcase at full width to docs/showcase.png; the
table between the gallery markers in README.md is rewritten, captions taken from each scene's
leading XML comment.
"""

import argparse
import glob
import os
import re
import sys

import mitsuba as mi

mi.set_variant("llvm_ad_rgb")
import mitsdf  # noqa: E402,F401
from mitsdf.frames.render import render_passes, split_passes, write_image  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
START, END = "<!-- gallery:start -->", "<!-- gallery:end -->"


def caption(path):
    m = re.search(r"<!--\s*(.*?)\s*-->", open(path).read(), re.S)
    return " ".join(m.group(1).split()) if m else os.path.basename(path)


def render(path, out, width, height, spp):
    defines = {"width": str(width), "height": str(height)}
    text = open(path).read()
    defines = {k: v for k, v in defines.items() if f'name="{k}"' in text}
    scene = mi.load_file(path, **defines)
    # Path-traced scenes ask for more samples than the gallery's default: take the larger.
    spp = max(spp, scene.sensors()[0].sampler().sample_count())
    size = scene.sensors()[0].film().crop_size()
    image = render_passes(scene, split_passes(int(size[0]) * int(size[1]), spp, 1 << 22))
    write_image(image, scene.sensors()[0], out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--spp", type=int, default=16)
    args = ap.parse_args()
    scenes = sorted(glob.glob(os.path.join(ROOT, "scenes", "*.xml")))
    os.makedirs(os.path.join(ROOT, "docs", "gallery"), exist_ok=True)
    cells = []
    for i, path in enumerate(scenes):
        name = os.path.splitext(os.path.basename(path))[0]
        out = os.path.join("docs", "gallery", f"{name}.png")
        render(path, os.path.join(ROOT, out), args.width, args.width * 9 // 16, args.spp)
        cells.append(f'<img src="{out}" width="{args.width}"><br><code>{name}</code>: '
                     f"{caption(path)}")
        sys.stderr.write(f"\r[{'#' * (30 * (i + 1) // len(scenes)):<30}] {i + 1}/{len(scenes)} {name:<30}")
    sys.stderr.write("\n")
    render(os.path.join(ROOT, "scenes", "showcase.xml"), os.path.join(ROOT, "docs", "showcase.png"),
           960, 540, 64)
    rows = ["<table>"]
    for i in range(0, len(cells), 3):
        rows.append("<tr>" + "".join(f'<td valign="top">{c}</td>' for c in cells[i:i + 3]) + "</tr>")
    rows.append("</table>")
    readme = os.path.join(ROOT, "README.md")
    text = open(readme).read()
    if START not in text or END not in text:
        raise SystemExit("README.md lacks the gallery markers")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    open(readme, "w").write(head + START + "\n" + "\n".join(rows) + "\n" + END + tail)


if __name__ == "__main__":
    main()
