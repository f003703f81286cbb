"""Loading a scene file for the command line: XML checked first, so malformed input is
reported with its file and line, and -D defines filled in as Mitsuba's own CLI does."""

import os
import xml.etree.ElementTree as ET

import mitsuba as mi


class SceneFileError(Exception):
    pass


def load_scene(path, defines):
    if not os.path.isfile(path):
        raise SceneFileError(f"{path}: no such file")
    try:
        ET.parse(path)
    except ET.ParseError as e:
        line, col = e.position
        raise SceneFileError(f"{path}:{line}:{col}: malformed XML ({e.msg if hasattr(e, 'msg') else e})") from None
    try:
        return mi.load_file(path, **defines)
    except Exception as e:
        raise SceneFileError(summarise_error(e)) from None


def summarise_error(error):
    """One line from a Mitsuba error: its location line and, where a Python plugin raised, the
    exception at the end of the nested traceback."""
    lines = [ln.strip() for ln in str(error).splitlines() if ln.strip()]
    if not lines:
        return type(error).__name__
    first = lines[0].replace(": Traceback (most recent call last):", "")
    if len(lines) <= 3:
        return " ".join([first] + lines[1:])
    return f"{first}: {lines[-1]}"
