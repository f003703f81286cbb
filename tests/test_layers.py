"""The library's rooms by layer (issue 30): every module is in a room, and no module imports
from a room above its own (lazy imports inside functions included).

Ranks, lowest first: ``platform``; ``shapes`` and ``emitters`` (siblings: neither imports the
other); ``trace``; ``diff``; ``mesh``; ``frames``; ``app``; then the plugins (``plugins/``,
installed as ``mitsdf.plugins``) above every room, and the package's own ``__init__`` (its
public names and ``register``) on top. The studies (``mitsdf_studies``) are reached from the
command line only. One exception, by design: the registry (``mitsdf.platform.registry``) loads
the plugin layer by name, as Mitsuba's plugin manager loads plugins; it calls nothing in it.
"""

import ast
import os
import shutil

import mitsdf

HERE = os.path.dirname(os.path.abspath(__file__))
PACKAGE = os.path.dirname(os.path.abspath(mitsdf.__file__))
PLUGINS = os.path.join(os.path.dirname(PACKAGE), "plugins")
RANK = {"platform": 0, "shapes": 1, "emitters": 1, "trace": 2, "diff": 3, "mesh": 4,
        "frames": 5, "app": 6, "plugins": 7, "": 8}
ALLOWED = {("platform.registry", "plugins")}


def modules(package, plugins):
    """{dotted name below mitsdf: path} of the package and the plugins' folder."""
    out = {}
    for base, prefix in ((package, ""), (plugins, "plugins.")):
        for folder, dirs, files in os.walk(base):
            dirs[:] = [d for d in dirs if d != "__pycache__" and
                       not (base == package and d == "plugins")]
            for f in files:
                if f.endswith(".py"):
                    rel = os.path.relpath(os.path.join(folder, f), base)[:-3].replace(os.sep, ".")
                    rel = rel[:-len("__init__")].rstrip(".") if rel.endswith("__init__") else rel
                    out[(prefix + rel).rstrip(".")] = os.path.join(folder, f)
    return out


def imported(path):
    """The mitsdf modules (dotted, below mitsdf; "" for the package itself) and whether the
    studies are imported by a file, at any depth; ``importlib.import_module`` of a constant
    name counts."""
    names, studies = set(), False
    for node in ast.walk(ast.parse(open(path).read())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            targets = ([f"{node.module}.{a.name}" for a in node.names]
                       if node.module == "mitsdf" else [node.module])
        elif isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "import_module"
              and node.args and isinstance(node.args[0], ast.Constant)):
            targets = [node.args[0].value]
        else:
            continue
        for t in targets:
            studies |= t.split(".")[0] == "mitsdf_studies"
            if t == "mitsdf" or t.startswith("mitsdf."):
                names.add(t[len("mitsdf."):] if t != "mitsdf" else "")
    return names, studies


def room(name, known):
    """The room of a module (dotted below mitsdf), "" for the package's own __init__; for a
    name imported from the package (``from mitsdf import register``), the package."""
    head = name.split(".")[0]
    if name == "" or (head not in RANK and head not in known):
        return ""
    return head


def violations(package, plugins):
    mods = modules(package, plugins)
    out = []
    for name, path in sorted(mods.items()):
        own = room(name, mods)
        if own not in RANK:
            out.append(f"{name}: not in a room ({', '.join(r for r in RANK if r)})")
            continue
        names, studies = imported(path)
        if studies and own not in ("app", ""):
            out.append(f"{name}: imports the studies (only the command line may)")
        for target in sorted(names):
            other = room(target, mods)
            if other == own or (name, other) in ALLOWED or (
                    (".".join(name.split(".")[:2]), other) in ALLOWED):
                continue
            if RANK[other] >= RANK[own]:
                out.append(f"{name} ({own or 'package'}) imports mitsdf.{target or ''} "
                           f"({other or 'package'}), a room not below its own")
    return out


def test01_every_module_in_a_room_and_no_upward_import():
    mods = modules(PACKAGE, PLUGINS)
    assert {"shapes.model", "trace.query", "diff.warp", "plugins.sdf_shape"} <= set(mods)
    assert violations(PACKAGE, PLUGINS) == []


def test02_the_check_sees_a_planted_upward_import(tmp_path):
    """The check can fail: a lazy import of the tracer planted in a shapes module, a module
    outside every room, and a plugin imported by the library are each reported."""
    package, plugins = tmp_path / "mitsdf", tmp_path / "plugins"
    shutil.copytree(PACKAGE, package, ignore=shutil.ignore_patterns("__pycache__", "plugins"))
    shutil.copytree(PLUGINS, plugins, ignore=shutil.ignore_patterns("__pycache__"))
    assert violations(str(package), str(plugins)) == []
    with open(package / "shapes" / "bounds.py", "a") as f:
        f.write("\n\ndef _planted():\n    from mitsdf.trace import tracer\n    return tracer\n")
    (package / "loose.py").write_text("X = 1\n")
    with open(package / "mesh" / "files.py", "a") as f:
        f.write("\nfrom mitsdf.plugins import sdf_shape  # noqa\n")
    found = violations(str(package), str(plugins))
    assert any(v.startswith("shapes.bounds (shapes) imports mitsdf.trace") for v in found), found
    assert any(v.startswith("loose: not in a room") for v in found), found
    assert any(v.startswith("mesh.files (mesh) imports mitsdf.plugins") for v in found), found
    assert len(found) == 3, found


def test03_plugins_are_thin():
    """The plugins hold Mitsuba-facing classes; the shape model is the library's: no plugin
    defines ``sdf_class``, ``Param`` or ``Core`` (``mitsdf.shapes.model`` does)."""
    for f in sorted(os.listdir(PLUGINS)):
        if f.endswith(".py"):
            tree = ast.parse(open(os.path.join(PLUGINS, f)).read())
            defined = {n.name for n in tree.body if isinstance(n, (ast.ClassDef,
                                                                    ast.FunctionDef))}
            assert not defined & {"sdf_class", "Param", "Core"}, (f, defined)
